"""The far side of the ROS 2 node's end-to-end test, a process of its own (ROS 2's messages never
meet ROS 1's in the test process): it waits until every topic and the parameter service are
matched, plays a script of inputs and parameter changes, records every output as plain values
and writes them as JSON. Run with the loopback environment only (tests/ros2_loopback.py).

    python tests/ros2_peer.py SCRIPT.json OUT.json

SCRIPT: {"node": "/stpotr", "gap_s": 0.03, "timeout_s": 60, "expect": {"path": 5, ...},
"steps": [...]}, each step one of {"op": "odom", "stamp": ns, "frame": f, "x", "y", "yaw"},
{"op": "skeleton", "stamp": ns, "frame": f, "points": [[x, y, z], ...]}, {"op": "bodies",
"stamp": ns, "frame": f, "markers": [[id, x, y, z], ...]}, {"op": "param", "name": n, "value": v},
{"op": "wait", "s": seconds}.
OUT: {"params": [{"name", "successful", "reason"}, ...], "received": {topic: [message, ...]}}.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from std_msgs.msg import Header
from visualization_msgs.msg import Marker, MarkerArray

NS = 10**9
OUTPUTS = {
    "path": PathMsg,
    "goal": PoseStamped,
    "skeletons": MarkerArray,
    "plan": PathMsg,
    "cmd_vel": Twist,
    "goal_covariance": PoseWithCovarianceStamped,
    "ellipses": MarkerArray,
}


def ns_of(stamp: Any) -> int:
    return int(stamp.sec) * NS + int(stamp.nanosec)


def header(ns: int, frame: str) -> Header:
    return Header(stamp=Time(sec=ns // NS, nanosec=ns % NS), frame_id=frame)


def pose_of(p: Any) -> list[float]:
    return [p.position.x, p.position.y, p.position.z, p.orientation.z, p.orientation.w]


def record(topic: str, msg: Any) -> dict[str, Any]:
    if topic in ("path", "plan"):
        poses = [[ns_of(p.header.stamp), p.header.frame_id, *pose_of(p.pose)] for p in msg.poses]
        return {"stamp": ns_of(msg.header.stamp), "frame": msg.header.frame_id, "poses": poses}
    if topic == "goal":
        return {"stamp": ns_of(msg.header.stamp), "frame": msg.header.frame_id, "pose": pose_of(msg.pose)}
    if topic == "goal_covariance":
        pose = pose_of(msg.pose.pose)
        return {
            "stamp": ns_of(msg.header.stamp),
            "frame": msg.header.frame_id,
            "pose": pose,
            "cov": list(msg.pose.covariance),
        }
    if topic == "ellipses":
        ms = [
            {"ns": m.ns, "stamp": ns_of(m.header.stamp), "scale": [m.scale.x, m.scale.y]} for m in msg.markers
        ]
        return {"markers": ms}
    if topic == "skeletons":
        markers = [
            {
                "id": m.id,
                "ns": m.ns,
                "stamp": ns_of(m.header.stamp),
                "frame": m.header.frame_id,
                "points": [[p.x, p.y, p.z] for p in m.points],
            }
            for m in msg.markers
        ]
        return {"markers": markers}
    return {"v": msg.linear.x, "omega": msg.angular.z}


def message(step: dict[str, Any]) -> Any:
    h = header(step["stamp"], step["frame"])
    if step["op"] == "odom":
        odom = Odometry(header=h)
        odom.pose.pose.position = Point(x=step["x"], y=step["y"], z=0.0)
        q = odom.pose.pose.orientation
        q.z, q.w = math.sin(step["yaw"] / 2), math.cos(step["yaw"] / 2)
        return odom
    if step["op"] == "skeleton":
        return PoseArray(header=h, poses=[Pose(position=Point(x=x, y=y, z=z)) for x, y, z in step["points"]])
    markers = []
    for marker_id, x, y, z in step["markers"]:
        m = Marker(header=h, id=marker_id, type=Marker.SPHERE, action=Marker.ADD)
        m.pose.position = Point(x=x, y=y, z=z)
        markers.append(m)
    return MarkerArray(markers=markers)


def main(script_path: str, out_path: str) -> int:
    script = json.loads(Path(script_path).read_text())
    target, deadline = script["node"], time.monotonic() + script.get("timeout_s", 60)
    rclpy.init()
    node = rclpy.create_node("stpotr_test_peer")
    received: dict[str, list[dict[str, Any]]] = {k: [] for k in OUTPUTS}
    subs = [
        node.create_subscription(
            kind, f"{target}/{topic}", lambda m, t=topic: received[t].append(record(t, m)), 100
        )
        for topic, kind in OUTPUTS.items()
    ]
    pubs = {
        "skeleton": node.create_publisher(PoseArray, f"{target}/skeleton", 100),
        "bodies": node.create_publisher(MarkerArray, f"{target}/bodies", 100),
        "odom": node.create_publisher(Odometry, f"{target}/odom", 100),
    }
    client = node.create_client(SetParameters, f"{target}/set_parameters")

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.005)

    try:
        # A publisher that starts before discovery is done loses its first messages.
        needed = [
            s
            for s, topic in zip(subs, OUTPUTS, strict=True)
            if topic != "cmd_vel" or "cmd_vel" in script.get("expect", {})
        ]
        while (
            any(p.get_subscription_count() == 0 for p in pubs.values())
            or any(s.get_publisher_count() == 0 for s in needed)
            or not client.service_is_ready()
        ):
            if time.monotonic() > deadline:
                print("stpotr_test_peer: the node never matched", file=sys.stderr)
                return 2
            spin(0.05)
        spin(0.2)
        results = []
        for step in script["steps"]:
            if step["op"] == "param":
                future = client.call_async(
                    SetParameters.Request(
                        parameters=[Parameter(step["name"], value=step["value"]).to_parameter_msg()]
                    )
                )
                while not future.done() and time.monotonic() < deadline:
                    rclpy.spin_once(node, timeout_sec=0.01)
                result = future.result().results[0] if future.done() else None
                results.append(
                    {
                        "name": step["name"],
                        "successful": bool(result and result.successful),
                        "reason": "" if result is None else result.reason,
                    }
                )
                continue
            if step["op"] == "wait":
                spin(step["s"])
                continue
            pubs[step["op"]].publish(message(step))
            spin(script.get("gap_s", 0.03))
        expect = script.get("expect", {})
        while any(len(received[k]) < n for k, n in expect.items()) and time.monotonic() < deadline:
            spin(0.05)
        spin(script.get("settle_s", 0.3))  # anything beyond the expected would show too
        Path(out_path).write_text(json.dumps({"params": results, "received": received}))
        return 0
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
