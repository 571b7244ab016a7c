"""The ROS 1 node: `python -m stpotr.ros` (or `stpotr ros`). `core.FollowCore` does the work
without middleware; `node` is the rospy adapter (ROS imports only there)."""

from .core import FollowCore, Outputs

__all__ = ["FollowCore", "Outputs"]
