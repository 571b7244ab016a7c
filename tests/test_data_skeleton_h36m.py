"""Skeleton constants, mirroring, the Human3.6M loader and split, and the climbing reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stpotr.data.climbing import CLIMB_JOINT_NAMES, load_climbing
from stpotr.data.h36m import H36M_KEEP, load_h36m, split_h36m
from stpotr.data.motion import Recording
from stpotr.data.skeleton import JOINT_NAMES, MIRROR_PAIRS, PARENTS, mirror, y_up_to_z_up


def test_skeleton_tables_are_consistent() -> None:
    assert len(JOINT_NAMES) == len(PARENTS) == 17
    assert all(p < i for i, p in enumerate(PARENTS))  # parents come first
    for a, b in MIRROR_PAIRS:
        assert JOINT_NAMES[a][0] != JOINT_NAMES[b][0] and JOINT_NAMES[a][1:] == JOINT_NAMES[b][1:]


def test_mirror_twice_is_identity_and_mirror_swaps_sides() -> None:
    pose = np.random.default_rng(1).normal(size=(4, 17, 3))
    np.testing.assert_array_equal(mirror(mirror(pose)), pose)
    m = mirror(pose)
    np.testing.assert_array_equal(m[:, 4], pose[:, 1] * [1, -1, 1])  # new LHip = reflected old RHip
    np.testing.assert_array_equal(m[:, 16], pose[:, 13] * [1, -1, 1])
    np.testing.assert_array_equal(m[:, 0], pose[:, 0] * [1, -1, 1])  # centre joints stay, reflected
    with pytest.raises(ValueError, match="17"):
        mirror(np.zeros((4, 16, 3)))


def test_y_up_to_z_up_is_a_rotation() -> None:
    basis = y_up_to_z_up(np.eye(3))
    assert np.linalg.det(basis) == pytest.approx(1.0)  # a reflection would give -1
    np.testing.assert_array_equal(y_up_to_z_up(np.array([0.0, 1.0, 0.0])), [0, 0, 1])  # up stays up


def test_recording_validates_its_array() -> None:
    with pytest.raises(ValueError, match="float64"):
        Recording("r", 10.0, np.zeros((3, 17, 3), dtype=np.float32), "x", "y", True)
    with pytest.raises(ValueError, match="17"):
        Recording("r", 10.0, np.zeros((3, 16, 3)), "x", "y", True)


def write_h36m(path: Path) -> Path:
    table: dict[str, dict[str, np.ndarray]] = {}
    for k, subject in enumerate(("S1", "S5", "S9", "S11", "S2")):
        joints = np.arange(32, dtype=np.float32)[None, :, None] + np.zeros((10 + k, 1, 3), dtype=np.float32)
        table[subject] = {"Walking": joints, "Sitting 1": joints + 100}
    np.savez(path, positions_3d=np.array(table, dtype=object))
    return path


def test_h36m_loader_keeps_the_17_joints_in_order(tmp_path: Path) -> None:
    recs = load_h36m(write_h36m(tmp_path / "data_3d_h36m.npz"))
    assert len(recs) == 10
    by_name = {r.name: r for r in recs}
    walk = by_name["h36m/S9/Walking"]
    assert walk.fps == 50.0 and walk.joints.dtype == np.float64 and walk.joints.shape == (12, 17, 3)
    np.testing.assert_array_equal(walk.joints[0, :, 0], H36M_KEEP)
    assert H36M_KEEP == (0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27)
    assert not walk.permissive
    only = load_h36m(tmp_path / "data_3d_h36m.npz", subjects=["S11"])
    assert {r.name for r in only} == {"h36m/S11/Walking", "h36m/S11/Sitting 1"}


def test_h36m_split_is_the_papers(tmp_path: Path) -> None:
    train, test = split_h36m(load_h36m(write_h36m(tmp_path / "h.npz")))
    assert {r.name.split("/")[1] for r in train} == {"S1", "S5"}
    assert {r.name.split("/")[1] for r in test} == {"S9", "S11"}  # S2 is in neither


def test_h36m_bad_files_raise(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="licence-gated"):
        load_h36m(tmp_path / "missing.npz")
    np.savez(tmp_path / "nokey.npz", other=np.zeros(3))
    with pytest.raises(ValueError, match="positions_3d"):
        load_h36m(tmp_path / "nokey.npz")
    np.savez(tmp_path / "shape.npz", positions_3d=np.array({"S1": {"A": np.zeros((5, 17, 3))}}, dtype=object))
    with pytest.raises(ValueError, match=r"S1/A must be \(T, 32, 3\)"):
        load_h36m(tmp_path / "shape.npz")


def test_climbing_reader_maps_named_indices(tmp_path: Path) -> None:
    data = np.arange(53, dtype=np.float32)[None, :, None] + np.zeros((7, 1, 3), dtype=np.float32)
    np.save(tmp_path / "take.npy", data)
    rec = load_climbing(tmp_path / "take.npy")
    assert rec.name == "climb/take" and rec.fps == 120.0 and rec.joints.dtype == np.float64
    got = [CLIMB_JOINT_NAMES[int(v)] for v in rec.joints[0, :, 0]]
    assert got[:4] == ["Hips", "RightUpLeg", "RightLeg", "RightFoot"]
    assert got[8:11] == ["Spine1", "Neck", "Head"]
    assert got[13] == "LeftHand" and got[16] == "RightHand"
    np.save(tmp_path / "bad.npy", data[:, :52])
    with pytest.raises(ValueError, match="53"):
        load_climbing(tmp_path / "bad.npy")
