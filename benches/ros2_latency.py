"""Latency of the ROS 2 node, skeleton message in to path out (a benchmark, not a test).

    python benches/ros2_latency.py [--frames 300] [--rate 30] [--out docs/results/ros2_latency.json]

For each case a fresh node (`python -m stpotr.ros2`, the bundled model, its default parameters)
runs as its own process, and this process publishes a stream at `--rate` Hz with the robot's
odometry (so every frame is predicted, and planned around the others, as on a robot) and
subscribes to `~/path`: the latency of a frame is from just before its message is published to
the arrival of the path stamped with it, both read on this process's clock. Cases: one person
on `~/skeleton` (`geometry_msgs/PoseArray`), one and five people on `~/bodies`
(`visualization_msgs/MarkerArray`, the Azure Kinect driver's ids; the model's 17 joints each).
Frames before the model's history is full give no path; the first second of paths is left out.
Fast DDS runs on loopback only (tests/ros2_loopback.py), checked before anything starts.
Prints and writes p50 / p99 / max with the machine it ran on.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benches"))
sys.path.insert(1, str(ROOT))
from control_step import machine  # noqa: E402

import stpotr  # noqa: E402
from tests.ros2_loopback import loopback_env, loopback_problems  # noqa: E402
from tests.walkers import walker  # noqa: E402

NS = 10**9
LANES = (0.0, -1.5, 1.5, -3.0, 3.0)  # y of each person's walk; the first is followed
WARM_S = 1.0


def stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms)
    p50, p99 = np.percentile(a, [50, 99])
    return {"p50_ms": float(p50), "p99_ms": float(p99), "max_ms": float(a.max())}


def rclpy_version() -> str:
    try:
        return importlib.metadata.version("ros-rclpy") + " (PyPI's wheels)"
    except importlib.metadata.PackageNotFoundError:
        return "(a sourced ROS 2)"


def run_case(
    name: str, topic: str, people: int, frames: int, rate: float, env: dict[str, str]
) -> dict[str, Any]:
    import rclpy
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Point, Pose, PoseArray
    from nav_msgs.msg import Odometry, Path
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Header
    from visualization_msgs.msg import Marker, MarkerArray

    node_name = f"stpotr_bench_{name}"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "stpotr.ros2",
            "--ros-args",
            "-r",
            f"__node:={node_name}",
            "-p",
            "follow_id:=1",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    bench = rclpy.create_node(f"{node_name}_peer")
    sent: dict[int, float] = {}
    arrived: dict[int, float] = {}

    def on_path(msg: Any) -> None:
        arrived[msg.header.stamp.sec * NS + msg.header.stamp.nanosec] = time.perf_counter()

    kind = PoseArray if topic == "skeleton" else MarkerArray
    pub = bench.create_publisher(kind, f"/{node_name}/{topic}", 10)
    odom_pub = bench.create_publisher(Odometry, f"/{node_name}/odom", 10)
    sub = bench.create_subscription(Path, f"/{node_name}/path", on_path, 100)
    executor = SingleThreadedExecutor()
    executor.add_node(bench)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + 120
        while pub.get_subscription_count() == 0 or odom_pub.get_subscription_count() == 0:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"{name}: the node never matched")
            time.sleep(0.05)
        while sub.get_publisher_count() == 0:
            time.sleep(0.05)
        time.sleep(0.5)
        t0 = 1_700_000_000 * NS
        odom = Odometry(header=Header(stamp=Time(sec=t0 // NS), frame_id="odom"))
        odom.pose.pose.position = Point(x=2.0, y=0.5, z=0.0)
        odom.pose.pose.orientation.w = 1.0
        odom_pub.publish(odom)
        time.sleep(0.2)
        start = time.perf_counter()
        for k in range(frames):
            stamp = t0 + round(k * NS / rate)
            header = Header(stamp=Time(sec=stamp // NS, nanosec=stamp % NS), frame_id="odom")
            bodies = {b + 1: walker(k / rate, y, seed=b) for b, y in enumerate(LANES[:people])}
            if topic == "skeleton":
                poses = [Pose(position=Point(x=x, y=y, z=z)) for x, y, z in bodies[1].tolist()]
                msg: Any = PoseArray(header=header, poses=poses)
            else:
                msg = MarkerArray()
                for body, frame in bodies.items():
                    for j, (x, y, z) in enumerate(frame.tolist()):
                        m = Marker(header=header, id=body * 100 + j, type=Marker.SPHERE)
                        m.pose.position = Point(x=x, y=y, z=z)
                        msg.markers.append(m)
            while time.perf_counter() - start < k / rate:  # the stream's pace
                time.sleep(max(0.0, k / rate - (time.perf_counter() - start) - 0.0005))
            sent[stamp] = time.perf_counter()
            pub.publish(msg)
        time.sleep(1.0)
    finally:
        executor.shutdown()
        bench.destroy_node()
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
    # From a second after the model's history is full.
    first = t0 + round(((stpotr.Predictor.load().history_frames - 1) / 10 + WARM_S) * NS)
    counted = [s for s in sent if s >= first]
    latency = [(arrived[s] - sent[s]) * 1e3 for s in counted if s in arrived]
    lost = len(counted) - len(latency)
    return {"topic": f"~/{topic}", "people": people, "frames": len(counted), "lost": lost} | stats(latency)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--rate", type=float, default=30.0, help="input messages per second")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    env = loopback_env()
    problems = loopback_problems(env)
    if problems:
        sys.exit("refusing to start ROS 2 off loopback: " + "; ".join(problems))
    os.environ.clear()
    os.environ.update(env)  # before rclpy reads it
    import rclpy

    rclpy.init()
    try:
        cases = {
            "one_person_skeleton": run_case("one_skeleton", "skeleton", 1, args.frames, args.rate, env),
            "one_person_bodies": run_case("one_bodies", "bodies", 1, args.frames, args.rate, env),
            "five_people_bodies": run_case("five_bodies", "bodies", 5, args.frames, args.rate, env),
        }
    finally:
        rclpy.shutdown()
    out = {
        "command": "python benches/ros2_latency.py " + " ".join(sys.argv[1:]),
        "machine": machine(),
        "rate_hz": args.rate,
        "middleware": f"rclpy {rclpy_version()}, rmw_fastrtps_cpp, UDPv4 on 127.0.0.1",
        "cases": cases,
    }
    for name, c in cases.items():
        print(
            f"{name:22s} p50 {c['p50_ms']:6.2f} ms  p99 {c['p99_ms']:6.2f} ms  max {c['max_ms']:6.2f} ms  "
            f"({c['frames']} frames, {c['lost']} lost)"
        )
    if args.out:
        args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
