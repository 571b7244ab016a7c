"""Several people in `FollowCore.on_bodies`, the nodes' shared parameters and the marker ids of
the Azure Kinect driver, all without any middleware (the nodes end to end: tests/test_ros.py and
tests/test_ros2.py)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import stpotr
from stpotr import follow
from stpotr.ros import FollowCore, params
from stpotr.ros.core import bodies_from_markers
from stpotr.skeletons import Adapter
from tests.walkers import kinect, walker

N = stpotr.Predictor.load().history_frames
LANES = {1: -1.5, 2: 0.0, 3: 1.5}


def crowd(k: int, ids: list[int] | None = None) -> dict[int, np.ndarray]:
    """Frame k of three people walking side by side, 1.5 m apart."""
    return {b: walker(0.1 * k, LANES[b], seed=b) for b in (ids or list(LANES))}


def test_everyone_is_predicted_in_one_call_and_the_followed_one_as_if_alone() -> None:
    core, alone = FollowCore(follow_id=2), FollowCore()
    for k in range(N + 3):
        people = core.on_bodies(100.0 + 0.1 * k, crowd(k))
        single = alone.on_skeleton(100.0 + 0.1 * k, crowd(k)[2])
        if k < N - 1:
            assert people is None and single is None
            continue
        assert people is not None and single is not None and people.outputs is not None
        assert list(people.joints) == [1, 2, 3] and people.followed == 2
        assert all(j.shape == (20, 17, 3) for j in people.joints.values())
        # The same bits as the person alone: the batch and the others change nothing.
        out = people.outputs
        assert np.array_equal(out.joints, single.joints) and np.array_equal(out.times, single.times)
        assert out.goal == single.goal and out.command is None
        np.testing.assert_array_equal(people.times, 100.0 + 0.1 * k + 0.1 * np.arange(1, 21))
    assert len(core.people) == 3 and core.dropped == 0


def test_one_body_gives_the_single_persons_outputs_bit_for_bit_with_odometry_too() -> None:
    bodies, single = FollowCore(), FollowCore()
    for core in (bodies, single):
        core.on_odometry(100.0, 2.0, 0.5, 0.3)
    for k in range(N + 5):
        people = bodies.on_bodies(100.0 + 0.1 * k, {7: walker(0.1 * k)})
        out = single.on_skeleton(100.0 + 0.1 * k, walker(0.1 * k))
        if out is None:
            assert people is None
            continue
        assert people is not None and people.followed == 7 and people.outputs is not None
        got = people.outputs
        assert got.command == out.command and got.plan is not None and out.plan is not None
        assert np.array_equal(got.plan, out.plan) and np.array_equal(got.joints, out.joints)


class Recorder:
    """A controller that records what it was asked, and answers as the real one does."""

    def __init__(self) -> None:
        self.real = follow.Controller()
        self.calls: list[dict[str, Any]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.real, name)

    def control(self, *args: Any, **kwargs: Any) -> follow.Solution:
        self.calls.append(kwargs)
        return self.real.control(*args, **kwargs)


def test_the_others_are_obstacles_predicted_or_where_they_stand() -> None:
    recorder = Recorder()
    core = FollowCore(controller=recorder, follow_id=2)  # type: ignore[arg-type]
    core.on_odometry(100.0, 2.0, 0.5, 0.0)
    for k in range(N):
        core.on_bodies(100.0 + 0.1 * k, crowd(k))
    others, now = recorder.calls[-1]["others"], recorder.calls[-1]["now"]
    assert [o.shape for o in others] == [(20, 17, 3), (20, 17, 3)]
    assert now.shape == (3, 4)
    np.testing.assert_allclose(now[:, :2], [[1.2 * 0.1 * (N - 1), y] for y in (0.0, -1.5, 1.5)])
    np.testing.assert_allclose(now[:, 2:], [[1.2, 0.0]] * 3, atol=1e-9)  # walking at 1.2 m/s
    # Someone who just came into view stands where seen until their history is full.
    bodies = crowd(N) | {9: walker(0.0, 0.8, seed=9) + [2.5, 0.0, 0.0]}
    people = core.on_bodies(100.0 + 0.1 * N, bodies)
    assert people is not None and list(people.joints) == [1, 2, 3]
    others, now = recorder.calls[-1]["others"], recorder.calls[-1]["now"]
    assert others[-1].shape == (1, 2) and np.allclose(others[-1], [[2.5, 0.8]])
    assert now.shape == (4, 4) and np.allclose(now[-1], [2.5, 0.8, 0.0, 0.0])


def test_a_body_that_leaves_is_dropped_after_the_timeout_and_comes_back_new() -> None:
    core = FollowCore(follow_id=2, timeout=0.5)
    for k in range(N):
        core.on_bodies(100.0 + 0.1 * k, crowd(k))
    gone = 100.0 + 0.1 * (N - 1)  # body 3's last message
    k = N
    while 100.0 + 0.1 * k - gone <= 0.5 + 1e-9:
        people = core.on_bodies(100.0 + 0.1 * k, crowd(k, [1, 2]))
        assert 3 in core.people and people is not None and list(people.joints) == [1, 2]
        k += 1
    core.on_bodies(100.0 + 0.1 * k, crowd(k, [1, 2]))
    assert 3 not in core.people and core.dropped == 1
    # Back again: a new tracker, predicted once its history is full again.
    back = [core.on_bodies(100.0 + 0.1 * (k + 1 + i), crowd(k + 1 + i)) for i in range(N)]
    assert all(p is not None and 3 not in p.joints for p in back[:-1])
    assert back[-1] is not None and 3 in back[-1].joints


def test_the_followed_person_is_the_nearest_in_front_chosen_once() -> None:
    # Without odometry: the nearest to the frame's origin (a camera's: the nearest to it).
    core = FollowCore()
    for k in range(N):
        people = core.on_bodies(100.0 + 0.1 * k, crowd(k))
    assert people is not None and people.followed == 2 and core.followed == 2
    # With odometry: the nearest of those in front of the robot, kept until dropped.
    core = FollowCore(timeout=0.3)
    hip_x = 1.2 * 0.1 * (N - 1)  # where everyone's hip is when following starts
    core.on_odometry(100.0, hip_x, 1.4, -math.pi / 2)  # just past body 3, facing the others
    for k in range(N):
        people = core.on_bodies(100.0 + 0.1 * k, crowd(k))
    assert people is not None and people.followed == 2  # body 3 is nearer, but behind
    core.on_odometry(101.0, 0.0, -1.6, 0.0)  # nearest to body 1 now: still following body 2
    k = N
    people = core.on_bodies(100.0 + 0.1 * k, crowd(k))
    assert people is not None and people.followed == 2
    for k in range(N + 1, N + 6):  # body 2 leaves; once dropped, the nearest in front is chosen
        people = core.on_bodies(100.0 + 0.1 * k, crowd(k, [1, 3]))
    assert 2 not in core.people and people is not None and people.followed == 1
    assert people.outputs is not None and np.array_equal(people.outputs.joints, people.joints[1])


def test_a_fixed_follow_id_waits_for_that_body_and_can_change() -> None:
    core = FollowCore(follow_id=5)
    for k in range(N):
        people = core.on_bodies(100.0 + 0.1 * k, crowd(k))
    assert people is not None and people.followed == 5 and people.outputs is None
    core.follow_id = 3
    people = core.on_bodies(100.0 + 0.1 * N, crowd(N))
    assert people is not None and people.followed == 3 and people.outputs is not None
    core.follow_id = None  # chosen again at the next message
    people = core.on_bodies(100.0 + 0.1 * (N + 1), crowd(N + 1))
    assert people is not None and people.followed == 2
    for bad in (-1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="body id"):
            core.follow_id = bad  # type: ignore[assignment]
    with pytest.raises(ValueError, match="timeout"):
        FollowCore(timeout=0.0)


def test_stamps_per_message_repeats_and_time_going_back() -> None:
    core = FollowCore()
    for k in range(N):
        core.on_bodies(100.0 + 0.1 * k, crowd(k))
    last = 100.0 + 0.1 * (N - 1)
    assert core.on_bodies(last, crowd(N - 1)) is None and core.duplicates == 1
    assert core.on_bodies(100.0, crowd(0)) is None and core.restarts == 1
    assert list(core.people) == [1, 2, 3] and core.followed is None  # everyone anew
    assert all(len(p.tracker) == 1 for p in core.people.values())
    # An empty message moves time on: whoever it has not seen for the timeout is dropped.
    assert core.on_bodies(101.5, {}) is None and core.people == {} and core.dropped == 3


def test_a_malformed_message_raises_and_changes_nothing() -> None:
    core = FollowCore()
    core.on_bodies(100.0, crowd(0))
    before = {b: len(p.tracker) for b, p in core.people.items()}
    bad: list[Any] = [
        crowd(1) | {4: walker(0.1)[:10]},  # a body of the wrong shape
        crowd(1) | {-1: walker(0.1)},  # a negative id
        {"1": walker(0.1)},  # an id that is not an int
        crowd(1) | {4: [["a"] * 3] * 17},
        [walker(0.1)],  # not a mapping
    ]
    for bodies in bad:
        with pytest.raises(ValueError):
            core.on_bodies(100.1, bodies)
    with pytest.raises(ValueError, match="confidences for bodies"):
        core.on_bodies(100.1, crowd(1), {7: np.ones(17)})
    assert {b: len(p.tracker) for b, p in core.people.items()} == before and core.bodies_time == 100.0
    # A frame the tracker refuses (no hip) is counted; the others go on.
    lost = crowd(1)
    lost[1][[0, 1, 4]] = np.nan
    core.on_bodies(100.1, lost)
    assert core.refused == 1 and len(core.people[2].tracker) == 2 and len(core.people[1].tracker) == 1


def test_the_adapter_reads_each_body() -> None:
    core = FollowCore(adapter=Adapter("azure_kinect", up="-y"), follow_id=2)
    alone = FollowCore(adapter=Adapter("azure_kinect", up="-y"))
    for k in range(N):
        bodies = {b: kinect(p) for b, p in crowd(k).items()}
        people = core.on_bodies(0.1 * k, bodies)
        out = alone.on_skeleton(0.1 * k, bodies[2])
    assert people is not None and people.outputs is not None and out is not None
    assert np.array_equal(people.outputs.joints, out.joints) and core.joint_count == 32


def test_markers_group_into_bodies_by_the_drivers_ids() -> None:
    # The driver: id = body id * 100 + joint index (K4ABT order), one marker per joint.
    ids = [100 + j for j in range(32)] + [300 + j for j in range(32) if j != 5]
    points = np.arange(len(ids) * 3, dtype=np.float64).reshape(-1, 3)
    bodies = bodies_from_markers(ids, points, 32)
    assert list(bodies) == [1, 3] and bodies[1].shape == bodies[3].shape == (32, 3)
    np.testing.assert_array_equal(bodies[1], points[:32])
    assert np.isnan(bodies[3][5]).all() and np.array_equal(bodies[3][6], points[32 + 5])
    for bad, match in [([140], "joint 40"), ([101, 101], "twice"), ([-3], "body id")]:
        with pytest.raises(ValueError, match=match):
            bodies_from_markers(bad, np.zeros((len(bad), 3)), 32)
    with pytest.raises(ValueError, match="one"):
        bodies_from_markers([1, 2], np.zeros((3, 3)), 32)


def test_the_parameters_are_checked_one_way_for_both_nodes() -> None:
    assert all(params.check(p.name, p.default) is None for p in params.PARAMS)
    refused = {
        "distance": [-1.0, 0.1, 9.0, math.nan, "2"],
        "mode": ["sideways", math.inf, True],
        "format": ["kinect", 3],
        "up": ["z"],
        "follow_id": [-2, 1.0, "two", params.MAX_BODY_ID + 1],
        "body_timeout": [0.0, 100.0],
        "publish_cmd_vel": ["true", 1],
        "precision": ["f64"],
        "weights": ["/no/such/file.safetensors"],
    }
    for name, values in refused.items():
        for value in values:
            reason = params.check(name, value)
            assert reason is not None and name in reason, (name, value, reason)
    assert params.check("mode", "beside-left") is None and params.check("mode", "0.3") is None
    assert params.check("mode", 0.3) is None and params.check("distance", 2) is None
    assert "no parameter" in str(params.check("speed", 1.0))
    core = params.core_of({"format": "coco17", "distance": 2.0, "follow_id": 4, "body_timeout": 0.4})
    assert core.adapter == Adapter("coco17", up="+z") and core.goal.distance == 2.0
    assert core.follow_id == 4 and core.timeout == 0.4 and core.controller.config.distance == 2.0
    with pytest.raises(ValueError, match="mode must be"):
        params.core_of({"mode": "sideways"})
    # At run time: all or nothing, read-only ones refused, the controller kept to the new goal.
    with pytest.raises(ValueError, match="read-only"):
        params.apply(core, {"distance": 3.0, "format": "h36m"})
    assert core.goal.distance == 2.0
    params.apply(core, {"distance": 3.0, "mode": "beside-right", "follow_id": -1, "body_timeout": 2.0})
    assert core.goal.distance == 3.0 and core.goal.mode == "beside-right" and core.follow_id is None
    assert core.controller.config.distance == 3.0 and core.controller.config.bearing == -math.pi / 2
    assert core.timeout == 2.0
