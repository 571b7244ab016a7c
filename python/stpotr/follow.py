"""Robot follow-ahead: the human's heading, the goal pose, a differential-drive robot and the
receding-horizon controller that keeps it in front of the person.

The types and the rules are the Rust core's (``src/follow``, bound in ``src/python/follow/``):
every default below is the Rust ``Default``, every result a frozen object with named fields.
World frame: right-handed, z up, metres; the robot lives on the ground plane x-y, angles in
radians counter-clockwise from +x. Bad input (wrong
shapes, NaN, negative limits, unknown modes) raises ``ValueError`` naming the problem.

    import stpotr, stpotr.follow as follow
    p = stpotr.predict(history)                          # (20, 17, 3) predicted joints
    goal = follow.goal_pose(p.joints)                    # 1.6 m ahead of the last predicted frame
    controller = follow.Controller()
    solution = controller.control(follow.RobotState(0, 0, 0), p.joints)
    v, omega = solution.command                          # the command to send now
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import numpy.typing as npt

# Every function and class is the core's: its signature, defaults and checks live in Rust
# (`src/python/follow/`) and `_core.pyi`, once. Array arguments take any real array-like.
from ._core import (
    NOW_VELOCITY_FRAMES,
    Command,
    Controller,
    ControllerConfig,
    DiffDrive,
    FollowStep,
    Goal,
    GoalConfig,
    RobotLimits,
    RobotState,
    Solution,
    diff_drive_step,
    follow_step,
    goal_pose,
    heading,
    heading_with_source,
    in_zone,
    lbgp_reward,
    now_of,
)
from .tracker import Tracker

Mode = Literal["ahead", "beside-left", "beside-right"]
MODES: tuple[Mode, ...] = ("ahead", "beside-left", "beside-right")
BEARINGS: dict[str, float] = {"ahead": 0.0, "beside-left": math.pi / 2, "beside-right": -math.pi / 2}


# The controller keeps clear of each person as observed now (`now_of`: the hip and its velocity
# over the last NOW_VELOCITY_FRAMES frames), carried on at that velocity over its first steps
# (`ControllerConfig.now_steps`), with their reach should they speed up (`now_accel`) and a soft
# clearance too (`w_now`).


def step(
    tracker: Tracker,
    goal: GoalConfig,
    controller: Controller,
    state: RobotState | tuple[float, float, float],
    previous: Command | tuple[float, float] | None = None,
    *,
    others: Sequence[npt.ArrayLike] = (),
    others_now: npt.ArrayLike | None = None,
    warm: Solution | None = None,
) -> FollowStep:
    """One control step in one call into the core: `tracker`'s history, its model's prediction,
    `goal`'s pose and `controller`'s answer, the followed person observed now from the history
    (`now_of`). The same bits as `tracker.predict()`, `goal.goal(joints)` and
    `controller.control(state, joints, previous, others=..., now=...)` one by one; `others_now`:
    a row per other person, as in `control`'s `now`."""
    if not isinstance(tracker, Tracker):
        raise TypeError(f"tracker must be a stpotr.Tracker, got {type(tracker).__name__}")
    model, listed = tracker.predictor._model, list(others)
    return follow_step(
        tracker, model, goal, controller, state, previous, others=listed, others_now=others_now, warm=warm
    )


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
    "FollowStep",
    "Goal",
    "GoalConfig",
    "Mode",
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
    "step",
]
