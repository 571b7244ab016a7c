"""DeepMimic clip parsing on synthetic two- and four-frame clips with a synthetic humanoid URDF."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from stpotr.data.deepmimic import URDF_SCALE, load_deepmimic, quaternion_matrices, tile_loop
from stpotr.data.skeleton import JOINT_NAMES

# Same joint tree, types and axes as pybullet's humanoid.urdf, with round offsets (URDF units).
_JOINTS = [
    ("chest", "root", "spherical", (0, 1, 0)),
    ("neck", "chest", "spherical", (0, 1, 0)),
    ("right_hip", "root", "spherical", (0, 0, 0.4)),
    ("right_knee", "right_hip", "revolute", (0, -1.6, 0)),
    ("right_ankle", "right_knee", "spherical", (0, -1.6, 0)),
    ("right_shoulder", "chest", "spherical", (0, 1, 0.8)),
    ("right_elbow", "right_shoulder", "revolute", (0, -1.2, 0)),
    ("right_wrist", "right_elbow", "fixed", (0, -1.0, 0)),
    ("left_hip", "root", "spherical", (0, 0, -0.4)),
    ("left_knee", "left_hip", "revolute", (0, -1.6, 0)),
    ("left_ankle", "left_knee", "spherical", (0, -1.6, 0)),
    ("left_shoulder", "chest", "spherical", (0, 1, -0.8)),
    ("left_elbow", "left_shoulder", "revolute", (0, -1.2, 0)),
    ("left_wrist", "left_elbow", "fixed", (0, -1.0, 0)),
]


def write_urdf(path: Path) -> Path:
    links = [
        '<link name="root"/>',
        '<link name="neck"><inertial><origin rpy="0 0 0" xyz="0 0.8 0"/></inertial></link>',
    ]
    joints = []
    for name, parent, kind, xyz in _JOINTS:
        if name != "neck":
            links.append(f'<link name="{name}"/>')
        axis = '<axis xyz="0 0 1"/>' if kind == "revolute" else ""
        joints.append(
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{name}"/>'
            f'<origin rpy="0 0 0" xyz="{xyz[0]} {xyz[1]} {xyz[2]}"/>{axis}</joint>'
        )
    path.write_text(
        '<robot name="humanoid">' + "".join(links + joints) + "</robot>\x00"
    )  # trailing NUL as shipped
    return path


def frame(
    duration: float,
    root: tuple[float, float, float],
    root_q: tuple[float, ...] = (1, 0, 0, 0),
    rknee: float = 0.0,
) -> list[float]:
    row = [duration, *root, *root_q]
    ident = [1.0, 0.0, 0.0, 0.0]
    for kind in ("s", "s", "s", "r", "s", "s", "r", "s", "r", "s", "s", "r"):
        row += ident if kind == "s" else [0.0]
    row[20] = rknee
    assert len(row) == 44
    return row


def write_clip(path: Path, frames: list[list[float]], loop: str = "wrap") -> Path:
    path.write_text(json.dumps({"Loop": loop, "Frames": frames}))
    return path


def test_two_frame_clip_layout_units_and_axes(tmp_path: Path) -> None:
    urdf = write_urdf(tmp_path / "humanoid.urdf")
    yaw90 = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)  # +90 deg about y-up
    clip = write_clip(
        tmp_path / "humanoid3d_test.txt",
        [frame(0.5, (0, 0.9, 0), rknee=-math.pi / 2), frame(0.0, (1, 0.9, 2), root_q=yaw90)],
    )
    rec = load_deepmimic(clip, urdf)
    assert rec.name == "deepmimic/humanoid3d_test" and rec.fps == pytest.approx(2.0)
    assert rec.joints.shape == (2, len(JOINT_NAMES), 3)
    s = URDF_SCALE
    j0, j1 = rec.joints
    np.testing.assert_allclose(j0[0], [0, 0, 0.9], atol=1e-12)  # root (m, y-up -> z-up)
    np.testing.assert_allclose(j0[1], [0, -0.4 * s, 0.9], atol=1e-12)  # right hip at -y (URDF +z = right)
    np.testing.assert_allclose(j0[4], [0, 0.4 * s, 0.9], atol=1e-12)
    np.testing.assert_allclose(j0[2], [0, -0.4 * s, 0.9 - 1.6 * s], atol=1e-12)
    # Knee at -90 deg about the URDF z axis: the shin points backwards (-x), not down.
    np.testing.assert_allclose(j0[3], [-1.6 * s, -0.4 * s, 0.9 - 1.6 * s], atol=1e-12)
    np.testing.assert_allclose(j0[7], [0, 0, 0.9 + s], atol=1e-12)  # Spine = chest joint
    np.testing.assert_allclose(j0[8], [0, 0, 0.9 + 1.5 * s], atol=1e-12)  # Thorax: halfway to the neck
    np.testing.assert_allclose(j0[9], [0, 0, 0.9 + 2 * s], atol=1e-12)  # Neck joint
    np.testing.assert_allclose(j0[10], [0, 0, 0.9 + 2.8 * s], atol=1e-12)  # Head: neck link's inertial origin
    np.testing.assert_allclose(j0[13], [0, 0.8 * s, 0.9 + 2 * s - 2.2 * s], atol=1e-12)  # LWrist
    # Frame 1: root at file (1, 0.9, 2) -> world (1, -2, 0.9); yaw +90 about up: facing +y, right hip at +x.
    np.testing.assert_allclose(j1[0], [1, -2, 0.9], atol=1e-12)
    np.testing.assert_allclose(j1[1], [1 + 0.4 * s, -2, 0.9], atol=1e-12)


def test_variable_durations_resample_on_actual_time_stamps(tmp_path: Path) -> None:
    urdf = write_urdf(tmp_path / "humanoid.urdf")
    rows = [
        frame(d, (x, 0.9, 0)) for d, x in ((0.1, 0.0), (0.1, 1.0), (0.2, 2.0), (0.0, 3.0))
    ]  # t = 0, .1, .2, .4
    rec = load_deepmimic(write_clip(tmp_path / "c.txt", rows), urdf)
    assert rec.fps == pytest.approx(10.0)
    np.testing.assert_allclose(rec.joints[:, 0, 0], [0.0, 1.0, 2.0, 2.5, 3.0], atol=1e-12)


def test_tiling_a_loop_continues_its_motion(tmp_path: Path) -> None:
    urdf = write_urdf(tmp_path / "humanoid.urdf")
    rows = [frame(0.5, (0.5 * k, 0.9, 0)) for k in range(5)]  # 2 s, 0.5 m per frame along +x
    rec = load_deepmimic(write_clip(tmp_path / "w.txt", rows), urdf, min_duration=7.0)
    assert rec.duration >= 7.0
    np.testing.assert_allclose(np.diff(rec.joints[:, 0, 0]), 0.5, atol=1e-9)  # seamless, same speed
    np.testing.assert_allclose(
        rec.joints[:, 0, 1:], rec.joints[:1, 0, 1:].repeat(rec.num_frames, 0), atol=1e-9
    )
    once = load_deepmimic(write_clip(tmp_path / "n.txt", rows, loop="none"), urdf, min_duration=7.0)
    assert once.num_frames == 5  # only "wrap" clips loop


def test_tile_loop_turns_with_the_clip() -> None:
    # A pose that turns by 90 degrees about z from first to last frame keeps turning when tiled.
    base = np.random.default_rng(0).normal(size=(17, 3))
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    clip = np.stack([base, base @ rz.T])
    tiled = tile_loop(clip, 5)
    np.testing.assert_allclose(tiled[4], base @ np.linalg.matrix_power(rz, 4).T, atol=1e-9)  # full circle
    np.testing.assert_allclose(tiled[2], base @ (rz @ rz).T, atol=1e-9)


def test_quaternion_order_is_w_x_y_z() -> None:
    r = quaternion_matrices(np.array([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)]))
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # 90 deg about z


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("not json", "not valid JSON"),
        (json.dumps({"Loop": "wrap"}), "no 'Frames'"),
        (json.dumps({"Frames": [[0.1] * 43, [0.0] * 43]}), "must have 44 numbers"),
        (json.dumps({"Frames": [frame(0.1, (0, 0, 0))]}), "at least 2 frames"),
        (
            json.dumps({"Frames": [frame(0.0, (0, 0, 0)), frame(0.0, (0, 0, 0))]}),
            "durations must be positive",
        ),
    ],
)
def test_malformed_clips_raise_clear_errors(tmp_path: Path, content: str, message: str) -> None:
    urdf = write_urdf(tmp_path / "humanoid.urdf")
    clip = tmp_path / "bad.txt"
    clip.write_text(content)
    with pytest.raises(ValueError, match=message):
        load_deepmimic(clip, urdf)


def test_urdf_missing_a_joint_is_named(tmp_path: Path) -> None:
    urdf = write_urdf(tmp_path / "humanoid.urdf")
    urdf.write_text(urdf.read_text().replace('<child link="left_elbow"/>', '<child link="forearm"/>'))
    clip = write_clip(tmp_path / "c.txt", [frame(0.1, (0, 0.9, 0)), frame(0.0, (0, 0.9, 0))])
    with pytest.raises(ValueError, match="left_elbow"):
        load_deepmimic(clip, urdf)
