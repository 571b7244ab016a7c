"""The ROS 1 adapter of `FollowCore`: `python -m stpotr.ros` (or `stpotr ros`) runs it.

Topics (private names, remap as usual: `~skeleton:=/body_tracker/poses`):

- subscribes `~skeleton` (`geometry_msgs/PoseArray`): one pose per joint in the `~format`'s joint
  order (positions only; a NaN position is a missing joint); its header's stamp is the frame's time
  and its frame id the frame every output is in.
- subscribes `~bodies` (`visualization_msgs/MarkerArray`): several people in the convention of the
  Azure Kinect ROS driver's `body_tracking_data` (one marker per joint, id = body id * 100 + joint
  index in the `~format`'s order, one stamp and frame for all): one tracker per body id, dropped
  after `~body_timeout` s unseen; the followed person's outputs as below, every person's
  predicted skeletons on `~skeletons`, the others kept clear of by the controller
  (`stpotr.ros.FollowCore.on_bodies`).
- subscribes `~odom` (`nav_msgs/Odometry`): the robot's pose (position x, y and the yaw of its
  orientation), in the skeletons' frame (the node looks up no transforms), and the velocity it
  executed (`twist.twist.linear.x`, `angular.z`). Without it the node publishes no plan.
- publishes `~path` (`nav_msgs/Path`): the predicted hip, each pose stamped at its predicted time
  (0.1 ... 2.0 s after the input's stamp); `~skeletons` (`visualization_msgs/MarkerArray`): the
  predicted skeletons 0.5, 1.0, 1.5 and 2.0 s ahead as line lists for rviz; `~goal`
  (`geometry_msgs/PoseStamped`): the follow-ahead goal on the ground, facing the person's heading,
  stamped at the time it is for. One message each per input frame once the model's history is
  buffered (0.9 s for the bundled default).
- publishes, where the model carries a spread (the bundled default does), `~goal_covariance`
  (`geometry_msgs/PoseWithCovarianceStamped`: the goal with its covariance over x, y and yaw) and
  `~ellipses` (`visualization_msgs/MarkerArray`: the predicted hip's 90 % ellipses 0.5 ... 2.0 s
  ahead);
- publishes, once an odometry message has come, `~plan` (`nav_msgs/Path`): the robot's path
  planned by the follow-ahead controller (`stpotr.follow.Controller`), the pose after step k
  stamped k * 0.1 s after the input's stamp, for a robot without a local planner of its own or
  for rviz; and `~cmd_vel` (`geometry_msgs/Twist`): the command to send now, only with
  `~publish_cmd_vel` set (off by default, so the node never drives a robot unasked).

Parameters: `~format` (`h36m`: the model's 17 joints, or a `stpotr.skeletons` format), `~up`,
`~units` (the adapter's), `~distance` (m) and `~mode` (`ahead`, `beside-left`, `beside-right`) of
the goal (and of the controller: the robot keeps that distance and bearing from the person),
`~weights` (a weights file; default the bundled model), `~precision` (`f32`, `f16`, `bf16` or
`int8`: see the README), `~publish_cmd_vel` (bool, default false), `~frame_id` (the outputs' frame;
default the input's), `~follow_id` (the body followed on `~bodies`; -1, the default: the nearest
in front of the robot when following starts) and `~body_timeout` (s). `stpotr.ros.params` says
each one's range; a bad value stops the node with its reason.

ROS 1 is not a dependency of the wheel: on Debian `apt-get install ros-core python3-rospy
python3-geometry-msgs python3-nav-msgs python3-visualization-msgs`. When rospy is not on this
Python's path, the node looks in Debian's `/usr/lib/python3/dist-packages` (appended, so this
Python's own packages come first; ROS 2's message wheels, which reuse ROS 1's package names, are
then passed over for Debian's).
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import os
import sys
from collections.abc import Sequence
from types import ModuleType
from typing import Any

from . import params
from .bridge import Bridge
from .core import FollowCore

DEBIAN_DIST = "/usr/lib/python3/dist-packages"
APT = (
    "apt-get install ros-core python3-rospy python3-geometry-msgs python3-nav-msgs python3-visualization-msgs"
)


class DebianMessages(importlib.abc.MetaPathFinder):
    """ROS 2's PyPI message wheels (`stpotr[ros2]`) reuse ROS 1's package names (std_msgs,
    geometry_msgs, rosgraph_msgs, ...): with rospy from Debian, its message packages come from
    Debian too, whatever else is on the path."""

    def find_spec(
        self, name: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if "." in name or not os.path.isdir(os.path.join(DEBIAN_DIST, name, "msg")):
            return None
        return importlib.machinery.PathFinder.find_spec(name, [DEBIAN_DIST])


def import_ros() -> ModuleType:
    """rospy, from this Python's path or Debian's."""
    try:
        import rospy  # type: ignore[import-not-found]  # ROS 1 ships no type stubs
    except ImportError:
        if os.path.isdir(DEBIAN_DIST) and DEBIAN_DIST not in sys.path:
            sys.path.append(DEBIAN_DIST)
            if not any(isinstance(f, DebianMessages) for f in sys.meta_path):
                sys.meta_path.insert(0, DebianMessages())
            return import_ros()
        raise ImportError(f"the ROS node needs ROS 1's rospy: on Debian, {APT}") from None
    return rospy


class RosNode:
    """Subscribes, hands each message to the bridge, which calls the core and publishes."""

    def __init__(self, core: FollowCore, publish_cmd_vel: bool = False, frame_id: str = "") -> None:
        rospy = import_ros()
        from geometry_msgs.msg import (  # type: ignore[import-not-found, import-untyped]
            PoseArray,
            PoseStamped,
            PoseWithCovarianceStamped,
            Twist,
        )
        from nav_msgs.msg import Odometry, Path  # type: ignore[import-not-found, import-untyped]
        from visualization_msgs.msg import MarkerArray  # type: ignore[import-not-found, import-untyped]

        self.rospy, self.core = rospy, core
        publishers = {
            "path": rospy.Publisher("~path", Path, queue_size=1),
            "goal": rospy.Publisher("~goal", PoseStamped, queue_size=1),
            "skeletons": rospy.Publisher("~skeletons", MarkerArray, queue_size=1),
            "plan": rospy.Publisher("~plan", Path, queue_size=1),
            "goal_covariance": rospy.Publisher("~goal_covariance", PoseWithCovarianceStamped, queue_size=1),
            "ellipses": rospy.Publisher("~ellipses", MarkerArray, queue_size=1),
            # Not even advertised unless asked: nothing can drive the robot by mistake.
            "cmd_vel": rospy.Publisher("~cmd_vel", Twist, queue_size=1) if publish_cmd_vel else None,
        }
        logs = {"info": rospy.loginfo, "warn": rospy.logwarn}
        self.bridge = Bridge(
            core,
            publishers,
            nanoseconds=lambda stamp: stamp.to_nsec(),
            time=lambda ns: rospy.Time(0, ns),
            duration=lambda ns: rospy.Duration(0, ns),
            log=lambda level, text: logs[level](text),
            frame_id=frame_id,
        )
        b = self.bridge
        self.odom = rospy.Subscriber("~odom", Odometry, b.on_odometry, queue_size=10)
        self.sub = rospy.Subscriber("~skeleton", PoseArray, b.on_skeleton, queue_size=10)
        self.bodies = rospy.Subscriber("~bodies", MarkerArray, b.on_bodies, queue_size=10)


def main(argv: list[str] | None = None) -> int:
    rospy = import_ros()
    rospy.init_node("stpotr", argv=argv)
    given: dict[str, Any] = {}
    for p in params.PARAMS:
        if rospy.has_param(f"~{p.name}"):
            given[p.name] = rospy.get_param(f"~{p.name}")
    # Strict: a string "false" from a launch file must not turn the motors on.
    publish_cmd_vel = given.pop("publish_cmd_vel", False) in (True, "true", "True")
    core = params.core_of(given)  # ValueError: the first bad parameter's reason
    RosNode(core, publish_cmd_vel, str(given.get("frame_id", "")))
    rospy.loginfo(f"stpotr: following on {rospy.resolve_name('~skeleton')} ({given.get('format', 'h36m')})")
    rospy.spin()
    return 0
