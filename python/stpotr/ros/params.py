"""The nodes' parameters, the same for the ROS 1 and the ROS 2 node: names, defaults, meanings,
ranges, the check a value must pass and the core they make (no middleware here)."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, get_args

from .. import follow
from ..predictor import Precision, Predictor
from ..skeletons import FORMATS, UNITS, UP, Adapter
from .core import MARKER_STRIDE, FollowCore

Value = str | float | int | bool
# A marker id (int32) is body id * 100 + joint: the largest body id that fits.
MAX_BODY_ID = (2**31 - 1) // MARKER_STRIDE
_GOAL = follow.GoalConfig()
_GOAL_KEPT = ("frame", "speed_gain", "min_distance", "max_distance", "min_hip_width", "min_speed", "dt")


@dataclass(frozen=True)
class Param:
    name: str
    default: Value
    description: str
    choices: tuple[str, ...] = ()  # a string's values (empty: any, or `check`'s own rule)
    low: float | None = None  # a number's range, both ends included
    high: float | None = None
    # Fixed once the node runs: each changes what the input means or which model reads it.
    read_only: bool = False


PARAMS: tuple[Param, ...] = (
    Param(
        "format",
        "h36m",
        "joint order of ~skeleton's poses and ~bodies' markers: h36m (the model's 17) or a "
        "stpotr.skeletons format",
        choices=("h36m", *sorted(FORMATS)),
        read_only=True,
    ),
    Param(
        "up", "+z", "the input's up axis (-y: a camera frame, x right, y down)", choices=UP, read_only=True
    ),
    Param("units", "m", "the input's length unit", choices=tuple(UNITS), read_only=True),
    Param(
        "frame_id",
        "",
        "frame of every output; empty: the input's (right with up +z; with another up the points "
        "are turned into a z-up frame at the input's origin: name it here)",
    ),
    Param(
        "distance",
        _GOAL.distance,
        "m the robot keeps from the person",
        low=_GOAL.min_distance,
        high=_GOAL.max_distance,
    ),
    Param("mode", "ahead", "where the robot keeps: ahead, beside-left, beside-right, or a bearing in rad"),
    Param("weights", "", "a weights file; empty: the bundled model", read_only=True),
    Param("precision", "f32", "how the weights are stored", choices=get_args(Precision), read_only=True),
    Param("publish_cmd_vel", False, "publish ~cmd_vel, the command to send now (off: never drives unasked)"),
    Param(
        "follow_id",
        -1,
        "the body followed in ~bodies; -1: the nearest in front of the robot when following starts "
        "(without odometry: the nearest to the frame's origin)",
        low=-1,
        high=MAX_BODY_ID,
    ),
    Param(
        "body_timeout", 1.0, "s a body may be missing from ~bodies before it is dropped", low=0.05, high=60.0
    ),
)
BY_NAME = {p.name: p for p in PARAMS}


def mode_of(value: object) -> str | float:
    """A goal mode from a parameter: one of the names, or a bearing in radians (a number or a
    string of one); ValueError otherwise."""
    if isinstance(value, str) and value in follow.MODES:
        return value
    try:
        bearing = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        bearing = math.nan
    if isinstance(value, bool) or not math.isfinite(bearing):
        raise ValueError(
            f"mode must be one of {', '.join(follow.MODES)} or a bearing in radians, got {value!r}"
        )
    return bearing


def check(name: str, value: object) -> str | None:
    """Why `value` is refused for parameter `name`, or None if it is fine."""
    p = BY_NAME.get(name)
    if p is None:
        return f"no parameter {name!r}: the node has {', '.join(BY_NAME)}"
    kind = type(p.default)
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if kind is bool and not isinstance(value, bool):
        return f"{name} must be true or false, got {value!r}"
    if kind is int and (not isinstance(value, int) or isinstance(value, bool)):
        return f"{name} must be an integer, got {value!r}"
    if kind is float and not number:
        return f"{name} must be a number, got {value!r}"
    if kind is str and not isinstance(value, str) and name != "mode":
        return f"{name} must be a string, got {value!r}"
    if p.choices and value not in p.choices:
        return f"{name} must be one of {', '.join(p.choices)}, got {value!r}"
    if isinstance(value, int | float) and p.low is not None and p.high is not None:
        if not p.low <= float(value) <= p.high:  # NaN fails too
            return f"{name} must be from {p.low:g} to {p.high:g}, got {value!r}"
    if name == "mode":
        try:
            mode_of(value)
        except ValueError as e:
            return str(e)
    if name == "weights" and value and not os.path.isfile(str(value)):
        return f"weights: no such file {value!r}"
    return None


def checked(values: Mapping[str, object]) -> dict[str, Any]:
    """Every parameter: the defaults with `values` over them, each checked (ValueError: the first
    refused one's reason)."""
    unknown = set(values) - set(BY_NAME)
    if unknown:
        raise ValueError(f"no parameter {sorted(unknown)[0]!r}: the node has {', '.join(BY_NAME)}")
    merged = {p.name: values.get(p.name, p.default) for p in PARAMS}
    for name, value in merged.items():
        reason = check(name, value)
        if reason is not None:
            raise ValueError(reason)
    return merged


def core_of(values: Mapping[str, object]) -> FollowCore:
    """The core the parameters describe (ValueError or OSError for a bad value or weights file)."""
    v = checked(values)
    adapter = None if v["format"] == "h36m" else Adapter(v["format"], up=v["up"], units=v["units"])
    goal = follow.GoalConfig(float(v["distance"]), mode_of(v["mode"]))
    predictor = Predictor.load(v["weights"] or None, precision=v["precision"])
    follow_id = None if v["follow_id"] < 0 else v["follow_id"]
    return FollowCore(predictor, adapter, goal=goal, follow_id=follow_id, timeout=float(v["body_timeout"]))


def apply(core: FollowCore, changes: Mapping[str, object]) -> None:
    """Run-time changes of the parameters that are not read-only, all or none (ValueError first;
    `frame_id` and `publish_cmd_vel` are the node's own, not the core's)."""
    for name, value in changes.items():
        reason = check(name, value)
        if reason is None and BY_NAME[name].read_only:
            reason = f"{name} is read-only: restart the node to change it"
        if reason is not None:
            raise ValueError(reason)
    goal = core.goal
    if "distance" in changes or "mode" in changes:
        distance = float(changes.get("distance", goal.distance))  # type: ignore[arg-type]
        kept = {k: getattr(goal, k) for k in _GOAL_KEPT}  # GoalConfig has no as_dict
        goal = follow.GoalConfig(distance, mode_of(changes.get("mode", goal.mode)), **kept)
    if "body_timeout" in changes:
        core.timeout = float(changes["body_timeout"])  # type: ignore[arg-type]
    if "follow_id" in changes:
        body = int(changes["follow_id"])  # type: ignore[call-overload]
        core.follow_id = None if body < 0 else body
    if goal is not core.goal:
        core.set_goal(goal)
