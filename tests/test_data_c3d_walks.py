"""C3D marker takes -> the 17 joints, and the synthetic walk generator (no real data needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stpotr import data as sd
from stpotr.data import c3d
from stpotr.train import dataset, walks

# A Plug-in Gait subject facing +y (its left towards -x), z up, millimetres (lab frame), as
# written below with x negated.
PIG = {
    "LASI": (130, 60, 950),
    "RASI": (-130, 60, 950),
    "LPSI": (50, -110, 950),
    "RPSI": (-50, -110, 950),
    "LKNE": (140, 10, 500),
    "LMEC": (40, 10, 500),
    "RKNE": (-140, 10, 500),
    "RMEC": (-40, 10, 500),
    "LANK": (120, -20, 80),
    "LMMA": (60, -20, 80),
    "RANK": (-120, -20, 80),
    "RMMA": (-60, -20, 80),
    "T10": (0, -120, 1150),
    "STRN": (0, 100, 1200),
    "C7": (0, -80, 1450),
    "CLAV": (0, 60, 1420),
    "LFHD": (70, 90, 1650),
    "RFHD": (-70, 90, 1650),
    "LBHD": (70, -60, 1640),
    "RBHD": (-70, -60, 1640),
    "LSHO": (190, 0, 1420),
    "RSHO": (-190, 0, 1420),
    "LELB": (230, -20, 1130),
    "RELB": (-230, -20, 1130),
    "LWRA": (240, 20, 880),
    "LWRB": (200, 20, 880),
    "RWRA": (-240, 20, 880),
    "RWRB": (-200, 20, 880),
}


def write_c3d(path: Path, markers: dict[str, tuple[float, float, float]], frames: int = 50) -> None:
    import ezc3d  # type: ignore[import-untyped]

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(markers)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, len(markers), frames))
    walk = np.arange(frames) * 10.0  # 1 m/s along +y
    for i, xyz in enumerate(markers.values()):
        at = np.asarray(xyz, dtype=np.float64) * np.array([-1.0, 1.0, 1.0])
        pts[:3, i, :] = at[:, None] + np.array([0.0, 1.0, 0.0])[:, None] * walk
    pts[:3, list(markers).index("C7"), 10:20] = np.nan  # a gap, filled by interpolation
    c["data"]["points"] = pts
    c.write(str(path))


def test_plug_in_gait_markers_give_the_documented_joints(tmp_path: Path) -> None:
    path = tmp_path / "walk.c3d"
    write_c3d(path, PIG)
    rec = c3d.load_c3d(path, c3d.PLUG_IN_GAIT, name="c3d/test", licence="MIT", source="test")
    j = rec.joints
    assert j.shape == (50, 17, 3) and rec.fps == 100.0 and np.isfinite(j).all()
    # Bell's hip centres: 36 % of the 0.26 m ASIS width to each side, below and behind mid-ASIS.
    assert np.allclose(j[:, 1, 0] - j[:, 4, 0], 2 * 0.36 * 0.26, atol=1e-9)
    assert np.allclose(j[:, 0], (j[:, 1] + j[:, 4]) / 2)
    # 30 % of the ASIS width below the ASIS (0.95 m, the floor moved down to the ankles' 0.08 m).
    assert np.allclose(j[:, 0, 2], 0.95 - 0.08 - 0.30 * 0.26)
    assert np.allclose(j[:, 2, 0], 0.09) and np.allclose(j[:, 5, 0], -0.09)  # knees: mid of KNE, MEC
    walked = np.arange(50) * 0.01  # m along +y
    # Thorax: mean of C7 (gap filled) and CLAV; Spine: mean of T10 and STRN.
    assert np.allclose(j[:, 8, 0], 0.0) and np.allclose(j[:, 8, 1] - walked, -0.01)
    assert np.allclose(j[:, 7, 1] - walked, -0.01)
    assert np.allclose(j[:, 9], (j[:, 8] + j[:, 10]) / 2)  # Neck: midway between Thorax and Head
    # The take walks 1 m/s along +y: the reader keeps it (no axis flip for a z-up file).
    assert np.allclose(np.diff(j[:, 0, 1]) * rec.fps, 1.0)
    assert np.isclose(np.percentile(j[:, [3, 6], 2], 1.0), 0.0)  # the floor at the feet
    # Facing +y, the left hip is at smaller x (on the left of the walking direction).
    assert (j[:, 4, 0] < j[:, 1, 0]).all()


def test_missing_markers_are_named(tmp_path: Path) -> None:
    path = tmp_path / "bad.c3d"
    write_c3d(path, {k: v for k, v in PIG.items() if not k.endswith("ANK") and not k.endswith("MMA")})
    with pytest.raises(ValueError, match="ANK"):
        c3d.load_c3d(path, c3d.PLUG_IN_GAIT, name="x", licence="x", source="x")


def source(seconds: float = 12.0) -> walks.WalkSource:
    joints = dataset.synthetic_walk(np.random.default_rng(3), seconds, 30.0)
    return walks.WalkSource("synthetic/walk", "synthetic", joints, 30.0, False)


def test_gait_cycle_finds_a_loop_of_the_walk() -> None:
    src = source()
    i, j, mismatch = walks.gait_cycle(src.joints, src.fps)
    # The synthetic gait repeats every 1 / 1.8 s: the cycle found spans whole periods.
    periods = (j - i) / src.fps * 1.8
    assert abs(periods - round(periods)) < 0.1 and mismatch < 0.02


def test_synthetic_walks_are_deterministic_and_varied() -> None:
    srcs = walks.sources_of([sd.Recording("c3d/synthetic_walk", 30.0, source().joints, "x", "x", True)])
    assert len(srcs) == 1 and srcs[0].loop  # a take that walks throughout: looped by gait cycle
    a = walks.synthetic_walks(srcs, 2.0, seed=5)
    b = walks.synthetic_walks(srcs, 2.0, seed=5)
    c = walks.synthetic_walks(srcs, 2.0, seed=6)
    assert len(a) == len(b) and all(np.array_equal(x.joints, y.joints) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0].joints, c[0].joints)
    joints = np.concatenate([w.joints for w in a])
    assert sum(len(w.joints) for w in a) / 10.0 >= 120.0 and all(w.fps == 10.0 for w in a)
    speed = np.concatenate([np.linalg.norm(np.diff(w.joints[:, 0, :2], axis=0), axis=-1) * 10 for w in a])
    assert (speed < 0.05).mean() > 0.02 and speed.max() > 1.0  # stops, and brisk walking
    # The body's bones keep their lengths (re-timing interpolates neighbouring frames only).
    src_len = np.linalg.norm(source().joints[:, 2] - source().joints[:, 1], axis=-1)
    got = np.linalg.norm(joints[:, 2] - joints[:, 1], axis=-1)
    assert got.min() > 0.97 * src_len.min() and got.max() < 1.03 * src_len.max()
    # Steady walks go on at the source's own pace.
    steady = walks.steady_walks(srcs, 3, seed=0)
    v = np.concatenate([np.linalg.norm(np.diff(w[:, 0, :2], axis=0), axis=-1) * 10 for w in steady])
    assert len(steady) == 3 and v.mean() > 0.5 and (v < 0.05).mean() == 0.0
