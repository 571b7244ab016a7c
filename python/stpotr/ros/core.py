"""The node's work without any middleware: skeleton frames (of one person, or of several with a
body id each) and the robot's odometry in, the predicted hip path, the predicted skeletons, the
follow-ahead goal and the robot's command and planned path out, as plain values (tested alone;
`node.py` and `stpotr.ros2.node` are the thin ROS 1 and ROS 2 adapters around it)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .. import follow
from ..predictor import Predictor
from ..skeleton import NUM_JOINTS
from ..skeletons import Adapter
from ..tracker import FrameRefused, Tracker, TrackerConfig


@dataclass(frozen=True)
class Outputs:
    """One prediction, stamped in the input's clock and frame."""

    stamp: float  # s: the newest observed frame's time
    times: npt.NDArray[np.float64]  # (N,): the predicted frames' times, stamp + 0.1 ... stamp + 2.0
    joints: npt.NDArray[np.float64]  # (N, 17, 3): the predicted skeletons
    goal: follow.Goal  # the follow-ahead goal (its `step`: the control step it is for)
    # The controller's answer, None until an odometry message has been received:
    command: follow.Command | None = None  # to send now
    plan: npt.NDArray[np.float64] | None = None  # (H, 3): the robot's x, y, theta after each step
    # How sure, where the model carries a spread (else None): (N, 2, 2) m^2 and (N,) rad.
    hip_cov: npt.NDArray[np.float64] | None = None
    facing_spread: npt.NDArray[np.float64] | None = None

    @property
    def path(self) -> npt.NDArray[np.float64]:
        """(N, 3): the predicted hip."""
        return self.joints[:, 0, :]

    @property
    def goal_covariance(self) -> npt.NDArray[np.float64] | None:
        """(3, 3) over the goal's x, y (m) and yaw (rad), where the model carries a spread: the
        person's hip covariance at the goal's frame, plus the facing's spread swinging the goal's
        offset from them, and the facing's variance as the yaw's."""
        if self.hip_cov is None or self.facing_spread is None:
            return None
        k, g = self.goal.frame, self.goal
        swing = np.array([-(g.y - g.human_y), g.x - g.human_x])  # d(goal) / d(facing)
        var = float(self.facing_spread[k]) ** 2
        cov = np.zeros((3, 3))
        cov[:2, :2] = self.hip_cov[k] + var * np.outer(swing, swing)
        cov[2, 2] = var
        cov[:2, 2] = cov[2, :2] = var * swing
        return cov


@dataclass(frozen=True)
class People:
    """One message of several bodies: everyone predicted from it, and the followed person's
    `Outputs` (the same as `FollowCore.on_skeleton` gives for them alone, but for the controller,
    which keeps clear of the others too)."""

    stamp: float  # s: the message's time
    times: npt.NDArray[np.float64]  # (N,): the predicted frames' times
    joints: dict[int, npt.NDArray[np.float64]]  # body id -> (N, 17, 3), in increasing id order
    followed: int | None  # the followed body's id; None until someone is chosen
    outputs: Outputs | None = None  # the followed person's; None unless predicted from this message


@dataclass
class Person:
    """One tracked body: its tracker, the newest message it was in, its plan's warm start."""

    tracker: Tracker
    seen: float
    solution: follow.Solution | None = None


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


def _body_id(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ValueError(f"a body id must be an int >= 0, got {value!r}")
    return int(value)


MARKER_STRIDE = 100  # the Azure Kinect driver's marker ids: body id * 100 + joint index


def bodies_from_markers(
    ids: Sequence[int], points: npt.ArrayLike, joints: int
) -> dict[int, npt.NDArray[np.float64]]:
    """Group one marker per joint into bodies, by the Azure Kinect ROS driver's marker ids
    (`body id * 100 + joint index`): {body id: (joints, 3)}, NaN for a joint without a marker.
    ValueError for a negative id, a joint index out of the format's range or a joint given twice."""
    p = np.asarray(points, dtype=np.float64)
    if p.shape != (len(ids), 3):
        raise ValueError(f"need one (x, y, z) per marker id: {len(ids)} ids, points of shape {p.shape}")
    bodies: dict[int, npt.NDArray[np.float64]] = {}
    given: set[int] = set()
    for marker, xyz in zip(ids, p, strict=True):
        body, joint = divmod(_body_id(marker), MARKER_STRIDE)
        if joint >= joints:
            raise ValueError(f"marker id {marker}: joint {joint} of body {body}, the format has {joints}")
        if marker in given:
            raise ValueError(f"marker id {marker}: joint {joint} of body {body} given twice")
        given.add(marker)
        bodies.setdefault(body, np.full((joints, 3), np.nan))[joint] = xyz
    return dict(sorted(bodies.items()))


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
    `restarts` (a pause longer than the tracker's `max_gap` restarts it too: `tracker.restarts`,
    and `gaps` for everyone tracked).

    `on_odometry(stamp, x, y, theta, v, omega)` gives the robot's pose in the skeletons' frame and
    the velocity it executed; from then on every `Outputs` carries the controller's command and
    planned path too (`controller`: default `controller_for(goal)`).

    `on_bodies(stamp, {body id: points}, confidences)` takes one message of several people (a body
    tracker's ids): one tracker per id, made when the id is first seen and dropped once the id has
    been in no message for more than `timeout` seconds of message time (counted in `dropped`).
    Everyone ready is predicted in one batched call; the followed one is `follow_id`, or with
    None the one chosen when following starts (`choose`); the controller keeps clear of everyone
    else in the message (predicted, or standing where seen while their tracker fills). Stamps are
    taken per message: a repeated one is dropped (`duplicates`), one that goes back forgets
    everyone (`restarts`). A message with a malformed body raises `ValueError` and changes nothing.
    Use one of `on_skeleton` and `on_bodies` per core: they share only the odometry.
    """

    def __init__(
        self,
        predictor: Predictor | None = None,
        adapter: Adapter | None = None,
        tracker: TrackerConfig | None = None,
        goal: follow.GoalConfig | None = None,
        controller: follow.Controller | None = None,
        follow_id: int | None = None,
        timeout: float = 1.0,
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
        self.gaps = 0  # pauses over the tracker's max_gap that restarted someone's history
        self.people: dict[int, Person] = {}
        self.bodies_time: float | None = None  # the newest `on_bodies` message's stamp
        self.dropped = 0
        self.followed: int | None = None
        self._follow_id: int | None = None
        self.follow_id = follow_id
        self._timeout = 1.0
        self.timeout = timeout

    @property
    def joint_count(self) -> int:
        """The joints of one frame in: the adapter's format's, or the model's 17."""
        return NUM_JOINTS if self.adapter is None else len(self.adapter.joints)

    @property
    def follow_id(self) -> int | None:
        """The body followed in `on_bodies`; None: the one `choose` picks when following starts."""
        return self._follow_id

    @follow_id.setter
    def follow_id(self, value: int | None) -> None:
        self._follow_id = None if value is None else _body_id(value)
        if self.followed != self._follow_id:
            self.followed = self._follow_id
            self._forget_plan(self.followed)

    @property
    def timeout(self) -> float:
        """s of message time a body may be missing before its tracker is dropped."""
        return self._timeout

    @timeout.setter
    def timeout(self, value: float) -> None:
        t = _seconds(value)
        if t <= 0.0:
            raise ValueError(f"timeout must be > 0 s, got {value!r}")
        self._timeout = t

    def set_goal(self, goal: follow.GoalConfig) -> None:
        """A new goal rule, and the controller kept to it (its other settings as they were)."""
        c = self.controller
        config = follow.controller_config_for(goal, c.config)
        self.controller = follow.Controller(limits=c.limits, config=config, dt=c.dt)
        self.goal = goal
        self.solution = None  # the warm starts aimed elsewhere
        for person in self.people.values():
            person.solution = None

    def _forget_plan(self, body: int | None) -> None:
        person = self.people.get(body) if body is not None else None
        if person is not None:  # a plan made while someone else was followed
            person.solution = None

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
            self.gaps += 1
        if not self.tracker.ready:
            return None
        times = stamp + self.tracker.predictor.times
        odometry = self.odometry
        if odometry is None:
            p = self.tracker.predict()
            goal = self.goal.goal(p.joints)
            return Outputs(stamp, times, p.joints, goal, hip_cov=p.hip_cov, facing_spread=p.facing_spread)
        # History, prediction, goal and command in one call into the core.
        step = follow.step(
            self.tracker, self.goal, self.controller, odometry.state, odometry.executed, warm=self.solution
        )
        self.solution = step.solution
        s = step.solution
        return Outputs(
            stamp, times, step.joints, step.goal, s.command, s.path, step.hip_cov, step.facing_spread
        )

    def _answer(
        self,
        stamp: float,
        times: npt.NDArray[np.float64],
        joints: npt.NDArray[np.float64],
        history: npt.NDArray[np.float64],
        warm: follow.Solution | None,
        others: Sequence[npt.NDArray[np.float64]] = (),
        others_now: Sequence[npt.NDArray[np.float64]] = (),
        spread: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]] | None = None,
    ) -> tuple[Outputs, follow.Solution | None]:
        """The goal and (with odometry) the controller's answer for the followed person."""
        goal = self.goal.goal(joints)
        hip_cov, facing = spread if spread is not None else (None, None)
        odometry = self.odometry
        if odometry is None:
            return Outputs(stamp, times, joints, goal, hip_cov=hip_cov, facing_spread=facing), None
        # The hip as observed, not as predicted a step on, and how it moves; the others' after it.
        now = np.stack([follow.now_of(history), *others_now])
        solution = self.controller.control(
            odometry.state, joints, odometry.executed, others=list(others), now=now, warm=warm
        )
        out = Outputs(stamp, times, joints, goal, solution.command, solution.path, hip_cov, facing)
        return out, solution

    def on_bodies(
        self,
        stamp: float,
        bodies: Mapping[int, npt.ArrayLike],
        confidences: Mapping[int, npt.ArrayLike] | None = None,
    ) -> People | None:
        """One message of several people: `People` once anyone in it is predicted, else None."""
        stamp = _seconds(stamp)
        frames = self._frames(bodies, confidences)  # every body checked before anything changes
        last = self.bodies_time
        if last is not None and stamp == last:
            self.duplicates += 1
            return None
        if last is not None and stamp < last:  # a bag played again: nobody is where they were
            self.people.clear()
            self.restarts += 1
            self.followed = self._follow_id
        self.bodies_time = stamp
        for body in [b for b in self.people if b not in frames]:
            if stamp - self.people[body].seen > self._timeout:
                del self.people[body]
                self.dropped += 1
                if self.followed == body and self._follow_id is None:
                    self.followed = None
        predictor = self.tracker.predictor
        ready: list[int] = []
        waiting: list[npt.NDArray[np.float64]] = []  # hips of those whose history is filling
        for body, (points, confidence) in frames.items():
            person = self.people.get(body)
            if person is None:
                person = self.people[body] = Person(Tracker(predictor, self.tracker.config), stamp)
            person.seen = stamp
            try:
                pushed = person.tracker.push(stamp, points, confidence)
            except FrameRefused:
                self.refused += 1
                continue
            if pushed.restarted:
                person.solution = None
                self.gaps += 1
            if person.tracker.ready:
                ready.append(body)
            elif np.isfinite(points[0, :2]).all():
                waiting.append(points[0, :2])
        if not ready:
            return None
        histories = np.stack([self.people[b].tracker.history() for b in ready])
        p = predictor.predict(histories)  # one batched call: the same bits as one by one
        joints = {b: p.joints[k] for k, b in enumerate(ready)}
        latest = {b: histories[k] for k, b in enumerate(ready)}
        if self.followed is None:
            self.followed = self.choose({b: h[-1, 0, :2] for b, h in latest.items()})
            self._forget_plan(self.followed)
        times = stamp + p.times
        f = self.followed
        if f not in joints:
            return People(stamp, times, joints, f)
        others = [joints[b] for b in ready if b != f]
        others_now = [follow.now_of(latest[b]) for b in ready if b != f]
        others += [hip[None] for hip in waiting]  # standing where seen: (1, 2)
        others_now += [np.concatenate([hip, [0.0, 0.0]]) for hip in waiting]
        person = self.people[f]
        k = ready.index(f)
        spread = None if p.hip_cov is None or p.facing_spread is None else (p.hip_cov[k], p.facing_spread[k])
        out, solution = self._answer(
            stamp, times, joints[f], latest[f], person.solution, others, others_now, spread
        )
        person.solution = solution if solution is not None else person.solution
        return People(stamp, times, joints, f, out)

    def choose(self, hips: Mapping[int, npt.NDArray[np.float64]]) -> int:
        """The body to follow when following starts, from each one's hip on the ground now: with
        odometry the nearest to the robot of those in front of it (its heading's half-plane),
        the nearest behind if nobody is in front; without, the nearest to the frame's origin (a
        camera's frame: the nearest to the camera). Ties go to the lower id."""
        odometry = self.odometry
        if odometry is None:
            return min(hips, key=lambda b: (math.hypot(*hips[b]), b))
        s = odometry.state
        c, si = math.cos(s.theta), math.sin(s.theta)

        def rank(b: int) -> tuple[bool, float, int]:
            dx, dy = float(hips[b][0]) - s.x, float(hips[b][1]) - s.y
            return (dx * c + dy * si < 0.0, math.hypot(dx, dy), b)

        return min(hips, key=rank)

    def _frames(
        self, bodies: Mapping[int, npt.ArrayLike], confidences: Mapping[int, npt.ArrayLike] | None
    ) -> dict[int, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64] | None]]:
        """Each body's frame as the model's 17 joints (and confidences), by increasing id."""
        if not isinstance(bodies, Mapping):
            raise ValueError(f"bodies must map body ids to points, got {type(bodies).__name__}")
        extra = set(confidences or {}) - set(bodies)
        if extra:
            raise ValueError(f"confidences for bodies not in the message: {sorted(extra)}")
        frames = {}
        for body in sorted(bodies, key=_body_id):
            points, confidence = bodies[body], None if confidences is None else confidences.get(body)
            try:
                if self.adapter is not None:
                    points, confidence = self.adapter(points, confidence)
                p = np.asarray(points, dtype=np.float64)
                c = None if confidence is None else np.asarray(confidence, dtype=np.float64)
            except (TypeError, ValueError) as e:  # not numbers, or the format's shape
                raise ValueError(f"body {body}: {e}") from None
            if p.shape != (NUM_JOINTS, 3) or (c is not None and c.shape != (NUM_JOINTS,)):
                got = f"{p.shape}" + ("" if c is None else f" and confidences of shape {c.shape}")
                raise ValueError(f"body {body}: joints must have shape ({NUM_JOINTS}, 3), got {got}")
            frames[_body_id(body)] = (p, c)
        return frames
