"""BVH parsing, forward kinematics on hand-computed cases, and the mapping to the 17 joints."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from stpotr.data.bvh import axis_rotation, bvh_recording, forward_kinematics, parse_bvh, read_bvh
from stpotr.data.checks import recording_stats
from stpotr.data.skeleton import LAFAN1_MAP, JointMap

ROOT6 = "Xposition Yposition Zposition Zrotation Xrotation Yrotation"


def chain_bvh(
    rows: Sequence[Sequence[float]], order: str = "Zrotation Xrotation Yrotation", frame_time: float = 0.1
) -> str:
    """Root (6 channels) -> A (offset 1 0 0, 3 rotations) -> B (offset 1 0 0, 3 rotations) -> End Site."""
    motion = "\n".join(" ".join(str(v) for v in r) for r in rows)
    return f"""HIERARCHY
ROOT Root
{{
  OFFSET 0 0 0
  CHANNELS 6 {ROOT6}
  JOINT A
  {{
    OFFSET 1 0 0
    CHANNELS 3 {order}
    JOINT B
    {{
      OFFSET 1 0 0
      CHANNELS 3 {order}
      End Site
      {{
        OFFSET 0 1 0
      }}
    }}
  }}
}}
MOTION
Frames: {len(rows)}
Frame Time: {frame_time}
{motion}
"""


def test_axis_rotations_follow_the_right_hand_rule() -> None:
    x, y, z = np.eye(3)
    np.testing.assert_allclose(axis_rotation(2, np.array(90.0)) @ x, y, atol=1e-12)
    np.testing.assert_allclose(axis_rotation(0, np.array(90.0)) @ y, z, atol=1e-12)
    np.testing.assert_allclose(axis_rotation(1, np.array(90.0)) @ z, x, atol=1e-12)


def test_fk_root_translation_and_90_degrees_about_each_axis() -> None:
    rows = [
        [1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0],  # rest pose, shifted
        [1, 2, 3, 90, 0, 0, 0, 0, 0, 0, 0, 0],  # root Z 90: x -> y
        [0, 0, 0, 0, 90, 0, 0, 0, 0, 0, 0, 0],  # root X 90: x unchanged
        [0, 0, 0, 0, 0, 90, 0, 0, 0, 0, 0, 0],  # root Y 90: x -> -z
    ]
    bvh = parse_bvh(chain_bvh(rows))
    pos = forward_kinematics(bvh)
    assert pos.shape == (4, 3, 3)
    np.testing.assert_allclose(pos[0], [[1, 2, 3], [2, 2, 3], [3, 2, 3]], atol=1e-12)
    np.testing.assert_allclose(pos[1], [[1, 2, 3], [1, 3, 3], [1, 4, 3]], atol=1e-12)
    np.testing.assert_allclose(pos[2], [[0, 0, 0], [1, 0, 0], [2, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(pos[3], [[0, 0, 0], [0, 0, -1], [0, 0, -2]], atol=1e-12)
    assert bvh.fps == pytest.approx(10.0)
    assert bvh.joints[2].end_site is not None


def test_fk_chain_of_two_joints_composes_rotations() -> None:
    # Root Z 90 turns A's offset to +y; A's own Z 90 makes B's offset point to -x: B = (0,1,0) + (-1,0,0).
    rows = [[0, 0, 0, 90, 0, 0, 90, 0, 0, 0, 0, 0]]
    pos = forward_kinematics(parse_bvh(chain_bvh(rows)))
    np.testing.assert_allclose(pos[0, 1], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(pos[0, 2], [-1, 1, 0], atol=1e-12)


def test_rotation_channels_compose_in_listed_order() -> None:
    # A: Z 90 and X 90. Listed Z X Y: R = Rz Rx, so B's offset (1,0,0) -> Rz (Rx x) = Rz x = y.
    # Listed X Y Z (values in that order): R = Rx Rz, x -> Rx (Rz x) = Rx y = z.
    zxy = forward_kinematics(parse_bvh(chain_bvh([[0, 0, 0, 0, 0, 0, 90, 90, 0, 0, 0, 0]])))
    np.testing.assert_allclose(zxy[0, 2] - zxy[0, 1], [0, 1, 0], atol=1e-12)
    xyz = parse_bvh(
        chain_bvh([[0, 0, 0, 0, 0, 0, 90, 0, 90, 0, 0, 0]], order="Xrotation Yrotation Zrotation")
    )
    d = forward_kinematics(xyz)[0, 2] - forward_kinematics(xyz)[0, 1]
    np.testing.assert_allclose(d, [0, 0, 1], atol=1e-12)


def test_position_channels_in_any_order_replace_the_offset() -> None:
    text = """HIERARCHY
ROOT R
{
  OFFSET 100 100 100
  CHANNELS 6 Yrotation Zposition Xposition Yposition Xrotation Zrotation
  JOINT C
  {
    OFFSET 0 5 0
    CHANNELS 1 Yposition
    End Site
    {
      OFFSET 0 0 0
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.01
90 3 1 2 0 0 7
"""
    pos = forward_kinematics(parse_bvh(text))
    np.testing.assert_allclose(pos[0, 0], [1, 2, 3], atol=1e-12)  # root: channels, not OFFSET
    np.testing.assert_allclose(pos[0, 1], [1, 9, 3], atol=1e-12)  # Y 90 leaves (0, 7, 0) as is


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "expected 'HIERARCHY'"),
        (chain_bvh([[0] * 12]).replace("OFFSET 1 0 0", "OFFSET 1 0", 1), "expected a number"),
        (chain_bvh([[0] * 12]).replace("Zrotation Xrotation", "Zrotation Wrotation", 1), "unknown channel"),
        (chain_bvh([[0] * 12]).replace("Frame Time: 0.1", "Frame Time: 0"), "Frame Time must be positive"),
        (chain_bvh([[0] * 12]).replace("Frames: 1", "Frames: 2"), "MOTION has 12 values, expected 2 frames"),
        (chain_bvh([[0] * 12]).replace("0 0 0 0 0 0 0 0 0 0 0 0", "0 0 0 0 0 x 0 0 0 0 0 0"), "not a number"),
        (chain_bvh([[0] * 12]).split("MOTION")[0], "unexpected end of file"),
        (chain_bvh([[0] * 12]).replace("JOINT B", "JOINT A"), "duplicate joint names"),
    ],
)
def test_malformed_bvh_raises_a_clear_value_error(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_bvh(text)


def test_extra_whole_rows_beyond_frames_are_dropped() -> None:
    bvh = parse_bvh(chain_bvh([[0] * 12, [1] * 12]).replace("Frames: 2", "Frames: 1"))
    assert bvh.num_frames == 1
    assert bvh.motion[0, 0] == 0


# A LAFAN1-named skeleton in cm, y-up, facing +x at rest: its left side is at -z (= +y after z-up).
LAFAN_JOINTS: list[tuple[str, str | None, tuple[float, float, float]]] = [
    ("Hips", None, (0, 0, 0)),
    ("LeftUpLeg", "Hips", (0, 0, -10)),
    ("LeftLeg", "LeftUpLeg", (0, -43, 0)),
    ("LeftFoot", "LeftLeg", (0, -42, 0)),
    ("LeftToe", "LeftFoot", (15, -6, 0)),
    ("RightUpLeg", "Hips", (0, 0, 10)),
    ("RightLeg", "RightUpLeg", (0, -43, 0)),
    ("RightFoot", "RightLeg", (0, -42, 0)),
    ("RightToe", "RightFoot", (15, -6, 0)),
    ("Spine", "Hips", (0, 10, 0)),
    ("Spine1", "Spine", (0, 12, 0)),
    ("Spine2", "Spine1", (0, 12, 0)),
    ("Neck", "Spine2", (0, 20, 0)),
    ("Head", "Neck", (0, 10, 0)),
    ("LeftShoulder", "Spine2", (0, 15, -5)),
    ("LeftArm", "LeftShoulder", (0, 0, -12)),
    ("LeftForeArm", "LeftArm", (0, -30, 0)),
    ("LeftHand", "LeftForeArm", (0, -25, 0)),
    ("RightShoulder", "Spine2", (0, 15, 5)),
    ("RightArm", "RightShoulder", (0, 0, 12)),
    ("RightForeArm", "RightArm", (0, -30, 0)),
    ("RightHand", "RightForeArm", (0, -25, 0)),
]


def lafan_like_bvh(n_frames: int, speed_cm_per_frame: float, height_cm: float = 97.0) -> str:
    children: dict[str | None, list[int]] = {}
    for i, (_, parent, _) in enumerate(LAFAN_JOINTS):
        children.setdefault(parent, []).append(i)

    def block(i: int, depth: int) -> str:
        name, parent, off = LAFAN_JOINTS[i]
        pad = "  " * depth
        head = f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}\n{pad}{{\n"
        chans = (
            "6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
            if parent is None
            else "3 Zrotation Yrotation Xrotation"
        )
        body = f"{pad}  OFFSET {off[0]} {off[1]} {off[2]}\n{pad}  CHANNELS {chans}\n"
        kids = children.get(name, [])
        inner = (
            "".join(block(k, depth + 1) for k in kids)
            or f"{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 0 0\n{pad}  }}\n"
        )
        return head + body + inner + f"{pad}}}\n"

    rows = []
    n_channels = 6 + 3 * (len(LAFAN_JOINTS) - 1)
    for t in range(n_frames):
        row = [0.0] * n_channels
        row[0], row[1] = t * speed_cm_per_frame, height_cm
        rows.append(" ".join(str(v) for v in row))
    return (
        "HIERARCHY\n"
        + block(0, 0)
        + f"MOTION\nFrames: {n_frames}\nFrame Time: 0.033333\n"
        + "\n".join(rows)
        + "\n"
    )


def test_lafan_names_map_to_the_17_joints_in_metres_z_up(tmp_path: Path) -> None:
    path = tmp_path / "walk.bvh"
    path.write_text(lafan_like_bvh(40, 3.0))  # 3 cm per frame at 30 fps = 0.9 m/s along +x
    bvh = read_bvh(path)
    assert bvh.fps == 30.0  # 1 / 0.033333 snapped
    rec = bvh_recording(
        bvh, name="t/walk", joint_map=LAFAN1_MAP, metres_per_unit=0.01, licence="x", source="y"
    )
    assert rec.joints.shape == (40, 17, 3) and rec.joints.dtype == np.float64
    j = rec.joints[0]
    np.testing.assert_allclose(j[0], [0, 0, 0.97], atol=1e-9)  # Hip: cm -> m, y-up -> z-up, floor kept
    np.testing.assert_allclose(j[4], [0, 0.10, 0.97], atol=1e-9)  # LHip at +y (left when facing +x)
    np.testing.assert_allclose(j[1], [0, -0.10, 0.97], atol=1e-9)
    np.testing.assert_allclose(j[6], [0, 0.10, 0.12], atol=1e-9)  # LFoot = LeftFoot (ankle)
    np.testing.assert_allclose(j[8], [0, 0, 0.97 + 0.34], atol=1e-9)  # Thorax = Spine2
    np.testing.assert_allclose(j[11], [0, 0.17, 0.97 + 0.49], atol=1e-9)  # LShoulder = LeftArm
    np.testing.assert_allclose(j[13], [0, 0.17, 0.97 + 0.49 - 0.55], atol=1e-9)  # LWrist = LeftHand
    stats = recording_stats(rec)
    assert stats.hip_speed == pytest.approx(0.9, rel=1e-3)
    assert stats.left_on_left == 1.0  # (velocity x hip line) > 0: the left hip is on the left
    floored = bvh_recording(
        bvh, name="t", joint_map=LAFAN1_MAP, metres_per_unit=0.01, licence="x", source="y", shift_floor=True
    )
    assert np.percentile(floored.joints[:, [3, 6], 2], 1) == pytest.approx(0.0, abs=1e-12)


def test_a_missing_source_joint_is_named() -> None:
    bvh = parse_bvh(lafan_like_bvh(2, 0.0).replace("Spine2", "Chest"))
    broken = JointMap("lafan1", LAFAN1_MAP.names)
    with pytest.raises(ValueError, match="Spine2"):
        bvh_recording(bvh, name="t", joint_map=broken, metres_per_unit=0.01, licence="x", source="y")


def test_a_folder_of_the_users_recordings(tmp_path: Path) -> None:
    """read_folder: BVH units from the thighs (cm here), npz as given, in name order."""
    from stpotr.data import read_folder

    (tmp_path / "b_walk.bvh").write_text(lafan_like_bvh(30, 2.0))
    joints = np.zeros((40, 17, 3))
    joints[:, :, 0] = np.arange(40)[:, None] * 0.03
    np.savez(tmp_path / "a_take.npz", joints=joints, fps=30.0)
    (tmp_path / "notes.txt").write_text("ignored")
    recs = read_folder(tmp_path)
    assert [r.name for r in recs] == ["user/a_take", "user/b_walk"]
    assert not any(r.permissive for r in recs)
    np.testing.assert_array_equal(recs[0].joints, joints)
    bvh = bvh_recording(
        read_bvh(tmp_path / "b_walk.bvh"),
        name="x",
        joint_map=LAFAN1_MAP,
        metres_per_unit=0.01,
        licence="x",
        source="x",
    )
    np.testing.assert_allclose(recs[1].joints, bvh.joints)
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="holds no"):
        read_folder(tmp_path / "empty")
    np.savez(tmp_path / "bad.npz", joints=np.zeros((3, 16, 3)), fps=30.0)
    with pytest.raises(ValueError, match="bad.npz"):
        read_folder(tmp_path / "bad.npz")
