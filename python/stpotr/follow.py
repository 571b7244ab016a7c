"""Robot follow-ahead: the human's heading, the goal pose, a differential-drive robot and its planner.

A typed facade over the Rust core (``src/follow``). World frame: right-handed, z up, metres; the
robot lives on the ground plane x-y, angles in radians counter-clockwise from +x. Bad input (wrong
shapes, NaN, negative limits, unknown modes) raises ``ValueError`` naming the problem.

    import stpotr, stpotr.follow as follow
    p = stpotr.predict(history)                          # (20, 17, 3) predicted joints
    goal = follow.goal_pose(p.joints)                    # 1.5 m ahead of the last predicted frame
    planner = follow.Planner()
    plan = planner.plan(follow.RobotState(0, 0, 0), p.joints, goal)
    v, omega = plan                                      # the command to send now
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from . import _core

Mode = Literal["ahead", "beside-left", "beside-right"]
MODES: tuple[Mode, ...] = ("ahead", "beside-left", "beside-right")
DT = 0.1  # s: the control period and the prediction's frame spacing
HIP = 0


@dataclass(frozen=True, slots=True)
class RobotState:
    """Robot pose on the ground plane: position (m) and heading ``theta`` (rad, 0 = facing +x)."""

    x: float
    y: float
    theta: float

    def as_tuple(self) -> tuple[float, float, float]:
        return (float(self.x), float(self.y), float(self.theta))


@dataclass(frozen=True, slots=True)
class Command:
    """Forward speed ``v`` (m/s) and turn rate ``omega`` (rad/s, counter-clockwise positive)."""

    v: float = 0.0
    omega: float = 0.0

    def as_tuple(self) -> tuple[float, float]:
        return (float(self.v), float(self.omega))

    def __iter__(self) -> Iterator[float]:
        yield self.v
        yield self.omega


@dataclass(frozen=True, slots=True)
class RobotLimits:
    """TurtleBot2-class limits of the LBGP planner config (SPEC section 5); all configurable."""

    v_max: float = 0.8  # m/s forward
    v_min: float = -0.2  # m/s: fastest reverse, <= 0 (0 forbids reversing)
    omega_max: float = 1.8  # rad/s either way
    accel_max: float = 1.0  # m/s^2
    alpha_max: float = 2.0  # rad/s^2
    radius: float = 0.2  # m, footprint


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    """Sampling, horizon and cost weights of :class:`Planner` (see ``src/follow/planner.rs``)."""

    horizon: int = 20  # steps of dt: the 2 s prediction
    v_samples: int = 11
    omega_samples: int = 15
    min_clearance: float = 0.7  # m, hard: robot centre to the human's hip at the same step
    safe_clearance: float = 1.0  # m, soft: penalised below this
    clearance_growth: float = 0.3  # m/s: both clearances grow with look-ahead time
    w_position: float = 1.0
    w_heading: float = 0.2
    w_clearance: float = 4.0
    w_smooth: float = 0.05
    brake_candidates: bool = True


@dataclass(frozen=True, slots=True)
class Goal:
    """A goal pose and what it was made from.

    ``step``: the planner step the goal is meant for (1 = 0.1 s from now); ``frame`` indexes the
    frames it was computed from; ``heading_source`` is ``hip_line``, ``velocity``, ``previous`` or
    ``default``.
    """

    x: float
    y: float
    theta: float
    human_x: float
    human_y: float
    speed: float
    distance: float
    frame: int
    step: int
    heading_source: str

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.theta)


@dataclass(frozen=True, slots=True)
class Plan:
    """The planner's choice: ``command`` to send now, the rollout target it ramps to (held for
    ``hold`` steps, then braking), its cost, the smallest predicted clearance (m), and whether it
    kept the hard clearance. Unpacks as ``v, omega = plan``."""

    command: Command
    target: Command
    hold: int
    cost: float
    min_clearance: float
    feasible: bool

    @property
    def v(self) -> float:
        return self.command.v

    @property
    def omega(self) -> float:
        return self.command.omega

    def __iter__(self) -> Iterator[float]:
        return iter(self.command)


def _frames(joints: npt.ArrayLike, what: str = "joints") -> npt.NDArray[np.float64]:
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
    min_hip_width: float = 0.05,
    min_speed: float = 0.15,
    dt: float = DT,
) -> tuple[float, str]:
    """Heading (rad) of ``joints[index]`` and the cue that gave it.

    The right-hip -> left-hip line on the ground plane turned to face forward; when the hips are
    closer than ``min_hip_width`` on the ground, the hip's velocity into that frame (faster than
    ``min_speed``); else ``previous``; else 0.
    """
    return _core.follow_heading(_frames(joints), _int(index, "index"), previous, min_hip_width, min_speed, dt)


def heading(
    joints: npt.ArrayLike,
    index: int = -1,
    previous: float | None = None,
    *,
    min_hip_width: float = 0.05,
    min_speed: float = 0.15,
    dt: float = DT,
) -> float:
    """Heading (rad) of the human in ``joints`` ((17, 3) or (T, 17, 3)); see :func:`heading_with_source`."""
    return heading_with_source(
        joints, index, previous, min_hip_width=min_hip_width, min_speed=min_speed, dt=dt
    )[0]


def goal_pose(
    joints: npt.ArrayLike,
    distance: float = 1.5,
    mode: Mode | float = "ahead",
    *,
    frame: int = -1,
    speed_gain: float = 0.0,
    min_distance: float = 0.5,
    max_distance: float = 4.0,
    previous_heading: float | None = None,
    step_offset: int = 1,
    min_hip_width: float = 0.05,
    min_speed: float = 0.15,
    dt: float = DT,
) -> Goal:
    """The goal pose around the human of ``joints[frame]`` ((T, 17, 3), e.g. a prediction).

    mode: ``"ahead"``, ``"beside-left"``, ``"beside-right"`` or an angle in radians counter-clockwise
    from the human's heading. The distance is ``clamp(distance + speed_gain * speed, min_distance,
    max_distance)`` with ``speed`` the hip's mean ground speed over the frames (m/s). The goal faces
    the human's heading. ``step_offset``: the planner step of ``joints[0]`` (1 for a prediction that
    starts 0.1 s ahead; ``1 - T`` for an observed history whose last frame is now).
    """
    name: str
    if isinstance(mode, str):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES} or an angle in radians, got {mode!r}")
        name, angle = mode, 0.0
    elif isinstance(mode, int | float | np.floating) and not isinstance(mode, bool):
        name, angle = "angle", float(mode)
    else:
        raise ValueError(f"mode must be one of {MODES} or an angle in radians, got {mode!r}")
    g = _core.follow_goal(
        _frames(joints),
        distance,
        name,
        angle,
        _int(frame, "frame"),
        speed_gain,
        min_distance,
        max_distance,
        previous_heading,
        min_hip_width,
        min_speed,
        dt,
    )
    x, y, theta, hx, hy, speed, dist, index, source = g
    return Goal(x, y, theta, hx, hy, speed, dist, index, index + _int(step_offset, "step_offset"), source)


def diff_drive_step(state: RobotState, command: Command | tuple[float, float], dt: float = DT) -> RobotState:
    """The exact constant-twist update: the pose after holding ``command`` for ``dt`` (no limits)."""
    v, omega = command
    return RobotState(*_core.diff_drive_step(*state.as_tuple(), float(v), float(omega), dt))


def _command(c: Command | tuple[float, float]) -> tuple[float, float]:
    v, omega = c
    return (float(v), float(omega))


def _humans(predicted: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """(K, 17, 3) joints -> (K, 2) hip on the ground; (K, 2) or (K, 3) positions -> (K, 2)."""
    x = _frames(predicted, "predicted")
    if not np.isfinite(x).all():  # every joint, not just the hips the planner reads
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(x))[0])
        raise ValueError(f"predicted contains NaN or infinite values at index {bad}")
    if x.ndim == 2 and x.shape == (17, 3):
        x = x[None]
    if x.ndim == 3 and x.shape[1:] == (17, 3):
        return np.ascontiguousarray(x[:, HIP, :2])
    if x.ndim == 2 and x.shape[1] in (2, 3):
        return np.ascontiguousarray(x[:, :2])
    raise ValueError(f"predicted must have shape (K, 17, 3), (K, 3) or (K, 2), got {x.shape}")


@dataclass(frozen=True, slots=True)
class DiffDrive:
    """The robot model: limits and control period. ``step`` limits the command, then moves exactly."""

    limits: RobotLimits = field(default_factory=RobotLimits)
    dt: float = DT
    _planner: _core.Planner = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_planner", _core.Planner(**asdict(self.limits), dt=self.dt))

    def limit(
        self, previous: Command | tuple[float, float], desired: Command | tuple[float, float]
    ) -> Command:
        """The command executed when ``desired`` follows ``previous`` (velocity, acceleration limits)."""
        return Command(*self._planner.limit(_command(previous), _command(desired)))

    def step(
        self,
        state: RobotState,
        previous: Command | tuple[float, float],
        desired: Command | tuple[float, float],
    ) -> tuple[RobotState, Command]:
        """One control period: the new state and the command actually executed."""
        s, c = self._planner.step(state.as_tuple(), _command(previous), _command(desired))
        return RobotState(*s), Command(*c)


class Planner:
    """Sampling planner: rolls out candidate commands over the horizon against the goal pose and the
    *time-indexed* predicted human (a moving obstacle), with a hard minimum clearance. Deterministic;
    thread-safe; ``plan`` releases the GIL."""

    def __init__(
        self, limits: RobotLimits | None = None, config: PlannerConfig | None = None, dt: float = DT
    ) -> None:
        self.limits = limits if limits is not None else RobotLimits()
        self.config = config if config is not None else PlannerConfig()
        self.dt = dt
        for name in ("horizon", "v_samples", "omega_samples"):
            if _int(getattr(self.config, name), name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self.config, name)}")
        self.drive = DiffDrive(self.limits, dt)
        self._core = _core.Planner(**asdict(self.limits), dt=dt, **asdict(self.config))

    def plan(
        self,
        state: RobotState,
        predicted: npt.ArrayLike,
        goal: Goal | tuple[float, float, float],
        previous: Command | tuple[float, float] = Command(),
        goal_step: int | None = None,
    ) -> Plan:
        """Choose the command to send now.

        predicted: the human for steps 1..K ((K, 17, 3) joints, whose hip is used, or (K, 2) / (K, 3)
        positions); fewer than ``horizon`` entries hold the last one (one entry = standing still).
        goal: a :class:`Goal` (its ``step`` is the default ``goal_step``) or ``(x, y, theta)`` (default
        step: the horizon's end). previous: the command executed in the last period.
        """
        if isinstance(goal, Goal):
            g, step = goal.as_tuple(), goal.step
        else:
            gx, gy, gt = goal
            g, step = (float(gx), float(gy), float(gt)), self.config.horizon
        if goal_step is not None:
            step = _int(goal_step, "goal_step")
        v, w, cost, clearance, feasible, tv, tw, hold = self._core.plan(
            state.as_tuple(), _command(previous), _humans(predicted), g, max(1, step)
        )
        return Plan(Command(v, w), Command(tv, tw), hold, cost, clearance, feasible)

    def rollout(
        self,
        state: RobotState,
        target: Command | tuple[float, float],
        previous: Command | tuple[float, float] = Command(),
        hold: int | None = None,
    ) -> npt.NDArray[np.float64]:
        """(horizon, 5) rows ``x, y, theta, v, omega`` after each step of ramping to ``target`` (held
        ``hold`` steps, default all, then braking)."""
        h = self.config.horizon if hold is None else _int(hold, "hold")
        if h < 0:
            raise ValueError(f"hold must be >= 0, got {h}")
        return self._core.rollout(state.as_tuple(), _command(previous), _command(target), h)

    def __repr__(self) -> str:
        return f"Planner(limits={self.limits}, config={self.config}, dt={self.dt})"
