"""Robot follow-ahead: the human's heading, the goal pose, a differential-drive robot and its planner.

The types and the rules are the Rust core's (``src/follow``, bound in ``src/python/follow.rs``):
every default below is the Rust ``Default``, every result a frozen object with named fields.
World frame: right-handed, z up, metres; the robot lives on the ground plane x-y, angles in
radians counter-clockwise from +x. Bad input (wrong
shapes, NaN, negative limits, unknown modes) raises ``ValueError`` naming the problem.

    import stpotr, stpotr.follow as follow
    p = stpotr.predict(history)                          # (20, 17, 3) predicted joints
    goal = follow.goal_pose(p.joints)                    # 1.5 m ahead of the last predicted frame
    planner = follow.Planner()
    plan = planner.plan(follow.RobotState(0, 0, 0), p.joints, goal)
    v, omega = plan                                      # the command to send now
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from . import _core

RobotState = _core.RobotState
Command = _core.Command
RobotLimits = _core.RobotLimits
DiffDrive = _core.DiffDrive
GoalConfig = _core.GoalConfig
Goal = _core.Goal
PlannerConfig = _core.PlannerConfig
Plan = _core.Plan

Mode = Literal["ahead", "beside-left", "beside-right"]
MODES: tuple[Mode, ...] = ("ahead", "beside-left", "beside-right")
_GOAL = GoalConfig()
DT = _GOAL.dt  # s: the control period and the prediction's frame spacing

__all__ = [
    "DT",
    "MODES",
    "Command",
    "DiffDrive",
    "Goal",
    "GoalConfig",
    "Mode",
    "Plan",
    "Planner",
    "PlannerConfig",
    "RobotLimits",
    "RobotState",
    "diff_drive_step",
    "goal_pose",
    "heading",
    "heading_with_source",
]


def _frames(joints: npt.ArrayLike, what: str = "joints") -> npt.NDArray[np.float64]:
    """Any real array-like as float64 (the core checks shapes and values)."""
    try:
        raw = np.asarray(joints)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what} must be a numeric array of shape (T, 17, 3) or (17, 3): {e}") from None
    # Real numbers only: a complex array would lose its imaginary part, bools and objects are
    # not coordinates. (ValueError, like every bad argument of this module.)
    if raw.dtype.kind not in "fiu":
        raise ValueError(f"{what} must be a real numeric array, got dtype {raw.dtype}")
    return np.ascontiguousarray(raw, dtype=np.float64)


def _int(value: object, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{what} must be an int, got {value!r}")
    return int(value)


def heading_with_source(
    joints: npt.ArrayLike,
    index: int = -1,
    previous: float | None = None,
    *,
    min_hip_width: float = _GOAL.min_hip_width,
    min_speed: float = _GOAL.min_speed,
    dt: float = DT,
) -> tuple[float, str]:
    """Heading (rad) of ``joints[index]`` and the cue that gave it.

    The right-hip -> left-hip line on the ground plane turned to face forward; when the hips are
    closer than ``min_hip_width`` on the ground, the hip's velocity into that frame (faster than
    ``min_speed``); else ``previous``; else 0.
    """
    return _core.follow_heading(
        _frames(joints),
        _int(index, "index"),
        previous,
        min_hip_width=min_hip_width,
        min_speed=min_speed,
        dt=dt,
    )


def heading(
    joints: npt.ArrayLike,
    index: int = -1,
    previous: float | None = None,
    *,
    min_hip_width: float = _GOAL.min_hip_width,
    min_speed: float = _GOAL.min_speed,
    dt: float = DT,
) -> float:
    """Heading (rad) of the human in ``joints`` ((17, 3) or (T, 17, 3)); see :func:`heading_with_source`."""
    return heading_with_source(
        joints, index, previous, min_hip_width=min_hip_width, min_speed=min_speed, dt=dt
    )[0]


def goal_pose(
    joints: npt.ArrayLike,
    distance: float = _GOAL.distance,
    mode: Mode | float = "ahead",
    *,
    frame: int = -1,
    speed_gain: float = _GOAL.speed_gain,
    min_distance: float = _GOAL.min_distance,
    max_distance: float = _GOAL.max_distance,
    previous_heading: float | None = None,
    step_offset: int = 1,
    min_hip_width: float = _GOAL.min_hip_width,
    min_speed: float = _GOAL.min_speed,
    dt: float = DT,
) -> Goal:
    """The goal pose around the human of ``joints[frame]`` ((T, 17, 3), e.g. a prediction).

    mode: ``"ahead"``, ``"beside-left"``, ``"beside-right"`` or an angle in radians counter-clockwise
    from the human's heading. The distance is ``clamp(distance + speed_gain * speed, min_distance,
    max_distance)`` with ``speed`` the hip's mean ground speed over the frames (m/s). The goal faces
    the human's heading. ``step_offset``: the planner step of ``joints[0]`` (1 for a prediction that
    starts 0.1 s ahead; ``1 - T`` for an observed history whose last frame is now).
    """
    config = GoalConfig(
        distance,
        mode,
        frame=_int(frame, "frame"),
        speed_gain=speed_gain,
        min_distance=min_distance,
        max_distance=max_distance,
        min_hip_width=min_hip_width,
        min_speed=min_speed,
        dt=dt,
    )
    return _core.follow_goal(_frames(joints), config, previous_heading, _int(step_offset, "step_offset"))


def diff_drive_step(
    state: RobotState | tuple[float, float, float], command: Command | tuple[float, float], dt: float = DT
) -> RobotState:
    """The exact constant-twist update: the pose after holding ``command`` for ``dt`` (no limits)."""
    return _core.diff_drive_step(state, command, dt)


class Planner:
    """Sampling planner: rolls out candidate commands over the horizon against the goal pose and the
    *time-indexed* predicted human (a moving obstacle), with a hard minimum clearance. Deterministic;
    thread-safe; ``plan`` releases the GIL. (``_core.Planner`` with array-like inputs.)"""

    def __init__(
        self, limits: RobotLimits | None = None, config: PlannerConfig | None = None, dt: float = DT
    ) -> None:
        self._core = _core.Planner(limits, config, dt)

    @property
    def limits(self) -> RobotLimits:
        return self._core.limits

    @property
    def config(self) -> PlannerConfig:
        return self._core.config

    @property
    def dt(self) -> float:
        return self._core.dt

    @property
    def drive(self) -> DiffDrive:
        return self._core.drive

    def plan(
        self,
        state: RobotState | tuple[float, float, float],
        predicted: npt.ArrayLike,
        goal: Goal | tuple[float, float, float],
        previous: Command | tuple[float, float] | None = None,
        goal_step: int | None = None,
    ) -> Plan:
        """Choose the command to send now.

        predicted: the human for steps 1..K ((K, 17, 3) joints, whose hip is used, or (K, 2) / (K, 3)
        positions); fewer than ``horizon`` entries hold the last one (one entry = standing still).
        goal: a :class:`Goal` (its ``step`` is the default ``goal_step``) or ``(x, y, theta)`` (default
        step: the horizon's end). previous: the command executed in the last period (default: none).
        """
        step = None if goal_step is None else _int(goal_step, "goal_step")
        return self._core.plan(state, _frames(predicted, "predicted"), goal, previous, step)

    def rollout(
        self,
        state: RobotState | tuple[float, float, float],
        target: Command | tuple[float, float],
        previous: Command | tuple[float, float] | None = None,
        hold: int | None = None,
    ) -> npt.NDArray[np.float64]:
        """(horizon, 5) rows ``x, y, theta, v, omega`` after each step of ramping to ``target`` (held
        ``hold`` steps, default all, then braking)."""
        h = None if hold is None else _int(hold, "hold")
        return self._core.rollout(state, target, previous, h)

    def __repr__(self) -> str:
        return repr(self._core)
