"""The node's work without any middleware: skeleton frames and the robot's odometry in, the
predicted hip path, the predicted skeletons, the follow-ahead goal and the robot's command and
planned path out, as plain values (tested alone; `node.py` is the thin ROS 1 adapter around it)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .. import follow
from ..predictor import Predictor
from ..skeletons import Adapter
from ..tracker import FrameRefused, Tracker, TrackerConfig


@dataclass(frozen=True)
class Outputs:
    """One prediction, stamped in the input's clock and frame."""

    stamp: float  # s: the newest observed frame's time
    times: npt.NDArray[np.float64]  # (N,): the predicted frames' times, stamp + 0.1 ... stamp + 2.0
    joints: npt.NDArray[np.float64]  # (N, 17, 3): the predicted skeletons
    goal: follow.Goal  # the follow-ahead goal (its `step`: the planner step it is for)
    # The controller's answer, None until an odometry message has been received:
    command: follow.Command | None = None  # to send now
    plan: npt.NDArray[np.float64] | None = None  # (H, 3): the robot's x, y, theta after each step

    @property
    def path(self) -> npt.NDArray[np.float64]:
        """(N, 3): the predicted hip."""
        return self.joints[:, 0, :]


@dataclass(frozen=True)
class Odometry:
    """The robot's latest pose (in the skeletons' frame) and the velocity it executed."""

    stamp: float
    state: follow.RobotState
    executed: follow.Command


def _seconds(stamp: object) -> float:
    """A stamp as seconds, or ValueError naming it (never TypeError or OverflowError)."""
    if isinstance(stamp, bool | str | bytes):  # a real number, as the tracker takes
        raise ValueError(f"stamp must be a number of seconds, got {stamp!r}")
    try:
        t = float(stamp)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"stamp must be a number of seconds, got {stamp!r}") from None
    if not math.isfinite(t):
        raise ValueError(f"stamp must be finite, got {stamp!r}")
    return t


def controller_for(goal: follow.GoalConfig) -> follow.Controller:
    """The default controller, keeping the robot where `goal` puts it around the person."""
    return follow.Controller(config=follow.controller_config_for(goal))


class FollowCore:
    """A tracker, a model, the goal rule and the robot's controller for one person.

    `on_skeleton(stamp, points, confidence)` takes one frame in the adapter's joint order (or the
    model's 17 joints without an adapter) and returns `Outputs` once the tracker is ready, else
    None. A refused frame (the hip lost, too many joints missing: `stpotr.Tracker`) returns None
    too and is counted in `refused`; a malformed one (wrong shape or type) raises `ValueError`, as
    it is a bug upstream, not a hard frame. A frame stamped like the one before (a driver that
    publishes each camera frame twice) is dropped and counted in `duplicates`; a stamp before the
    last one restarts the tracker (a bag played again, a clock reset) and is counted in
    `restarts` (a pause longer than the tracker's `max_gap` restarts it too: `tracker.restarts`).

    `on_odometry(stamp, x, y, theta, v, omega)` gives the robot's pose in the skeletons' frame and
    the velocity it executed; from then on every `Outputs` carries the controller's command and
    planned path too (`controller`: default `controller_for(goal)`).
    """

    def __init__(
        self,
        predictor: Predictor | None = None,
        adapter: Adapter | None = None,
        tracker: TrackerConfig | None = None,
        goal: follow.GoalConfig | None = None,
        controller: follow.Controller | None = None,
    ) -> None:
        self.tracker = Tracker(predictor, tracker)
        self.adapter = adapter
        self.goal = goal or follow.GoalConfig()
        self.controller = controller or controller_for(self.goal)
        self.odometry: Odometry | None = None
        self.solution: follow.Solution | None = None  # the last period's, to warm-start the next
        self.refused = 0
        self.restarts = 0
        self.duplicates = 0

    def on_odometry(
        self, stamp: float, x: float, y: float, theta: float, v: float = 0.0, omega: float = 0.0
    ) -> None:
        given = {"stamp": stamp, "x": x, "y": y, "theta": theta, "v": v, "omega": omega}
        values = {}
        for name, value in given.items():
            try:
                values[name] = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"odometry {name} must be a number, got {value!r}") from None
            if not math.isfinite(values[name]):
                raise ValueError(f"odometry {name} must be finite, got {value!r}")
        # One assignment: the node's odometry and skeleton callbacks run on different threads.
        state = follow.RobotState(values["x"], values["y"], values["theta"])
        self.odometry = Odometry(values["stamp"], state, follow.Command(values["v"], values["omega"]))

    def on_skeleton(
        self, stamp: float, points: npt.ArrayLike, confidence: npt.ArrayLike | None = None
    ) -> Outputs | None:
        if self.adapter is not None:
            points, confidence = self.adapter(points, confidence)
        stamp = _seconds(stamp)
        last = self.tracker.last_time
        if last is not None and stamp == last:  # a driver publishing a frame again: it is in
            self.duplicates += 1
            return None
        if last is not None and stamp < last:
            self.tracker.reset()
            self.restarts += 1
            self.solution = None
        try:
            pushed = self.tracker.push(stamp, points, confidence)
        except FrameRefused:  # a frame the tracker cannot use; a malformed one raises ValueError
            self.refused += 1
            return None
        if pushed.restarted:  # a gap: the last plan is for another stretch of the walk
            self.solution = None
        if not self.tracker.ready:
            return None
        history = self.tracker.history()
        p = self.tracker.predictor.predict(history)
        goal = self.goal.goal(p.joints)
        odometry = self.odometry
        if odometry is None:
            return Outputs(stamp, stamp + p.times, p.joints, goal)
        # The hip as observed, not as predicted a step on, and how it moves.
        now = follow.now_of(history)[None]
        self.solution = self.controller.control(
            odometry.state, p.joints, odometry.executed, now=now, warm=self.solution
        )
        return Outputs(stamp, stamp + p.times, p.joints, goal, self.solution.command, self.solution.path)
