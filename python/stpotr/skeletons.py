"""Skeleton adapters: a body tracker's joints, frame and units -> the model's 17 joints, z-up metres.

    adapter = stpotr.skeletons.Adapter("mediapipe", up="-y", units="m")
    joints, confidence = adapter(landmarks, visibility)    # (33, 3), (33,) -> (17, 3), (17,)
    tracker.push(t, joints, confidence)

Each format is its documented joint order (``FORMATS[name]``, names as the vendor writes them) and a
rule per model joint (``RULES[name]``): a weighted sum of source joints (weights sum to 1; a
missing source joint, NaN or below the confidence floor, makes the model joint missing, which the
tracker fills). Joint by joint, the common choices:

- **Hip** (pelvis): the format's pelvis / mid-hip joint, else the mean of its two hip joints.
- **RHip, RKnee, RFoot, LHip, LKnee, LFoot**: the hips, knees and *ankles* (Human3.6M's "foot" is
  the ankle).
- **Spine** (mid-torso): the format's navel / mid-spine joint, else the midpoint of pelvis and
  thorax.
- **Thorax** (the base of the neck): the format's neck joint, else the mean of the shoulders.
- **Neck/Nose**: the nose, else (SMPL: no face joints) the head joint.
- **Head** (top of the head): the format's head joint when it has one at the top (Azure Kinect,
  ZED), else the mean of the ears, else (SMPL) the head joint moved on from the neck by as much
  again (2 head - neck).
- **Shoulders, elbows, wrists**: the same joints.

Axes and units: ``units`` ("m", "cm", "mm") scales to metres; then either ``world_from_camera``
(a 4 x 4 homogeneous transform, metres, into a z-up world: what a robot's TF gives) or ``up``
names the source's up axis ("+z": already z-up; "+y": a y-up frame such as OpenGL's, x right;
"-y": a camera frame, x right, y down, z forward) and the points are turned to z-up right-handed
(for "-y": x forward = camera z, y left = -camera x, z up = -camera y).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .skeleton import JOINT_NAMES, NUM_JOINTS

Rule = tuple[tuple[str, float], ...]


def _mean(*names: str) -> Rule:
    return tuple((n, 1.0 / len(names)) for n in names)


def _one(name: str) -> Rule:
    return ((name, 1.0),)


def _limbs(names: dict[str, str]) -> dict[str, Rule]:
    """Rules of the joints every format has by name (hips, knees, ankles, arms)."""
    return {joint: _one(source) for joint, source in names.items()}


def _sides(*parts: str, each: bool = True) -> tuple[str, ...]:
    """`left_{part}`, `right_{part}` for each part in turn (`each=False`: every left one first)."""
    if each:
        return tuple(f"{side}_{p}" for p in parts for side in ("left", "right"))
    return tuple(f"{side}_{p}" for side in ("left", "right") for p in parts)


FORMATS: dict[str, tuple[str, ...]] = {
    # MediaPipe Pose (BlazePose) landmarks, 33.
    "mediapipe": (
        "nose",
        *_sides("eye_inner", "eye", "eye_outer", each=False),
        *_sides("ear"),
        "mouth_left",
        "mouth_right",
        *_sides("shoulder", "elbow", "wrist", "pinky", "index", "thumb"),
        *_sides("hip", "knee", "ankle", "heel", "foot_index"),
    ),
    # COCO's 17 keypoints (lifted to 3D by the user's lifter).
    "coco17": ("nose", *_sides("eye", "ear", "shoulder", "elbow", "wrist", "hip", "knee", "ankle")),
    # OpenPose BODY_25.
    "openpose25": (
        "Nose",
        "Neck",
        "RShoulder",
        "RElbow",
        "RWrist",
        "LShoulder",
        "LElbow",
        "LWrist",
        "MidHip",
        "RHip",
        "RKnee",
        "RAnkle",
        "LHip",
        "LKnee",
        "LAnkle",
        "REye",
        "LEye",
        "REar",
        "LEar",
        "LBigToe",
        "LSmallToe",
        "LHeel",
        "RBigToe",
        "RSmallToe",
        "RHeel",
    ),  # fmt: skip
    # Azure Kinect Body Tracking (and Orbbec's SDK for it), 32 joints.
    "azure_kinect": (
        "PELVIS",
        "SPINE_NAVEL",
        "SPINE_CHEST",
        "NECK",
        "CLAVICLE_LEFT",
        "SHOULDER_LEFT",
        "ELBOW_LEFT",
        "WRIST_LEFT",
        "HAND_LEFT",
        "HANDTIP_LEFT",
        "THUMB_LEFT",
        "CLAVICLE_RIGHT",
        "SHOULDER_RIGHT",
        "ELBOW_RIGHT",
        "WRIST_RIGHT",
        "HAND_RIGHT",
        "HANDTIP_RIGHT",
        "THUMB_RIGHT",
        "HIP_LEFT",
        "KNEE_LEFT",
        "ANKLE_LEFT",
        "FOOT_LEFT",
        "HIP_RIGHT",
        "KNEE_RIGHT",
        "ANKLE_RIGHT",
        "FOOT_RIGHT",
        "HEAD",
        "NOSE",
        "EYE_LEFT",
        "EAR_LEFT",
        "EYE_RIGHT",
        "EAR_RIGHT",
    ),  # fmt: skip
    # SMPL's 24 joints; SMPL-X's first 22 are the same body joints (pass them as "smplx").
    "smpl": (
        "pelvis",
        "left_hip",
        "right_hip",
        "spine1",
        "left_knee",
        "right_knee",
        "spine2",
        "left_ankle",
        "right_ankle",
        "spine3",
        "left_foot",
        "right_foot",
        "neck",
        "left_collar",
        "right_collar",
        "head",
        "left_shoulder",
        "right_shoulder",
        "left_elbow",
        "right_elbow",
        "left_wrist",
        "right_wrist",
        "left_hand",
        "right_hand",
    ),  # fmt: skip
}
FORMATS["smplx"] = FORMATS["smpl"][:22]


def _zed(name: str) -> str:
    """ZED's name of an Azure Kinect joint (SIDE_PART for PART_SIDE; its spine names)."""
    special = {"SPINE_NAVEL": "NAVAL_SPINE", "SPINE_CHEST": "CHEST_SPINE"}
    if name in special:
        return special[name]
    part, _, side = name.rpartition("_")
    return f"{side}_{part}" if side in ("LEFT", "RIGHT") else name


# Stereolabs ZED BODY_34: the Azure Kinect's joints in the same order, named SIDE_PART, plus the heels.
FORMATS["zed34"] = (*map(_zed, FORMATS["azure_kinect"]), "LEFT_HEEL", "RIGHT_HEEL")

_SNAKE = _limbs(
    {
        "RHip": "right_hip", "RKnee": "right_knee", "RFoot": "right_ankle", "LHip": "left_hip",
        "LKnee": "left_knee", "LFoot": "left_ankle", "LShoulder": "left_shoulder",
        "LElbow": "left_elbow", "LWrist": "left_wrist", "RShoulder": "right_shoulder",
        "RElbow": "right_elbow", "RWrist": "right_wrist",
    }
)  # fmt: skip
_HIPS_SHOULDERS = ("left_hip", "right_hip", "left_shoulder", "right_shoulder")
_FACE_FIRST = {
    "Hip": _mean("left_hip", "right_hip"),
    "Spine": _mean(*_HIPS_SHOULDERS),  # midway between the hips' and the shoulders' centres
    "Thorax": _mean("left_shoulder", "right_shoulder"),
    "Neck": _one("nose"),
    "Head": _mean("left_ear", "right_ear"),
}
_KINECT = {
    "Hip": _one("PELVIS"), "Spine": _one("SPINE_NAVEL"), "Thorax": _one("NECK"),
    "Neck": _one("NOSE"), "Head": _one("HEAD"), "RHip": _one("HIP_RIGHT"),
    "RKnee": _one("KNEE_RIGHT"), "RFoot": _one("ANKLE_RIGHT"), "LHip": _one("HIP_LEFT"),
    "LKnee": _one("KNEE_LEFT"), "LFoot": _one("ANKLE_LEFT"), "LShoulder": _one("SHOULDER_LEFT"),
    "LElbow": _one("ELBOW_LEFT"), "LWrist": _one("WRIST_LEFT"), "RShoulder": _one("SHOULDER_RIGHT"),
    "RElbow": _one("ELBOW_RIGHT"), "RWrist": _one("WRIST_RIGHT"),
}  # fmt: skip


RULES: dict[str, dict[str, Rule]] = {
    "mediapipe": {**_SNAKE, **_FACE_FIRST},
    "coco17": {**_SNAKE, **_FACE_FIRST},
    "openpose25": {
        "Hip": _one("MidHip"),
        "Spine": _mean("MidHip", "Neck"),
        "Thorax": _one("Neck"),
        "Neck": _one("Nose"),
        "Head": _mean("LEar", "REar"),
        "RHip": _one("RHip"),
        "RKnee": _one("RKnee"),
        "RFoot": _one("RAnkle"),
        "LHip": _one("LHip"),
        "LKnee": _one("LKnee"),
        "LFoot": _one("LAnkle"),
        "LShoulder": _one("LShoulder"),
        "LElbow": _one("LElbow"),
        "LWrist": _one("LWrist"),
        "RShoulder": _one("RShoulder"),
        "RElbow": _one("RElbow"),
        "RWrist": _one("RWrist"),
    },  # fmt: skip
    "azure_kinect": _KINECT,
    "zed34": {joint: tuple((_zed(n), w) for n, w in rule) for joint, rule in _KINECT.items()},
    "smpl": {
        **_SNAKE,
        "Hip": _one("pelvis"),
        "Spine": _one("spine2"),
        "Thorax": _one("neck"),
        "Neck": _one("head"),
        "Head": (("head", 2.0), ("neck", -1.0)),
    },
}
RULES["smplx"] = RULES["smpl"]

UP = ("+z", "+y", "-y")
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
# Rows: the z-up world's x, y, z in the source's axes.
_TURN = {
    "+z": np.eye(3),
    "+y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
    "-y": np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
}


# A rigid transform's rotation is orthonormal and its bottom row 0 0 0 1 to within this (a
# transform made from a float32 quaternion is, to about 1e-7).
RIGID_TOLERANCE = 1e-5


def _rigid(value: npt.ArrayLike) -> np.ndarray:
    """`value` as a 4 x 4 rigid transform (a rotation with determinant +1 and a translation), or
    ValueError saying what it is not: anything else (a mirror, a scale, a projection) would put
    the joints somewhere no body is and still give a prediction."""
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"world_from_camera must be a 4 x 4 matrix of numbers: {e}") from None
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise ValueError(f"world_from_camera must be a finite 4 x 4 matrix, got shape {m.shape}")
    if np.abs(m[3] - (0.0, 0.0, 0.0, 1.0)).max() > RIGID_TOLERANCE:
        raise ValueError(f"world_from_camera's bottom row must be 0 0 0 1, got {m[3].tolist()}")
    r = m[:3, :3]
    off = np.abs(r @ r.T - np.eye(3)).max()
    if off > RIGID_TOLERANCE:
        raise ValueError(
            f"world_from_camera's rotation is not orthonormal (R R^T is off the identity by {off:.3g}): "
            "a rigid transform has no scale or shear; put units in `units`"
        )
    if np.linalg.det(r) < 0:
        raise ValueError("world_from_camera is a mirror (determinant -1): a rigid transform never reflects")
    return m


@dataclass(frozen=True)
class Adapter:
    """Converts one format's joints (..., J, 3) and confidences (..., J) to the model's 17."""

    format: str
    up: str | None = None  # the source's up axis: one of UP; None: "+z" (or world_from_camera's)
    units: str = "m"
    # Stored as a tuple of 4 rows, so that adapters compare and hash by value.
    world_from_camera: npt.ArrayLike | None = None
    min_confidence: float = 0.3  # a source joint below this is missing
    _weights: np.ndarray = field(init=False, repr=False, compare=False)
    _needs: np.ndarray = field(init=False, repr=False, compare=False)
    _affine: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.format not in FORMATS:
            raise ValueError(f"unknown skeleton format {self.format!r}: one of {sorted(FORMATS)}")
        if self.up is not None and self.world_from_camera is not None:
            raise ValueError("give either up or world_from_camera: the transform says where up is")
        if self.up is not None and self.up not in UP:
            raise ValueError(f"up must be one of {UP}, got {self.up!r}")
        if self.units not in UNITS:
            raise ValueError(f"units must be one of {tuple(UNITS)}, got {self.units!r}")
        if not 0.0 <= self.min_confidence <= 1.0:  # NaN fails too
            raise ValueError(f"min_confidence must be in [0, 1], got {self.min_confidence!r}")
        names = FORMATS[self.format]
        w = np.zeros((NUM_JOINTS, len(names)))
        for j, joint in enumerate(JOINT_NAMES):
            for source, weight in RULES[self.format][joint]:
                w[j, names.index(source)] += weight
        affine = np.eye(4)
        affine[:3, :3] = _TURN[self.up or "+z"] * UNITS[self.units]
        if self.world_from_camera is not None:
            m = _rigid(self.world_from_camera)
            object.__setattr__(self, "world_from_camera", tuple(tuple(float(v) for v in row) for row in m))
            scale = np.eye(4)
            scale[:3, :3] *= UNITS[self.units]
            affine = m @ scale
        object.__setattr__(self, "_weights", w)
        object.__setattr__(self, "_needs", w != 0)
        object.__setattr__(self, "_affine", affine)

    @property
    def joints(self) -> tuple[str, ...]:
        """The format's joint order."""
        return FORMATS[self.format]

    def __call__(
        self, points: npt.ArrayLike, confidence: npt.ArrayLike | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(..., J, 3) source points (and (..., J) confidences) -> (..., 17, 3) world joints and
        (..., 17) confidences (the lowest of each rule's sources; 0 where a source is missing, and
        those joints NaN)."""
        p = np.asarray(points, dtype=np.float64)
        n = len(self.joints)
        if p.ndim < 2 or p.shape[-2:] != (n, 3):
            raise ValueError(f"{self.format} points must have shape (..., {n}, 3), got {p.shape}")
        c = np.ones(p.shape[:-1]) if confidence is None else np.asarray(confidence, dtype=np.float64)
        if c.shape != p.shape[:-1]:
            raise ValueError(f"confidence must have shape {p.shape[:-1]}, got {c.shape}")
        ok = np.isfinite(p).all(-1) & (c >= self.min_confidence)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is raised below
            world = p @ self._affine[:3, :3].T + self._affine[:3, 3]
            clean = np.where(ok[..., None], world, 0.0)
            out = np.einsum("js,...sk->...jk", self._weights, clean)
        # A model joint is as sure as its least sure source; missing if any source is.
        conf = np.where(ok, c, 0.0)
        joint_conf = np.where(self._needs, conf[..., None, :], np.inf).min(-1)
        missing = ~(np.where(self._needs, ok[..., None, :], True).all(-1))
        out[missing] = np.nan
        joint_conf[missing] = 0.0
        if not np.isfinite(out[~missing]).all():
            raise ValueError(f"{self.format} points overflow after the units and frame transform")
        return out, joint_conf
