"""DeepMimic clips (pybullet_data/data/motions/*.txt) with bone offsets from humanoid.urdf.

File layout, established from pybullet 3.2.7's own loader (pybullet_envs/deep_mimic/env/
humanoid_pose_interpolator.py, which indexes the rows) and checked against the URDF's joint types:
a JSON object with ``Frames`` (and ``Loop``: "wrap" or "none"); each row has 44 numbers:

    0 duration of this frame (s; the last row's is 0 or unused)
    1-3 root position (m, y-up)    4-7 root rotation quaternion (w, x, y, z)
    8-11 chest (w, x, y, z)        12-15 neck
    16-19 right hip   20 right knee (one angle, rad, about the joint's URDF axis)
    21-24 right ankle 25-28 right shoulder  29 right elbow (angle)
    30-33 left hip    34 left knee (angle)  35-38 left ankle  39-42 left shoulder  43 left elbow (angle)

Joint rotations are local (relative to the parent link). The URDF is in y-up units that pybullet
scales by 0.25 (globalScaling=0.25 in humanoid_stable_pd.py); its frame has x forward, y up and
z to the right, so converting to z-up (x' = x, y' = -z, z' = y) puts the left hip at +y when
facing +x. The motion's root height (~0.85 m) is already in metres above the simulated floor
(y = 0), so the floor is kept, not re-estimated.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .motion import Recording
from .skeleton import DEEPMIMIC_MAP, y_up_to_z_up

URDF_SCALE = 0.25  # pybullet loads humanoid.urdf with globalScaling=0.25

# (joint, first column, kind) in row order; "sphere" = 4 quaternion values, "revolute" = 1 angle.
# Each side's leg and arm take 14 columns: hip, knee, ankle, shoulder, elbow.
_LIMB = (("hip", 0, "sphere"), ("knee", 4, "revolute"), ("ankle", 5, "sphere"),
         ("shoulder", 9, "sphere"), ("elbow", 13, "revolute"))  # fmt: skip
_LAYOUT: tuple[tuple[str, int, str], ...] = (
    ("chest", 8, "sphere"),
    ("neck", 12, "sphere"),
    *((f"{side}_{joint}", start + offset, kind)
      for side, start in (("right", 16), ("left", 30)) for joint, offset, kind in _LIMB),
)  # fmt: skip
ROW_LENGTH = 44


@dataclass(frozen=True, eq=False)
class UrdfJoint:
    name: str
    parent: str  # parent link name
    origin: np.ndarray  # (3,) in URDF units, offset from the parent link's frame
    axis: np.ndarray  # (3,) revolute axis (unused for other types)
    kind: str


@dataclass(frozen=True, eq=False)
class Humanoid:
    joints: dict[str, UrdfJoint]  # keyed by child link name (= joint name in humanoid.urdf)
    head: np.ndarray  # (3,) head centre in the neck link's frame (URDF units)


def read_humanoid_urdf(path: str | Path) -> Humanoid:
    """Joint origins and axes of pybullet's humanoid.urdf (rpy of every joint origin is 0 there)."""
    raw = Path(path).read_bytes().replace(b"\x00", b"")  # the shipped file ends with a NUL byte
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise ValueError(f"URDF {path}: not valid XML ({exc})") from None
    joints: dict[str, UrdfJoint] = {}
    for j in root.iter("joint"):
        parent, child, origin = j.find("parent"), j.find("child"), j.find("origin")
        if parent is None or child is None:
            raise ValueError(f"URDF {path}: joint {j.get('name')} lacks a parent or child")
        xyz = origin.get("xyz", "0 0 0") if origin is not None else "0 0 0"
        rpy = origin.get("rpy", "0 0 0") if origin is not None else "0 0 0"
        if any(float(v) != 0.0 for v in rpy.split()):
            raise ValueError(f"URDF {path}: joint {j.get('name')} has a non-zero rpy, not supported")
        axis_el = j.find("axis")
        axis = axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0"
        joints[str(child.get("link"))] = UrdfJoint(
            name=str(j.get("name")),
            parent=str(parent.get("link")),
            origin=np.array([float(v) for v in xyz.split()]),
            axis=np.array([float(v) for v in axis.split()]),
            kind=str(j.get("type")),
        )
    needed = [name for name, _, _ in _LAYOUT] + ["chest", "neck", "right_wrist", "left_wrist"]
    missing = sorted({n for n in needed if n not in joints})
    if missing:
        raise ValueError(f"URDF {path}: missing joint(s) {missing}")
    # The head: the neck link's inertial origin (the centre of its head sphere).
    head = np.zeros(3)
    for link in root.iter("link"):
        if link.get("name") == "neck":
            origin = link.find("inertial/origin")
            if origin is not None:
                head = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
    if not head.any():
        raise ValueError(f"URDF {path}: the neck link has no inertial origin to place the head")
    return Humanoid(joints, head)


def quaternion_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from quaternions (..., 4) in (w, x, y, z) order, normalised first."""
    q = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < 1e-8):
        raise ValueError("DeepMimic: a quaternion has zero length")
    w, x, y, z = np.moveaxis(q / norm, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def axis_angle_matrices(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (T, 3, 3) about a fixed unit axis by angles (T,) in radians (Rodrigues)."""
    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    a = np.asarray(angle, dtype=np.float64)[:, None, None]
    out: np.ndarray = np.eye(3) + np.sin(a) * kx + (1 - np.cos(a)) * (kx @ kx)
    return out


def deepmimic_fk(frames: np.ndarray, humanoid: Humanoid) -> dict[str, np.ndarray]:
    """Global positions (T, 3) in metres, y-up, of every point DEEPMIMIC_MAP names."""
    t = frames.shape[0]
    s = URDF_SCALE
    pos: dict[str, np.ndarray] = {"root": frames[:, 1:4].copy()}
    rot: dict[str, np.ndarray] = {"root": quaternion_matrices(frames[:, 4:8])}
    local: dict[str, np.ndarray] = {}
    for name, col, kind in _LAYOUT:
        j = humanoid.joints[name]
        if kind == "sphere":
            local[name] = quaternion_matrices(frames[:, col : col + 4])
        else:
            local[name] = axis_angle_matrices(j.axis, frames[:, col])

    def place(link: str) -> None:
        j = humanoid.joints[link]
        if j.parent not in pos:
            place(j.parent)
        p_rot = rot[j.parent]
        pos[link] = pos[j.parent] + p_rot @ (j.origin * s)
        rot[link] = p_rot @ local[link] if link in local else p_rot

    for link in [name for name, _, _ in _LAYOUT] + ["right_wrist", "left_wrist"]:
        if link not in pos:
            place(link)
    neck_origin = humanoid.joints["neck"].origin * s
    pos["thorax"] = pos["chest"] + rot["chest"] @ (0.5 * neck_origin)
    pos["head"] = pos["neck"] + rot["neck"] @ (humanoid.head * s)
    assert all(v.shape == (t, 3) for v in pos.values())
    return pos


def _uniform(times: np.ndarray, values: np.ndarray, fps: float) -> np.ndarray:
    """Linear interpolation of values (T, ...) at actual times onto a uniform grid at fps."""
    n = int(np.floor(times[-1] * fps + 1e-6)) + 1
    grid = np.arange(n) / fps
    flat = values.reshape(values.shape[0], -1)
    out = np.stack([np.interp(grid, times, flat[:, c]) for c in range(flat.shape[1])], axis=1)
    return out.reshape((n,) + values.shape[1:])


def _yaw_transform(first: np.ndarray, last: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation about z and ground translation that best map pose ``first`` (17, 3) onto ``last``.

    Least squares over all joints (2-D Kabsch): the hip line alone sways by several degrees in a gait cycle.
    """
    ca, cb = first[:, :2].mean(axis=0), last[:, :2].mean(axis=0)
    pa, pb = first[:, :2] - ca, last[:, :2] - cb
    a = np.arctan2(float((pa[:, 0] * pb[:, 1] - pa[:, 1] * pb[:, 0]).sum()), float((pa * pb).sum()))
    r = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    shift = np.zeros(3)
    shift[:2] = cb - r[:2, :2] @ ca
    return r, shift


def tile_loop(joints: np.ndarray, min_frames: int) -> np.ndarray:
    """Repeat a looping clip (T, 17, 3) until it has at least min_frames frames.

    The last frame of a "wrap" clip is the first frame of the next cycle, so each new cycle is the
    clip moved by the yaw and ground translation that the clip itself makes from first to last
    frame (the same idea as DeepMimic's cycle offset, with the heading change too so turning clips
    keep turning). The shipped loops close only approximately: the seam adds up to 2-8 cm
    (run: 19 cm, about one frame's motion) to one frame step per cycle. Repeats add no new motion:
    split such a clip by recording, never by time segment.
    """
    if joints.shape[0] >= min_frames or joints.shape[0] < 2:
        return joints
    r, shift = _yaw_transform(joints[0], joints[-1])
    cycle = joints[:-1]
    parts = [cycle]
    current = cycle
    total = cycle.shape[0]
    while total + 1 < min_frames:
        current = current @ r.T + shift
        parts.append(current)
        total += cycle.shape[0]
    last = parts[-1][0] @ r.T + shift  # closes the final cycle (its "last" frame)
    return np.concatenate(parts + [last[None]], axis=0)


def load_deepmimic(
    path: str | Path,
    urdf: str | Path,
    *,
    name: str | None = None,
    licence: str = "zlib",
    source: str = "pybullet==3.2.7",
    min_duration: float = 0.0,
) -> Recording:
    """Read one DeepMimic clip into a Recording at its native rate.

    Frame durations may vary (humanoid3d_roll mixes 1/60 s and 1/30 s): time stamps are the running
    sum of durations, the native fps is 1 / median duration, and the joint positions are linearly
    interpolated from the actual time stamps onto that uniform grid. ``min_duration`` (s) tiles a
    "wrap" clip (see tile_loop); 0 keeps it as it is.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"DeepMimic {path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict) or "Frames" not in data:
        raise ValueError(f"DeepMimic {path}: no 'Frames' list")
    try:
        frames = np.array(data["Frames"], dtype=np.float64)
    except ValueError:
        raise ValueError(f"DeepMimic {path}: 'Frames' rows are not all numbers of equal length") from None
    if frames.ndim != 2 or frames.shape[1] != ROW_LENGTH:
        raise ValueError(
            f"DeepMimic {path}: each frame must have {ROW_LENGTH} numbers (humanoid layout), "
            f"got shape {frames.shape}"
        )
    if frames.shape[0] < 2:
        raise ValueError(f"DeepMimic {path}: needs at least 2 frames, got {frames.shape[0]}")
    durations = frames[:-1, 0]  # the last row's duration leads nowhere
    if np.any(durations <= 0):
        raise ValueError(
            f"DeepMimic {path}: frame durations must be positive (row {int(np.argmin(durations))})"
        )
    times = np.concatenate([[0.0], np.cumsum(durations)])
    fps = 1.0 / float(np.median(durations))
    points = deepmimic_fk(frames, read_humanoid_urdf(urdf))
    joints = y_up_to_z_up(np.stack([points[n] for n in DEEPMIMIC_MAP.names], axis=1))
    if not np.allclose(durations, durations[0], rtol=1e-4):
        joints = _uniform(times, joints, fps)
    if data.get("Loop") == "wrap" and min_duration > 0:
        joints = tile_loop(joints, int(np.ceil(min_duration * fps)) + 1)
    return Recording(
        name=name or f"deepmimic/{path.stem}",
        fps=fps,
        joints=np.ascontiguousarray(joints, dtype=np.float64),
        licence=licence,
        source=source,
        permissive=True,
    )
