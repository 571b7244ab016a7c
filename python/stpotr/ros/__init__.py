"""The ROS 1 node: `python -m stpotr.ros` (or `stpotr ros`). `core.FollowCore` does the work
without middleware, for one person (`on_skeleton`) or several (`on_bodies`); `bridge` and
`params` are what the ROS 1 node (`node`, the rospy adapter) and the ROS 2 node (`stpotr.ros2`)
share, without importing ROS until a node runs."""

from .core import FollowCore, Outputs, People

__all__ = ["FollowCore", "Outputs", "People"]
