"""Robot follow-ahead: the human's heading, the goal pose, a differential-drive robot and its planner.

The types and the rules are the Rust core's (``src/follow``, bound in ``src/python/follow/``):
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

import math
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

# Every function and class is the core's: its signature, defaults and checks live in Rust
# (`src/python/follow/`) and `_core.pyi`, once. Array arguments take any real array-like.
from ._core import (
    Command,
    Controller,
    ControllerConfig,
    DiffDrive,
    Goal,
    GoalConfig,
    Plan,
    Planner,
    PlannerConfig,
    RobotLimits,
    RobotState,
    Solution,
    diff_drive_step,
    goal_pose,
    heading,
    heading_with_source,
    in_zone,
    lbgp_reward,
)

Mode = Literal["ahead", "beside-left", "beside-right"]
MODES: tuple[Mode, ...] = ("ahead", "beside-left", "beside-right")
BEARINGS: dict[str, float] = {"ahead": 0.0, "beside-left": math.pi / 2, "beside-right": -math.pi / 2}


# The controller keeps clear of each person as observed now, carried on at their velocity over
# this many observed frames (0.5 s at 10 Hz), over its first steps (`ControllerConfig.now_steps`).
NOW_VELOCITY_FRAMES = 5


def now_of(observed: npt.ArrayLike, frames: int = NOW_VELOCITY_FRAMES) -> npt.NDArray[np.float64]:
    """A person's row of `Controller.control`'s `now` from their observed frames (T, 17, 3), the
    last one now: the hip on the ground and its velocity over the last `frames` frames (m/s; zero
    with fewer frames or `frames` 0)."""
    seen = np.asarray(observed, dtype=np.float64)
    if seen.ndim != 3 or len(seen) < 1 or seen.shape[1:] != (17, 3):
        raise ValueError(f"observed must have shape (T, 17, 3) with T >= 1, got {seen.shape}")
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 0:
        raise ValueError(f"frames must be an int >= 0, got {frames!r}")
    hip = seen[-1, 0, :2]
    f = min(frames, len(seen) - 1)
    velocity = (hip - seen[-1 - f, 0, :2]) / (f * DT) if f > 0 else np.zeros(2)
    row = np.concatenate([hip, velocity])
    if not np.isfinite(row).all():
        raise ValueError("observed hips of the last frames must be finite")
    return row


def replaced(config: Any, **changes: Any) -> Any:
    """A copy of one of the core's frozen configs with some fields changed."""
    return type(config)(**{**config.as_dict(), **changes})


def controller_config_for(goal: GoalConfig, base: ControllerConfig | None = None) -> ControllerConfig:
    """`base` (default `ControllerConfig()`) keeping the robot where `goal` puts it around the
    person: its distance, speed gain and band, and its mode's bearing."""
    return replaced(
        ControllerConfig() if base is None else base,
        distance=goal.distance,
        speed_gain=goal.speed_gain,
        min_distance=goal.min_distance,
        max_distance=goal.max_distance,
        bearing=bearing_of(goal.mode),
    )


def bearing_of(mode: str | float) -> float:
    """The bearing (rad counter-clockwise from the person's heading) a goal mode puts the robot
    at: `ControllerConfig.bearing` for `GoalConfig.mode`."""
    if isinstance(mode, str):
        if mode not in BEARINGS:
            raise ValueError(f"mode must be one of {MODES} or an angle in radians, got {mode!r}")
        return BEARINGS[mode]
    return float(mode)


DT = GoalConfig().dt  # s: the control period and the prediction's frame spacing

__all__ = [
    "BEARINGS",
    "DT",
    "MODES",
    "NOW_VELOCITY_FRAMES",
    "Command",
    "Controller",
    "ControllerConfig",
    "DiffDrive",
    "Goal",
    "GoalConfig",
    "Mode",
    "Plan",
    "Planner",
    "PlannerConfig",
    "RobotLimits",
    "RobotState",
    "Solution",
    "bearing_of",
    "controller_config_for",
    "diff_drive_step",
    "goal_pose",
    "heading",
    "heading_with_source",
    "in_zone",
    "lbgp_reward",
    "now_of",
    "replaced",
]
