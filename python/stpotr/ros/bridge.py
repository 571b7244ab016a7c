"""What the ROS 1 and the ROS 2 node share: messages in, the core, messages out, and what to log.
The message classes have the same modules, names and fields in both ROS versions; what differs
(reading and making a stamp, making a duration, logging) the node passes in. Stamps are kept as
integer nanoseconds, so every output stamp is the input's plus an exact offset."""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import follow
from ..predictor import FRAME_RATE
from ..skeleton import PARENTS
from . import params
from .core import MARKER_STRIDE, FollowCore, Outputs, bodies_from_markers

MARKED_FRAMES = (4, 9, 14, 19)  # 0.5, 1.0, 1.5, 2.0 s ahead
BONES = [(PARENTS[j], j) for j in range(1, len(PARENTS))]
BONE_ENDS = np.array(BONES).ravel()  # a line list's points: each bone's two ends
FRAME_NS = round(1e9 / FRAME_RATE)  # the predicted frames' spacing
FOLLOWED_RGB, OTHERS_RGB = (0.1, 0.5, 1.0), (0.6, 0.6, 0.6)
MARKER_LIFETIME_NS = 500_000_000
WARN_EVERY_S, INFO_EVERY_S = 5.0, 30.0  # how often a repeated note is logged

Log = Callable[[str, str], None]  # level ("info" or "warn"), text


def seconds(ns: int) -> float:
    """A stamp in nanoseconds as the core's seconds."""
    return ns / 1e9


def yaw_of(q: Any) -> float:
    """The yaw of a geometry_msgs/Quaternion."""
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def _module(name: str) -> Any:
    return importlib.import_module(name)


class Bridge:
    """Converts each message in, calls the core, publishes its answer and logs what a user should
    know (a malformed message, a restart, a dropped body), each kind at most every few seconds.

    `publishers`: "path", "goal", "skeletons", "plan", "goal_covariance" and "ellipses" (where the
    model carries a spread) and, when asked for, "cmd_vel" (None or absent: not published).
    `nanoseconds(stamp)` reads a message's stamp, `time(ns)` and
    `duration(ns)` make them; `frame_id`: the outputs' frame, empty for the input's."""

    def __init__(
        self,
        core: FollowCore,
        publishers: dict[str, Any],
        *,
        nanoseconds: Callable[[Any], int],
        time: Callable[[int], Any],
        duration: Callable[[int], Any],
        log: Log,
        frame_id: str = "",
    ) -> None:
        geometry, nav = _module("geometry_msgs.msg"), _module("nav_msgs.msg")
        std, visualization = _module("std_msgs.msg"), _module("visualization_msgs.msg")
        self.Point, self.Pose, self.PoseStamped = geometry.Point, geometry.Pose, geometry.PoseStamped
        self.PoseWithCovarianceStamped = geometry.PoseWithCovarianceStamped
        self.Quaternion, self.Twist, self.Vector3 = geometry.Quaternion, geometry.Twist, geometry.Vector3
        self.Path, self.ColorRGBA, self.Header = nav.Path, std.ColorRGBA, std.Header
        self.Marker, self.MarkerArray = visualization.Marker, visualization.MarkerArray
        self.core, self.publishers = core, publishers
        self.nanoseconds, self.time, self.duration, self.log = nanoseconds, time, duration, log
        self.frame_id = frame_id
        self.odom_frame: str | None = None
        self.malformed = 0
        self._logged: dict[str, float] = {}

    def note(self, key: str, level: str, text: str, every: float = WARN_EVERY_S) -> None:
        """Log `text` unless a note of the same `key` was logged less than `every` s ago."""
        now = time.monotonic()
        if now - self._logged.get(key, -math.inf) >= every:
            self._logged[key] = now
            self.log(level, text)

    # Messages in.

    def on_odometry(self, msg: Any) -> None:
        """nav_msgs/Odometry: the robot's pose in the skeletons' frame and the velocity it executed."""
        p, q, twist = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        try:
            stamp = seconds(self.nanoseconds(msg.header.stamp))
            self.core.on_odometry(stamp, p.x, p.y, yaw_of(q), twist.linear.x, twist.angular.z)
        except ValueError as e:  # a NaN from a driver: say so, keep the last good pose
            self.note("odometry", "warn", f"stpotr: odometry message skipped: {e}")
            return
        self.odom_frame = msg.header.frame_id

    def on_skeleton(self, msg: Any) -> None:
        """geometry_msgs/PoseArray: one person, one pose per joint in the format's order."""
        poses = [(p.position.x, p.position.y, p.position.z) for p in msg.poses]
        points = np.array(poses, dtype=np.float64).reshape(-1, 3)
        stamp = self.nanoseconds(msg.header.stamp)
        out = self._call("skeleton", lambda: self.core.on_skeleton(seconds(stamp), points))
        if out is not None:
            self._send(stamp, msg.header.frame_id, {0: out.joints}, 0, out)

    def on_bodies(self, msg: Any) -> None:
        """visualization_msgs/MarkerArray in the Azure Kinect driver's convention: one marker per
        joint, id = body id * 100 + joint index, all with one stamp and frame (DELETE ones and an
        array without markers carry no frame, and are skipped)."""
        markers = [m for m in msg.markers if m.action == self.Marker.ADD]
        if not markers:
            return
        header = markers[0].header
        stamp = self.nanoseconds(header.stamp)

        def call() -> Any:
            if any(
                self.nanoseconds(m.header.stamp) != stamp or m.header.frame_id != header.frame_id
                for m in markers
            ):
                raise ValueError("the markers of one message must share one stamp and one frame id")
            points = [(m.pose.position.x, m.pose.position.y, m.pose.position.z) for m in markers]
            bodies = bodies_from_markers([m.id for m in markers], points, self.core.joint_count)
            return self.core.on_bodies(seconds(stamp), bodies)

        people = self._call("bodies", call)
        if people is not None:
            self._send(stamp, header.frame_id, people.joints, people.followed, people.outputs)

    def _call(self, kind: str, call: Callable[[], Any]) -> Any:
        """`call()`'s answer, None for a malformed message (counted and logged), and notes on what
        the call changed."""
        core = self.core
        before = (core.restarts, core.gaps, core.duplicates, core.dropped, core.followed, set(core.people))
        try:
            out = call()
        except ValueError as e:  # a message of the wrong size or format: say so, keep running
            self.malformed += 1
            self.note(
                kind, "warn", f"stpotr: {kind} message skipped ({self.malformed} malformed so far): {e}"
            )
            return None
        restarts, gaps, duplicates, dropped, followed, people = before
        if core.restarts > restarts:
            self.note("restart", "warn", f"stpotr: stamps went back: restarted ({core.restarts} so far)", 0.0)
        if core.gaps > gaps:
            gap = core.tracker.config.max_gap
            self.note("gap", "warn", f"stpotr: a pause over {gap:g} s in someone's skeletons: restarted")
        if core.duplicates > duplicates:
            self.note(
                "duplicate",
                "info",
                f"stpotr: {core.duplicates} messages repeated the last stamp and were dropped",
                INFO_EVERY_S,
            )
        if core.dropped > dropped:
            gone = ", ".join(map(str, sorted(people - set(core.people))))
            left = len(core.people)
            text = f"stpotr: dropped body {gone}: unseen for over {core.timeout:g} s ({left} tracked)"
            self.note("dropped", "info", text, 0.0)
        self._note_followed(followed)
        return out

    def _note_followed(self, before: int | None) -> None:
        if self.core.followed != before:
            now = "nobody" if self.core.followed is None else f"body {self.core.followed}"
            self.note("followed", "info", f"stpotr: following {now}", 0.0)

    # Messages out.

    def _send(
        self,
        stamp: int,
        frame: str,
        joints: Mapping[int, npt.NDArray[np.float64]],
        followed: int | None,
        out: Outputs | None,
    ) -> None:
        frame = self.frame_id or frame
        pub = self.publishers
        if out is not None:
            pub["path"].publish(self.path_msg(stamp, frame, out.path))
            pub["goal"].publish(self.goal_msg(stamp, frame, out.goal))
            cov = out.goal_covariance
            if cov is not None and out.hip_cov is not None:
                if pub.get("goal_covariance") is not None:
                    pub["goal_covariance"].publish(self.goal_covariance_msg(stamp, frame, out.goal, cov))
                if pub.get("ellipses") is not None:
                    pub["ellipses"].publish(self.ellipses_msg(stamp, frame, out.path, out.hip_cov))
        pub["skeletons"].publish(self.skeletons_msg(stamp, frame, joints, followed))
        if out is None:
            return
        if self.odom_frame is not None and self.odom_frame != frame:
            self.note(
                "frames",
                "warn",
                f"stpotr: odometry in {self.odom_frame!r}, outputs in {frame!r}: the plan assumes one frame",
                INFO_EVERY_S,
            )
        if out.plan is not None:
            pub["plan"].publish(self.plan_msg(stamp, frame, out.plan))
        if out.command is not None and pub.get("cmd_vel") is not None:
            pub["cmd_vel"].publish(self.twist_msg(out.command))

    def header(self, ns: int, frame: str) -> Any:
        return self.Header(stamp=self.time(ns), frame_id=frame)

    def pose(self, x: float, y: float, z: float, theta: float = 0.0) -> Any:
        """A pose at x, y, z facing `theta` about z."""
        q = self.Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))
        return self.Pose(position=self.Point(x=x, y=y, z=z), orientation=q)

    def path_msg(self, stamp: int, frame: str, hips: npt.NDArray[np.float64]) -> Any:
        """nav_msgs/Path: the predicted hip, frame k stamped (k + 1) frames after `stamp`."""
        path = self.Path(header=self.header(stamp, frame))
        path.poses = [
            self.PoseStamped(
                header=self.header(stamp + (k + 1) * FRAME_NS, frame), pose=self.pose(*map(float, p))
            )
            for k, p in enumerate(hips)
        ]
        return path

    def goal_msg(self, stamp: int, frame: str, goal: follow.Goal) -> Any:
        """geometry_msgs/PoseStamped: the goal on the ground, facing the person's heading,
        stamped at the time it is for."""
        at = self.pose(goal.x, goal.y, 0.0, goal.theta)
        return self.PoseStamped(header=self.header(stamp + goal.step * FRAME_NS, frame), pose=at)

    def goal_covariance_msg(
        self, stamp: int, frame: str, goal: follow.Goal, cov: npt.NDArray[np.float64]
    ) -> Any:
        """geometry_msgs/PoseWithCovarianceStamped: the goal with its covariance over x, y and yaw
        (`Outputs.goal_covariance`); z, roll and pitch are fixed on the ground (variance 0)."""
        msg = self.PoseWithCovarianceStamped(header=self.header(stamp + goal.step * FRAME_NS, frame))
        msg.pose.pose = self.pose(goal.x, goal.y, 0.0, goal.theta)
        full = np.zeros((6, 6))
        at = [0, 1, 5]  # x, y, yaw in the message's (x, y, z, roll, pitch, yaw)
        full[np.ix_(at, at)] = cov
        msg.pose.covariance = [float(v) for v in full.ravel()]
        return msg

    def ellipses_msg(
        self, stamp: int, frame: str, hips: npt.NDArray[np.float64], cov: npt.NDArray[np.float64]
    ) -> Any:
        """visualization_msgs/MarkerArray: the followed person's hip 0.5 ... 2.0 s ahead, each as a
        flat cylinder on the ground spanning its calibrated 90 % ellipse."""
        radius = self.core.tracker.predictor.spread_radius("hip", 0.9)
        markers = self.MarkerArray()
        for i, k in enumerate(MARKED_FRAMES):
            values, vectors = np.linalg.eigh(cov[k])
            m = self.Marker(header=self.header(stamp + (k + 1) * FRAME_NS, frame), ns="stpotr_spread")
            m.id, m.type, m.action = i, self.Marker.CYLINDER, self.Marker.ADD
            yaw = math.atan2(vectors[1, 1], vectors[0, 1])  # the major axis
            m.pose = self.pose(float(hips[k, 0]), float(hips[k, 1]), 0.01, yaw)
            width = 2 * float(radius[k]) * np.sqrt(np.maximum(values, 0.0))
            m.scale.x, m.scale.y, m.scale.z = float(width[1]), float(width[0]), 0.02
            r, g, b = FOLLOWED_RGB
            m.color = self.ColorRGBA(r=r, g=g, b=b, a=0.4 - 0.08 * i)
            m.lifetime = self.duration(MARKER_LIFETIME_NS)
            markers.markers.append(m)
        return markers

    def skeletons_msg(
        self, stamp: int, frame: str, joints: Mapping[int, npt.NDArray[np.float64]], followed: int | None
    ) -> Any:
        """visualization_msgs/MarkerArray: each person's predicted skeletons 0.5 ... 2.0 s ahead as
        line lists, marker id = body id * 100 + i (the driver's ids), the followed one in blue."""
        markers = self.MarkerArray()
        for body, frames in joints.items():
            r, g, b = FOLLOWED_RGB if body == followed else OTHERS_RGB
            for i, k in enumerate(MARKED_FRAMES):
                m = self.Marker(header=self.header(stamp + (k + 1) * FRAME_NS, frame), ns="stpotr")
                m.id, m.type, m.action = body * MARKER_STRIDE + i, self.Marker.LINE_LIST, self.Marker.ADD
                m.pose.orientation.w = 1.0
                m.scale.x = 0.02
                m.color = self.ColorRGBA(r=r, g=g, b=b, a=1.0 - 0.2 * i)
                m.lifetime = self.duration(MARKER_LIFETIME_NS)
                m.points = [self.Point(x=x, y=y, z=z) for x, y, z in frames[k, BONE_ENDS].tolist()]
                markers.markers.append(m)
        return markers

    def plan_msg(self, stamp: int, frame: str, plan: npt.NDArray[np.float64]) -> Any:
        """nav_msgs/Path: the robot's planned path, the pose after step k stamped at its end."""
        dt = round(self.core.controller.dt * 1e9)
        path = self.Path(header=self.header(stamp, frame))
        path.poses = [
            self.PoseStamped(
                header=self.header(stamp + (k + 1) * dt, frame), pose=self.pose(x, y, 0.0, theta)
            )
            for k, (x, y, theta) in enumerate(plan.tolist())
        ]
        return path

    def twist_msg(self, command: follow.Command) -> Any:
        v, omega = command
        return self.Twist(linear=self.Vector3(x=v, y=0.0, z=0.0), angular=self.Vector3(x=0.0, y=0.0, z=omega))

    def apply(self, changes: Mapping[str, object]) -> None:
        """Run-time parameter changes: the core's and `frame_id` (ValueError, nothing changed)."""
        core_changes = {k: v for k, v in changes.items() if k not in ("frame_id", "publish_cmd_vel")}
        for name in ("frame_id", "publish_cmd_vel"):
            if name in changes and (reason := params.check(name, changes[name])) is not None:
                raise ValueError(reason)
        before = self.core.followed
        params.apply(self.core, core_changes)
        self._note_followed(before)
        if "frame_id" in changes:
            self.frame_id = str(changes["frame_id"])
