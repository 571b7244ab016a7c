"""The ROS 2 node: `python -m stpotr.ros2` (or `stpotr ros2`). The work is `stpotr.ros.FollowCore`
and the message handling `stpotr.ros.bridge`, shared with the ROS 1 node; `node` is the rclpy
adapter (ROS imports only there, when it runs)."""
