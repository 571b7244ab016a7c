"""The ROS node: its middleware-free core alone, then the rospy adapter end to end against a real
roscore started here (`.ci/run` installs ROS 1 from Debian; without it that one test is skipped
and says how to install it)."""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import stpotr
from stpotr import follow
from stpotr.ros import FollowCore
from stpotr.skeletons import FORMATS, Adapter

N = stpotr.Predictor.load().history_frames  # the frames the bundled default reads: ready after N


def walker(t: float) -> np.ndarray:
    """(17, 3): a rigid body walking at 1.2 m/s along +x, facing +x (left hip at +y)."""
    rng = np.random.default_rng(0)
    body = rng.normal(scale=0.2, size=(17, 3)) + [0.0, 0.0, 1.0]
    body[1], body[4] = [0.0, -0.12, 0.9], [0.0, 0.12, 0.9]
    body[0] = [0.0, 0.0, 0.9]
    return body + [1.2 * t, 0.0, 0.0]


def test_the_core_predicts_once_ready_and_stamps_in_the_future() -> None:
    core = FollowCore()
    outs = [core.on_skeleton(100.0 + 0.1 * k, walker(0.1 * k)) for k in range(N + 3)]
    assert outs[: N - 1] == [None] * (N - 1) and all(o is not None for o in outs[N - 1 :])
    last = outs[-1]
    assert last is not None
    end = 0.1 * (N + 2)
    np.testing.assert_allclose(last.times, 100.0 + end + 0.1 * np.arange(1, 21))
    assert last.path.shape == (20, 3) and last.joints.shape == (20, 17, 3)
    # The goal is ahead of the walker, on its line of travel.
    assert last.goal.x > walker(end)[0, 0] + 0.5 and abs(last.goal.y) < 0.3
    # A bag played again (time backwards) restarts; a frame without a hip is refused.
    assert core.on_skeleton(100.0, walker(0.0)) is None and core.restarts == 1
    lost = walker(0.1)
    lost[[0, 1]] = np.nan
    assert core.on_skeleton(100.1, lost) is None and core.refused == 1
    # A malformed frame is a bug upstream, not a hard frame: it raises and is not counted.
    with pytest.raises(ValueError, match="shape"):
        core.on_skeleton(100.2, walker(0.2)[:10])
    assert core.refused == 1


def test_the_core_takes_a_format_through_its_adapter() -> None:
    names = FORMATS["coco17"]
    body = {"left_hip": 4, "right_hip": 1, "left_knee": 5, "right_knee": 2, "left_ankle": 6}
    body |= {"right_ankle": 3, "left_shoulder": 11, "right_shoulder": 14, "left_elbow": 12}
    body |= {"right_elbow": 15, "left_wrist": 13, "right_wrist": 16, "nose": 9}
    core = FollowCore(adapter=Adapter("coco17"))
    for k in range(N + 1):
        w = walker(0.1 * k)
        src = np.stack([w[body[n]] if n in body else w[10] for n in names])
        out = core.on_skeleton(0.1 * k, src)
    assert out is not None and np.isfinite(out.joints).all()


def drive(core: FollowCore, frames: int, start: tuple[float, float, float] = (2.0, 0.5, 0.0)) -> list:
    """Feeds the walker and closes the loop: the robot does exactly what it was told, so its
    odometry after each frame is the first pose of the plan (with the command as its velocity)."""
    core.on_odometry(100.0, *start)
    outs = []
    for k in range(frames):
        out = core.on_skeleton(100.0 + 0.1 * k, walker(0.1 * k))
        if out is not None and out.command is not None and out.plan is not None:
            core.on_odometry(100.0 + 0.1 * k, *out.plan[0], *out.command)
        outs.append(out)
    return outs


def test_the_core_commands_nothing_before_odometry() -> None:
    core = FollowCore()
    outs = [core.on_skeleton(100.0 + 0.1 * k, walker(0.1 * k)) for k in range(N + 3)]
    assert all(o is not None and o.command is None and o.plan is None for o in outs[N - 1 :])
    assert core.solution is None


def test_the_core_commands_within_the_limits_once_it_has_odometry() -> None:
    core = FollowCore()
    limits, dt = core.controller.limits, core.controller.dt
    outs = drive(core, N + 25)
    ready = outs[N - 1 :]
    assert all(o is not None for o in ready)
    previous = follow.Command(0.0, 0.0)
    for out in ready:
        assert out is not None and isinstance(out.command, follow.Command) and out.plan is not None
        assert out.plan.shape == (core.controller.horizon, 3) and np.isfinite(out.plan).all()
        v, omega = out.command
        assert limits.v_min - 1e-9 <= v <= limits.v_max + 1e-9 and abs(omega) <= limits.omega_max + 1e-9
        # The command is reachable from the one executed last period.
        assert abs(v - previous.v) <= limits.accel_max * dt + 1e-9
        assert abs(omega - previous.omega) <= limits.alpha_max * dt + 1e-9
        previous = out.command
    # The walker passes 0.5 m beside the robot waiting ahead of it: the robot gives way (its
    # clearance from the person observed now), then sets off along the walk.
    last = ready[-1]
    assert last is not None and last.command is not None and last.command.v > 0.0


def test_the_core_is_deterministic() -> None:
    a, b = drive(FollowCore(), N + 8), drive(FollowCore(), N + 8)
    for x, y in zip(a[N - 1 :], b[N - 1 :], strict=True):
        assert x is not None and y is not None and x.command == y.command
        assert x.plan is not None and y.plan is not None and np.array_equal(x.plan, y.plan)


def test_the_core_refuses_bad_odometry_and_forgets_its_plan_on_a_restart() -> None:
    core = FollowCore()
    for bad in [(100.0, np.nan, 0.0, 0.0), (100.0, 0.0, 0.0, 0.0, np.inf), (math.nan, 0.0, 0.0, 0.0)]:
        with pytest.raises(ValueError, match="odometry .* must be finite"):
            core.on_odometry(*bad)
    with pytest.raises(ValueError, match="odometry theta must be a number"):
        core.on_odometry(100.0, 0.0, 0.0, "north")  # type: ignore[arg-type]
    assert core.odometry is None
    drive(core, N + 2)
    assert core.solution is not None
    # A bag played again: the warm start is for the old run, the odometry is kept.
    assert core.on_skeleton(100.0, walker(0.0)) is None and core.restarts == 1
    assert core.solution is None and core.odometry is not None


def test_the_default_controller_keeps_the_goals_distance_and_bearing() -> None:
    for mode, bearing in [("ahead", 0.0), ("beside-left", math.pi / 2), ("beside-right", -math.pi / 2)]:
        config = FollowCore(goal=follow.GoalConfig(2.0, mode)).controller.config
        assert config.distance == 2.0 and config.bearing == bearing
        assert config.horizon == follow.ControllerConfig().horizon
    assert FollowCore(goal=follow.GoalConfig(1.0, 0.3)).controller.config.bearing == 0.3
    mine = follow.Controller(config=follow.ControllerConfig(horizon=10))
    core = FollowCore(controller=mine)
    assert core.controller is mine
    out = drive(core, N)[-1]
    assert out is not None and out.plan is not None and out.plan.shape == (10, 3)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_the_node_publishes_path_markers_goal_and_plan_through_a_real_roscore(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from stpotr.ros import node

    try:
        rospy = node.import_ros()
    except ImportError as e:
        pytest.skip(f"ROS 1 is not installed ({e})")
    from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion
    from nav_msgs.msg import Odometry
    from nav_msgs.msg import Path as PathMsg
    from std_msgs.msg import Header
    from visualization_msgs.msg import MarkerArray

    uri = f"http://127.0.0.1:{free_port()}"
    env = {"ROS_MASTER_URI": uri, "ROS_HOME": str(tmp_path), "ROS_LOG_DIR": str(tmp_path / "log")}
    env |= {"ROS_IP": "127.0.0.1", "PYTHONUNBUFFERED": "1"}
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    full = dict(os.environ)
    core = subprocess.Popen(
        ["roscore", "-p", uri.rsplit(":", 1)[1]],
        env=full,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    log = open(tmp_path / "node.log", "w")  # noqa: SIM115
    stpotr_node = None
    try:
        master = xmlrpc.client.ServerProxy(uri)
        deadline = time.monotonic() + 60
        while True:
            try:
                master.getSystemState("/test")
                break
            except OSError:
                if time.monotonic() > deadline or core.poll() is not None:
                    raise AssertionError("roscore did not start") from None
                time.sleep(0.2)
        stpotr_node = subprocess.Popen(
            [sys.executable, "-m", "stpotr.ros", "__name:=stpotr"], env=full, stdout=log, stderr=log
        )
        rospy.init_node("stpotr_test", anonymous=True, disable_signals=True)
        got: dict[str, list] = {"path": [], "goal": [], "markers": [], "plan": []}
        subs = [
            rospy.Subscriber("/stpotr/path", PathMsg, got["path"].append),
            rospy.Subscriber("/stpotr/goal", PoseStamped, got["goal"].append),
            rospy.Subscriber("/stpotr/skeletons", MarkerArray, got["markers"].append),
            rospy.Subscriber("/stpotr/plan", PathMsg, got["plan"].append),
        ]
        pub = rospy.Publisher("/stpotr/skeleton", PoseArray, queue_size=20)
        odom_pub = rospy.Publisher("/stpotr/odom", Odometry, queue_size=20)
        deadline = time.monotonic() + 60
        while any(x.get_num_connections() == 0 for x in [pub, odom_pub, *subs]):
            assert stpotr_node.poll() is None, (tmp_path / "node.log").read_text()
            assert time.monotonic() < deadline, "the node never connected"
            time.sleep(0.1)
        t0 = 1000.0
        robot_yaw = 0.3  # a robot standing 2 m ahead of the walker's start, turned a little left
        facing = Quaternion(0.0, 0.0, math.sin(robot_yaw / 2), math.cos(robot_yaw / 2))
        for k in range(N + 7):
            odom = Odometry(header=Header(stamp=rospy.Time.from_sec(t0 + 0.1 * k), frame_id="odom"))
            odom.pose.pose = Pose(position=Point(2.0, 0.5, 0.0), orientation=facing)
            odom_pub.publish(odom)
            msg = PoseArray(header=Header(stamp=rospy.Time.from_sec(t0 + 0.1 * k), frame_id="odom"))
            msg.poses = [Pose(position=Point(*map(float, p))) for p in walker(0.1 * k)]
            pub.publish(msg)
            time.sleep(0.05)
        deadline = time.monotonic() + 30
        while any(len(v) < 8 for v in got.values()):
            counts = {k: len(v) for k, v in got.items()}
            assert time.monotonic() < deadline, (counts, (tmp_path / "node.log").read_text())
            time.sleep(0.1)
        path, goal = got["path"][-1], got["goal"][-1]
        newest = t0 + 0.1 * (N + 6)
        assert path.header.frame_id == "odom" and len(path.poses) == 20
        stamps = [p.header.stamp.to_sec() for p in path.poses]
        np.testing.assert_allclose(stamps, newest + 0.1 * np.arange(1, 21), atol=1e-6)
        hip = walker(0.1 * (N + 6))[0]
        assert path.poses[-1].pose.position.x > hip[0] + 1.0  # it predicts the walk goes on
        assert goal.header.frame_id == "odom" and goal.header.stamp.to_sec() > newest
        assert goal.pose.position.x > hip[0] + 0.5 and abs(goal.pose.position.y) < 0.3
        assert len(got["markers"][-1].markers) == 4
        # The plan starts where the odometry put the robot: one step of at most 0.1 m and 0.2 rad
        # from a standstill (the default limits), each pose stamped at the end of its step.
        plan = got["plan"][-1]
        assert plan.header.frame_id == "odom" and len(plan.poses) == 20
        plan_stamps = [p.header.stamp.to_sec() for p in plan.poses]
        np.testing.assert_allclose(plan_stamps, newest + 0.1 * np.arange(1, 21), atol=1e-6)
        first = plan.poses[0].pose
        assert math.hypot(first.position.x - 2.0, first.position.y - 0.5) <= 0.1 * 0.1 + 1e-6
        first_yaw = 2 * math.atan2(first.orientation.z, first.orientation.w)
        assert abs(first_yaw - robot_yaw) <= 0.2 * 0.1 + 1e-6
        # No velocity command unless asked for: not even advertised.
        state: Any = master.getSystemState("/test")  # [code, message, [publishers, ...]]
        publishers = {topic for topic, _ in state[2][0]}
        assert "/stpotr/plan" in publishers and "/stpotr/cmd_vel" not in publishers
        # Several people on ~bodies, in the Azure Kinect driver's marker ids (body id * 100 +
        # joint index; here the model's 17 joints): everyone's predicted skeletons.
        from visualization_msgs.msg import Marker

        bodies = rospy.Publisher("/stpotr/bodies", MarkerArray, queue_size=20)
        deadline = time.monotonic() + 60
        while bodies.get_num_connections() == 0:
            assert time.monotonic() < deadline, "the node never subscribed ~bodies"
            time.sleep(0.1)
        seen = len(got["markers"])
        for k in range(N + 2):
            array = MarkerArray()
            stamp = rospy.Time.from_sec(t0 + 100.0 + 0.1 * k)
            for body, y in [(1, -1.5), (2, 1.5)]:
                for j, p in enumerate(walker(0.1 * k) + [0.0, y, 0.0]):
                    m = Marker(header=Header(stamp=stamp, frame_id="odom"), id=body * 100 + j)
                    m.pose = Pose(position=Point(*map(float, p)), orientation=Quaternion(0.0, 0.0, 0.0, 1.0))
                    array.markers.append(m)
            bodies.publish(array)
            time.sleep(0.05)
        deadline = time.monotonic() + 30
        while len(got["markers"]) < seen + 3:
            assert time.monotonic() < deadline, (tmp_path / "node.log").read_text()
            time.sleep(0.1)
        assert sorted(m.id for m in got["markers"][-1].markers) == [100, 101, 102, 103, 200, 201, 202, 203]
    finally:
        if stpotr_node is not None:
            stpotr_node.terminate()
            stpotr_node.wait(timeout=20)
        os.killpg(core.pid, signal.SIGINT)
        try:
            core.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(core.pid, signal.SIGKILL)
        log.close()
        if "rospy" in sys.modules:
            rospy.signal_shutdown("test done")


def test_stpotr_ros_passes_ros_arguments_through(monkeypatch: pytest.MonkeyPatch) -> None:
    from stpotr import cli
    from stpotr.ros import node

    seen: list[list[str]] = []
    monkeypatch.setattr(node, "main", lambda argv: seen.append(argv) or 0)
    assert cli.main(["ros", "~skeleton:=/body", "_format:=coco17"]) == 0
    assert seen == [["stpotr", "~skeleton:=/body", "_format:=coco17"]]
    assert cli.main(["demo", "--no-such-flag"]) == 1  # a wrong option: one line, exit status 1
