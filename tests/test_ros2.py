"""The ROS 2 node end to end, across processes, on loopback only: the node (`python -m
stpotr.ros2`) and a peer process (tests/ros2_peer.py) that plays inputs and parameter changes and
records every output. Both run with Fast DDS held to 127.0.0.1 (tests/ros2_loopback.py), checked
before anything starts: a setup that could leave the machine fails the test, it is never skipped.
Without rclpy the test is skipped and says how to install it (`.ci/run` installs it)."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import stpotr
from stpotr.ros import FollowCore, bridge
from stpotr.skeletons import Adapter
from tests.ros2_loopback import loopback_env, loopback_problems
from tests.walkers import kinect, walker

N = stpotr.Predictor.load().history_frames
PEER = Path(__file__).with_name("ros2_peer.py")
NS = 10**9
FRAME_NS = NS // 10
T0 = 1_700_000_000 * NS + 123_456_789  # an epoch-sized stamp: kept to the nanosecond
FRAME = "depth_camera_link"  # the input's, in the camera's axes
OUT_FRAME = "stpotr_camera"  # the z-up frame the adapter turns them into, named by frame_id
NODE_ARGS = ["-p", "format:=azure_kinect", "-p", "up:=-y", "-p", f"frame_id:={OUT_FRAME}"]
NODE_ARGS += ["-p", "publish_cmd_vel:=true"]
LANES = {1: -1.5, 2: 0.0, 3: 1.5}  # body id -> y of its walk
FOLLOWED = 2
INSTALL = 'pip install "stpotr[ros2]" (ROS 2\'s PyPI wheels) or source a ROS 2 install'


def ros2_env() -> dict[str, str]:
    """The children's environment, checked: the test fails rather than start anything else."""
    env = loopback_env()
    problems = loopback_problems(env)
    if problems:
        pytest.fail("the ROS 2 test runs on loopback only: " + "; ".join(problems))
    return env


def need_rclpy(env: dict[str, str]) -> None:
    """Skip without rclpy (probed in a child: the test process may hold ROS 1's messages)."""
    probe = "import rclpy, geometry_msgs.msg, nav_msgs.msg, visualization_msgs.msg, rcl_interfaces.srv"
    try:
        found = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("importing rclpy took over 60 s")
    if found.returncode != 0:
        pytest.skip(f"ROS 2's rclpy is not installed: {INSTALL}")


def stop(process: subprocess.Popen[Any] | None) -> int | None:
    """Ctrl-C, then a kill if it lingers: the exit status."""
    if process is None:
        return None
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            return process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=20)
    return process.returncode


def markers(bodies: dict[int, np.ndarray]) -> list[list[float]]:
    """The Azure Kinect driver's markers: id = body id * 100 + joint index, one per joint."""
    return [[body * 100 + j, *map(float, p)] for body, frame in bodies.items() for j, p in enumerate(frame)]


def scenario() -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The peer's steps, and what each input was (for the expected outputs)."""
    steps: list[dict[str, Any]] = [
        {"op": "param", "name": "distance", "value": -1.0},  # out of its range
        {"op": "param", "name": "mode", "value": "sideways"},  # not a mode
        {"op": "param", "name": "format", "value": "coco17"},  # read-only
        {"op": "param", "name": "follow_id", "value": "two"},  # not an integer
        {"op": "param", "name": "follow_id", "value": FOLLOWED},
        {"op": "param", "name": "body_timeout", "value": 0.5},
        # A robot standing 2 m ahead of the walks' start, turned a little left.
        {"op": "odom", "stamp": T0, "frame": OUT_FRAME, "x": 2.0, "y": 0.5, "yaw": 0.3},
        {"op": "wait", "s": 0.3},
    ]
    single = [(T0 + k * FRAME_NS, kinect(walker(0.1 * k))) for k in range(N + 4)]
    steps += [{"op": "skeleton", "stamp": t, "frame": FRAME, "points": p.tolist()} for t, p in single]
    bad = T0 + 5 * NS
    steps.append({"op": "skeleton", "stamp": bad, "frame": FRAME, "points": [[0.0, 0.0, 1.0]] * 5})
    steps.append({"op": "bodies", "stamp": bad, "frame": FRAME, "markers": [[140, 0.0, 0.0, 1.0]]})
    start = T0 + 10 * NS
    crowd = []
    for k in range(N + 12):  # body 3 leaves after N + 4 frames
        ids = [1, 2, 3] if k < N + 4 else [1, 2]
        bodies = {b: kinect(walker(0.1 * k, LANES[b], seed=b)) for b in ids}
        crowd.append((start + k * FRAME_NS, bodies))
        steps.append({"op": "bodies", "stamp": crowd[-1][0], "frame": FRAME, "markers": markers(bodies)})
    return steps, {"single": single, "crowd": crowd}


def alone(frames: list[tuple[int, np.ndarray]]) -> dict[int, Any]:
    """Each frame's outputs from a core of its own, fed only that person: input stamp -> Outputs."""
    core = FollowCore(adapter=Adapter("azure_kinect", up="-y"))
    outs = {t: core.on_skeleton(bridge.seconds(t), p) for t, p in frames}
    return {t: o for t, o in outs.items() if o is not None}


def test_the_ros2_node_on_loopback_predicts_everyone_and_follows_one(tmp_path: Path) -> None:
    env = ros2_env()
    need_rclpy(env)
    steps, inputs = scenario()
    n_single, n_crowd = 5, 13  # frames predicted: the person's from the N-th; body 2's throughout
    expect = {"path": n_single + n_crowd, "goal": n_single + n_crowd, "skeletons": n_single + n_crowd}
    expect |= {"plan": n_single + n_crowd, "cmd_vel": n_single + n_crowd}
    expect |= {"goal_covariance": n_single + n_crowd, "ellipses": n_single + n_crowd}  # the bundled spread
    script = {"node": "/stpotr", "steps": steps, "expect": expect, "timeout_s": 120, "gap_s": 0.04}
    (tmp_path / "script.json").write_text(json.dumps(script))
    env["PYTHONUNBUFFERED"] = "1"
    node_log = open(tmp_path / "node.log", "w")  # noqa: SIM115
    node = peer = None
    try:
        node = subprocess.Popen(
            [sys.executable, "-m", "stpotr.ros2", "--ros-args", "-r", "__node:=stpotr", *NODE_ARGS],
            env=env,
            stdout=node_log,
            stderr=subprocess.STDOUT,
        )
        peer = subprocess.Popen(
            [sys.executable, str(PEER), str(tmp_path / "script.json"), str(tmp_path / "out.json")],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            peer_out, _ = peer.communicate(timeout=180)
        except subprocess.TimeoutExpired:
            pytest.fail("the peer did not finish in 180 s")
        log = (tmp_path / "node.log").read_text()
        assert peer.returncode == 0, f"peer: {peer_out}\nnode: {log}"
        assert node.poll() is None, f"the node stopped: {log}"
    finally:
        code = stop(node)
        stop(peer)
        node_log.close()
    log = (tmp_path / "node.log").read_text()
    assert code == 0, log  # a clean end on Ctrl-C
    out = json.loads((tmp_path / "out.json").read_text())
    got = out["received"]

    # Bad parameters are refused with a reason, the good ones taken, and the node runs on.
    results = {(r["name"], r["successful"]): r["reason"] for r in out["params"]}
    assert [r["successful"] for r in out["params"]] == [False, False, False, False, True, True], out["params"]
    assert "distance" in results["distance", False] and "range" in results["distance", False]
    assert "mode must be one of" in results["mode", False]
    assert "read-only" in results["format", False]
    assert "follow_id" in results["follow_id", False] or "type" in results["follow_id", False]

    # Every output topic: one message per predicted frame, no more.
    counts = {k: len(v) for k, v in got.items()}
    assert counts == expect, (counts, log)

    # The single person (~/skeleton), then the crowd (~/bodies): each output is stamped from its
    # input to the nanosecond, in the future, in frame_id's frame; the followed person's outputs
    # are the same bits as from a core fed them alone.
    single, crowd = inputs["single"], inputs["crowd"]
    expected = alone(single) | alone([(t, bodies[FOLLOWED]) for t, bodies in crowd])
    stamps = list(alone(single)) + [t for t, _ in crowd][N - 1 :]
    assert [p["stamp"] for p in got["path"]] == stamps
    # The goal with its covariance, and the hip's ellipses: the same as the core's alone.
    radius = stpotr.Predictor.load().spread_radius("hip", 0.9)
    for path, covariance, ellipses in zip(got["path"], got["goal_covariance"], got["ellipses"], strict=True):
        want = expected[path["stamp"]]
        assert covariance["stamp"] == path["stamp"] + want.goal.step * FRAME_NS
        assert covariance["pose"][:2] == [want.goal.x, want.goal.y]
        cov = np.array(covariance["cov"]).reshape(6, 6)[np.ix_([0, 1, 5], [0, 1, 5])]
        assert np.array_equal(cov, want.goal_covariance)
        assert [m["ns"] for m in ellipses["markers"]] == ["stpotr_spread"] * len(bridge.MARKED_FRAMES)
        for m, k in zip(ellipses["markers"], bridge.MARKED_FRAMES, strict=True):
            area = math.pi * m["scale"][0] * m["scale"][1] / 4  # the calibrated 90 % ellipse's
            det = float(np.linalg.det(want.hip_cov[k]))
            assert area == pytest.approx(math.pi * radius[k] ** 2 * math.sqrt(det), rel=1e-9)
    for path, goal, plan in zip(got["path"], got["goal"], got["plan"], strict=True):
        t, want = path["stamp"], expected[path["stamp"]]
        assert path["frame"] == goal["frame"] == plan["frame"] == OUT_FRAME
        assert [p[0] for p in path["poses"]] == [t + (k + 1) * FRAME_NS for k in range(20)]
        assert {p[1] for p in path["poses"]} == {OUT_FRAME}
        assert np.array_equal(np.array([p[2:5] for p in path["poses"]]), want.path)
        g = want.goal
        assert goal["stamp"] == t + g.step * FRAME_NS and goal["stamp"] > t
        assert goal["pose"][:2] == [g.x, g.y] and goal["pose"][3:] == [
            math.sin(g.theta / 2),
            math.cos(g.theta / 2),
        ]
        # The plan starts where the odometry put the robot: one step of at most 0.1 m from a
        # standstill (the default limits), each pose stamped at the end of its step.
        assert [p[0] for p in plan["poses"]] == [t + (k + 1) * FRAME_NS for k in range(20)]
        first = plan["poses"][0]
        assert math.hypot(first[2] - 2.0, first[3] - 0.5) <= 0.1 * 0.1 + 1e-6
    limits = FollowCore().controller.limits
    for cmd in got["cmd_vel"]:
        assert limits.v_min - 1e-9 <= cmd["v"] <= limits.v_max + 1e-9
        assert abs(cmd["omega"]) <= limits.omega_max + 1e-9

    # ~/skeletons: the single person as body 0; then three bodies, three predictions a frame,
    # until body 3 has left; each body's the same bits as alone (the batch changes nothing).
    each = {b: alone([(t, bodies[b]) for t, bodies in crowd if b in bodies]) for b in LANES}
    for i, msg in enumerate(got["skeletons"]):
        ids = sorted({m["id"] // 100 for m in msg["markers"]})
        want_ids = [0] if i < n_single else [1, 2, 3] if i < n_single + 5 else [1, 2]
        assert ids == want_ids and len(msg["markers"]) == 4 * len(ids)
        t = got["path"][i]["stamp"]
        for m in msg["markers"]:
            body, marked = divmod(m["id"], 100)
            k = bridge.MARKED_FRAMES[marked]
            assert m["frame"] == OUT_FRAME and m["stamp"] == t + (k + 1) * FRAME_NS and m["ns"] == "stpotr"
            person = expected[t] if body == 0 else each[body][t]
            bones = [person.joints[k, j] for bone in bridge.BONES for j in bone]
            assert np.array_equal(np.array(m["points"]), np.array(bones))

    # The malformed messages are counted and said, body 3 dropped once its timeout had passed.
    assert "skeleton message skipped (1 malformed so far)" in log, log
    assert "bodies message skipped (2 malformed so far)" in log, log
    assert "following body 2" in log, log
    assert "dropped body 3: unseen for over 0.5 s (2 tracked)" in log, log


def test_the_ros2_node_refuses_a_bad_start_up_parameter_in_one_line() -> None:
    env = ros2_env()
    need_rclpy(env)
    for bad, reason in [("distance:=9.0", "out of range"), ("mode:=sideways", "mode must be one of")]:
        try:
            run = subprocess.run(
                [sys.executable, "-m", "stpotr.ros2", "--ros-args", "-r", "__node:=stpotr_bad", "-p", bad],
                env=env,
                capture_output=True,
                text=True,
                timeout=60,
            )
        except subprocess.TimeoutExpired:
            pytest.fail(f"the node ran on with {bad}")
        assert run.returncode == 1 and reason in run.stderr, run.stderr
        assert len(run.stderr.strip().splitlines()) == 1 and "Traceback" not in run.stderr, run.stderr


def test_stpotr_ros2_without_rclpy_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from stpotr import cli

    monkeypatch.setitem(sys.modules, "rclpy", None)  # importing it raises ImportError
    assert cli.main(["ros2", "--ros-args", "-p", "format:=coco17"]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and 'pip install "stpotr[ros2]"' in err, err


def test_the_loopback_check_refuses_what_could_leave_the_machine(tmp_path: Path) -> None:
    assert loopback_problems(loopback_env()) == []
    assert loopback_problems(loopback_env(domain=0))  # everyone's default domain
    env = loopback_env() | {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    assert any("ROS_AUTOMATIC_DISCOVERY_RANGE" in p for p in loopback_problems(env))
    assert any(
        "ROS_STATIC_PEERS" in p for p in loopback_problems(loopback_env() | {"ROS_STATIC_PEERS": "10.0.0.2"})
    )
    profile = Path(loopback_env()["FASTDDS_DEFAULT_PROFILES_FILE"]).read_text()
    for before, after in [
        ("<useBuiltinTransports>false", "<useBuiltinTransports>true"),
        ("<interfaceWhiteList><address>127.0.0.1", "<interfaceWhiteList><address>0.0.0.0"),
        ("<type>UDPv4", "<type>TCPv4"),
    ]:
        assert before in profile
        bad = tmp_path / "bad.xml"
        bad.write_text(profile.replace(before, after))
        assert loopback_problems(loopback_env() | {"FASTDDS_DEFAULT_PROFILES_FILE": str(bad)}), after
