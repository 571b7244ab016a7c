"""The ROS node: its middleware-free core alone, then the rospy adapter end to end against a real
roscore started here (`.ci/run` installs ROS 1 from Debian; without it that one test is skipped
and says how to install it)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path

import numpy as np
import pytest

import stpotr
from stpotr.ros import FollowCore
from stpotr.skeletons import FORMATS, Adapter

N = stpotr.Predictor.load().n_in  # the frames the bundled default reads: ready after N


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


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_the_node_publishes_path_markers_and_goal_through_a_real_roscore(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from stpotr.ros import node

    try:
        rospy = node.import_ros()
    except ImportError as e:
        pytest.skip(f"ROS 1 is not installed ({e})")
    from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped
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
        got: dict[str, list] = {"path": [], "goal": [], "markers": []}
        subs = [
            rospy.Subscriber("/stpotr/path", PathMsg, got["path"].append),
            rospy.Subscriber("/stpotr/goal", PoseStamped, got["goal"].append),
            rospy.Subscriber("/stpotr/skeletons", MarkerArray, got["markers"].append),
        ]
        pub = rospy.Publisher("/stpotr/skeleton", PoseArray, queue_size=20)
        deadline = time.monotonic() + 60
        while pub.get_num_connections() == 0 or any(s.get_num_connections() == 0 for s in subs):
            assert stpotr_node.poll() is None, (tmp_path / "node.log").read_text()
            assert time.monotonic() < deadline, "the node never connected"
            time.sleep(0.1)
        t0 = 1000.0
        for k in range(N + 7):
            msg = PoseArray(header=Header(stamp=rospy.Time.from_sec(t0 + 0.1 * k), frame_id="odom"))
            msg.poses = [Pose(position=Point(*map(float, p))) for p in walker(0.1 * k)]
            pub.publish(msg)
            time.sleep(0.05)
        deadline = time.monotonic() + 30
        while len(got["goal"]) < 8 or len(got["path"]) < 8 or len(got["markers"]) < 8:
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
    with pytest.raises(SystemExit):
        cli.main(["demo", "--no-such-flag"])
