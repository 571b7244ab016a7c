"""The node's work without any middleware: skeleton frames in, the predicted hip path, the
predicted skeletons and the follow-ahead goal out, as plain values (tested alone; `node.py` is the
thin ROS 1 adapter around it)."""

from __future__ import annotations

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

    @property
    def path(self) -> npt.NDArray[np.float64]:
        """(N, 3): the predicted hip."""
        return self.joints[:, 0, :]


class FollowCore:
    """A tracker, a model and the goal rule for one person.

    `on_skeleton(stamp, points, confidence)` takes one frame in the adapter's joint order (or the
    model's 17 joints without an adapter) and returns `Outputs` once the tracker is ready, else
    None. A refused frame (the hip lost, too many joints missing: `stpotr.Tracker`) returns None
    too and is counted in `refused`; a malformed one (wrong shape or type) raises `ValueError`, as
    it is a bug upstream, not a hard frame; timestamps that go backwards restart the tracker (a
    bag played again, a clock reset) and are counted in `restarts`.
    """

    def __init__(
        self,
        predictor: Predictor | None = None,
        adapter: Adapter | None = None,
        tracker: TrackerConfig | None = None,
        goal: follow.GoalConfig | None = None,
    ) -> None:
        self.tracker = Tracker(predictor, tracker)
        self.adapter = adapter
        self.goal = goal or follow.GoalConfig()
        self.refused = 0
        self.restarts = 0

    def on_skeleton(
        self, stamp: float, points: npt.ArrayLike, confidence: npt.ArrayLike | None = None
    ) -> Outputs | None:
        if self.adapter is not None:
            points, confidence = self.adapter(points, confidence)
        last = self.tracker.last_time
        if last is not None and stamp <= last:
            self.tracker.reset()
            self.restarts += 1
        try:
            self.tracker.push(stamp, points, confidence)
        except FrameRefused:  # a frame the tracker cannot use; a malformed one raises ValueError
            self.refused += 1
            return None
        if not self.tracker.ready:
            return None
        p = self.tracker.predict()
        goal = self.goal.goal(p.joints)
        return Outputs(stamp, stamp + p.times, p.joints, goal)
