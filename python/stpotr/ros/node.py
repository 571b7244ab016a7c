"""The ROS 1 adapter of `FollowCore`: `python -m stpotr.ros` (or `stpotr ros`) runs it.

Topics (private names, remap as usual: `~skeleton:=/body_tracker/poses`):

- subscribes `~skeleton` (`geometry_msgs/PoseArray`): one pose per joint in the `~format`'s joint
  order (positions only; a NaN position is a missing joint); its header's stamp is the frame's time
  and its frame id the frame every output is in.
- subscribes `~odom` (`nav_msgs/Odometry`): the robot's pose (position x, y and the yaw of its
  orientation), in the skeletons' frame (the node looks up no transforms), and the velocity it
  executed (`twist.twist.linear.x`, `angular.z`). Without it the node publishes no plan.
- publishes `~path` (`nav_msgs/Path`): the predicted hip, each pose stamped at its predicted time
  (0.1 ... 2.0 s after the input's stamp); `~skeletons` (`visualization_msgs/MarkerArray`): the
  predicted skeletons 0.5, 1.0, 1.5 and 2.0 s ahead as line lists for rviz; `~goal`
  (`geometry_msgs/PoseStamped`): the follow-ahead goal on the ground, facing the person's heading,
  stamped at the time it is for. One message each per input frame once the model's history is
  buffered (0.9 s for the bundled default).
- publishes, once an odometry message has come, `~plan` (`nav_msgs/Path`): the robot's path
  planned by the follow-ahead controller (`stpotr.follow.Controller`), the pose after step k
  stamped k * 0.1 s after the input's stamp, for a robot without a local planner of its own or
  for rviz; and `~cmd_vel` (`geometry_msgs/Twist`): the command to send now, only with
  `~publish_cmd_vel` set (off by default, so the node never drives a robot unasked).

Parameters: `~format` (`h36m`: the model's 17 joints, or a `stpotr.skeletons` format), `~up`,
`~units` (the adapter's), `~distance` (m) and `~mode` (`ahead`, `beside-left`, `beside-right`) of
the goal (and of the controller: the robot keeps that distance and bearing from the person),
`~weights` (a weights file; default the bundled model), `~precision` (`f32`, `f16`, `bf16` or
`int8`: see the README), `~publish_cmd_vel` (bool, default false).

ROS 1 is not a dependency of the wheel: on Debian `apt-get install ros-core python3-rospy
python3-geometry-msgs python3-nav-msgs python3-visualization-msgs`. When rospy is not on this
Python's path, the node looks in Debian's `/usr/lib/python3/dist-packages` (appended, so this
Python's own packages come first).
"""

from __future__ import annotations

import math
import os
import sys
from types import ModuleType
from typing import Any

import numpy as np

from ..predictor import Predictor
from ..skeleton import PARENTS
from ..skeletons import Adapter
from .core import FollowCore, Outputs

DEBIAN_DIST = "/usr/lib/python3/dist-packages"
APT = (
    "apt-get install ros-core python3-rospy python3-geometry-msgs python3-nav-msgs python3-visualization-msgs"
)
MARKED_FRAMES = (4, 9, 14, 19)  # 0.5, 1.0, 1.5, 2.0 s ahead
BONES = [(PARENTS[j], j) for j in range(1, len(PARENTS))]


def import_ros() -> ModuleType:
    """rospy, from this Python's path or Debian's."""
    try:
        import rospy  # type: ignore[import-not-found]  # ROS 1 ships no type stubs
    except ImportError:
        if os.path.isdir(DEBIAN_DIST) and DEBIAN_DIST not in sys.path:
            sys.path.append(DEBIAN_DIST)
            return import_ros()
        raise ImportError(f"the ROS node needs ROS 1's rospy: on Debian, {APT}") from None
    return rospy


class RosNode:
    """Subscribes, converts, calls the core, publishes."""

    def __init__(self, core: FollowCore, publish_cmd_vel: bool = False) -> None:
        rospy = import_ros()
        from geometry_msgs.msg import PoseArray, PoseStamped, Twist  # type: ignore[import-not-found]
        from nav_msgs.msg import Odometry, Path  # type: ignore[import-not-found]
        from visualization_msgs.msg import MarkerArray  # type: ignore[import-not-found]

        self.rospy, self.core = rospy, core
        self.path = rospy.Publisher("~path", Path, queue_size=1)
        self.goal = rospy.Publisher("~goal", PoseStamped, queue_size=1)
        self.markers = rospy.Publisher("~skeletons", MarkerArray, queue_size=1)
        self.plan = rospy.Publisher("~plan", Path, queue_size=1)
        # Not even advertised unless asked: nothing can drive the robot by mistake.
        self.cmd_vel = rospy.Publisher("~cmd_vel", Twist, queue_size=1) if publish_cmd_vel else None
        self.odom_frame: str | None = None
        self.odom = rospy.Subscriber("~odom", Odometry, self.on_odometry, queue_size=10)
        self.sub = rospy.Subscriber("~skeleton", PoseArray, self.on_message, queue_size=10)

    def on_odometry(self, msg: Any) -> None:
        p, q, twist = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        try:
            self.core.on_odometry(msg.header.stamp.to_sec(), p.x, p.y, yaw, twist.linear.x, twist.angular.z)
        except ValueError as e:  # a NaN from a driver: say so, keep the last good pose
            self.rospy.logwarn_throttle(5.0, f"stpotr: odometry message skipped: {e}")
            return
        self.odom_frame = msg.header.frame_id

    def on_message(self, msg: Any) -> None:
        points = np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses], dtype=np.float64)
        core = self.core
        before = (core.restarts, core.tracker.restarts, core.duplicates)
        try:
            out = core.on_skeleton(msg.header.stamp.to_sec(), points)
        except ValueError as e:  # a message of the wrong size or format: say so, keep running
            self.rospy.logwarn_throttle(5.0, f"stpotr: skeleton message skipped: {e}")
            return
        if core.restarts > before[0]:
            self.rospy.logwarn(f"stpotr: skeleton stamps went back: restarted ({core.restarts} so far)")
        if core.tracker.restarts > before[1]:
            self.rospy.logwarn_throttle(
                5.0, f"stpotr: a pause over {core.tracker.config.max_gap} s between skeletons: restarted"
            )
        if core.duplicates > before[2]:
            self.rospy.loginfo_throttle(
                30.0, f"stpotr: {core.duplicates} skeleton messages repeated the last stamp and were dropped"
            )
        if out is not None:
            if self.odom_frame is not None and self.odom_frame != msg.header.frame_id:
                self.rospy.logwarn_throttle(
                    30.0,
                    f"stpotr: odometry in {self.odom_frame!r}, skeletons in {msg.header.frame_id!r}: "
                    "the plan assumes one frame",
                )
            self.publish(out, msg.header.frame_id)

    def publish(self, out: Outputs, frame_id: str) -> None:
        from geometry_msgs.msg import (  # type: ignore[import-not-found]
            Point,
            Pose,
            PoseStamped,
            Quaternion,
            Twist,
            Vector3,
        )
        from nav_msgs.msg import Path  # type: ignore[import-not-found]
        from std_msgs.msg import ColorRGBA, Header  # type: ignore[import-not-found]
        from visualization_msgs.msg import Marker, MarkerArray  # type: ignore[import-not-found]

        rospy = self.rospy

        def header(t: float) -> Any:
            return Header(stamp=rospy.Time.from_sec(t), frame_id=frame_id)

        def point(p: np.ndarray) -> Any:
            return Point(float(p[0]), float(p[1]), float(p[2]))

        def facing(theta: float) -> Any:
            return Quaternion(0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2))

        flat = Quaternion(0.0, 0.0, 0.0, 1.0)
        path = Path(header=header(out.stamp))
        path.poses = [
            PoseStamped(header=header(t), pose=Pose(position=point(p), orientation=flat))
            for t, p in zip(out.times, out.path, strict=True)
        ]
        g = out.goal
        goal_time = out.stamp + g.step * (out.times[0] - out.stamp)
        at_goal = Pose(position=Point(g.x, g.y, 0.0), orientation=facing(g.theta))
        goal = PoseStamped(header=header(goal_time), pose=at_goal)
        markers = MarkerArray()
        for i, k in enumerate(MARKED_FRAMES):
            m = Marker(header=header(out.times[k]), ns="stpotr", id=i, type=Marker.LINE_LIST)
            m.action = Marker.ADD
            m.pose.orientation = flat
            m.scale.x = 0.02
            m.color = ColorRGBA(0.1, 0.5, 1.0, 1.0 - 0.2 * i)
            m.lifetime = rospy.Duration(0.5)
            m.points = [point(out.joints[k, j]) for bone in BONES for j in bone]
            markers.markers.append(m)
        self.path.publish(path)
        self.goal.publish(goal)
        self.markers.publish(markers)
        if out.plan is not None:
            dt = self.core.controller.dt
            plan = Path(header=header(out.stamp))
            plan.poses = [
                PoseStamped(
                    header=header(out.stamp + (k + 1) * dt),
                    pose=Pose(position=Point(float(x), float(y), 0.0), orientation=facing(float(theta))),
                )
                for k, (x, y, theta) in enumerate(out.plan)
            ]
            self.plan.publish(plan)
        if out.command is not None and self.cmd_vel is not None:
            v, omega = out.command
            self.cmd_vel.publish(Twist(linear=Vector3(v, 0.0, 0.0), angular=Vector3(0.0, 0.0, omega)))


def main(argv: list[str] | None = None) -> int:
    rospy = import_ros()
    rospy.init_node("stpotr", argv=argv)
    fmt = rospy.get_param("~format", "h36m")
    adapter = None
    if fmt != "h36m":
        adapter = Adapter(fmt, up=rospy.get_param("~up", "+z"), units=rospy.get_param("~units", "m"))
    weights = rospy.get_param("~weights", "") or None
    from .. import follow

    goal = follow.GoalConfig(
        float(rospy.get_param("~distance", follow.GoalConfig().distance)),
        rospy.get_param("~mode", "ahead"),
    )
    precision = rospy.get_param("~precision", "f32")
    # Strict: a string "false" from a launch file must not turn the motors on.
    publish_cmd_vel = rospy.get_param("~publish_cmd_vel", False) in (True, "true", "True")
    RosNode(FollowCore(Predictor.load(weights, precision=precision), adapter, goal=goal), publish_cmd_vel)
    rospy.loginfo(f"stpotr: following on {rospy.resolve_name('~skeleton')} ({fmt})")
    rospy.spin()
    return 0
