"""The canonical 17-joint skeleton (Human3.6M order) and the maps from each source skeleton to it.

Coordinates everywhere in this package: metres, right-handed, z up, floor at z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..skeleton import (  # noqa: F401  (re-exported: the skeleton's names live in stpotr.skeleton)
    DT,
    FOOT_JOINTS,
    HEAD,
    HIP,
    JOINT_NAMES,
    LHIP,
    MIRROR_PAIRS,
    N_IN,
    N_OUT,
    NUM_JOINTS,
    PARENTS,
    RATE,
    RHIP,
)


def _mirror_permutation() -> np.ndarray:
    perm = np.arange(NUM_JOINTS)
    for a, b in MIRROR_PAIRS:
        perm[a], perm[b] = b, a
    return perm


MIRROR_PERMUTATION: np.ndarray = _mirror_permutation()


def mirror(joints: np.ndarray) -> np.ndarray:
    """Mirror a pose array (..., 17, 3) in the x-z plane: swap left/right joints and negate y.

    A reflection needs both steps: negating y alone would leave a "left" hip on the right.
    """
    joints = np.asarray(joints)
    if joints.shape[-2:] != (NUM_JOINTS, 3):
        raise ValueError(f"mirror expects (..., {NUM_JOINTS}, 3), got {joints.shape}")
    out = joints[..., MIRROR_PERMUTATION, :].copy()
    out[..., 1] = -out[..., 1]
    return out


# Bones named by the joint they end at (the bone from PARENTS[j] to j).
BONE_GROUPS: dict[str, tuple[int, ...]] = {
    "all": tuple(range(1, 17)),
    "legs": (2, 3, 5, 6),  # thighs and shins
    "torso": (7, 8, 9, 10),  # hip to spine to thorax to neck to head
}


def scale_bones(joints: np.ndarray, scale: np.ndarray | float) -> np.ndarray:
    """Change body proportions: every bone vector (PARENTS[j] -> j) times `scale[..., j]`, rebuilt
    outward from the hip, which stays where it was.

    `scale` broadcasts against (..., 17) (joint 0 is ignored). Bone directions, and so the motion,
    are kept; only lengths change, as between people of another build or pose estimators that put
    joints elsewhere.
    """
    joints = np.asarray(joints, dtype=np.float64)
    if joints.shape[-2:] != (NUM_JOINTS, 3):
        raise ValueError(f"scale_bones expects (..., {NUM_JOINTS}, 3), got {joints.shape}")
    factors = np.broadcast_to(np.asarray(scale, dtype=np.float64), joints.shape[:-1])
    out = joints.copy()
    for j in range(1, NUM_JOINTS):  # PARENTS[j] < j: parents are placed first
        p = PARENTS[j]
        out[..., j, :] = out[..., p, :] + factors[..., j, None] * (joints[..., j, :] - joints[..., p, :])
    return out


def group_scale(group: str, factor: float) -> np.ndarray:
    """A (17,) `scale_bones` factor vector: `factor` on the bones of one of BONE_GROUPS, 1 elsewhere."""
    if group not in BONE_GROUPS:
        raise ValueError(f"unknown bone group {group!r} (one of {sorted(BONE_GROUPS)})")
    out = np.ones(NUM_JOINTS)
    out[list(BONE_GROUPS[group])] = factor
    return out


def y_up_to_z_up(points: np.ndarray) -> np.ndarray:
    """Rotate y-up coordinates to z-up: x' = x, y' = -z, z' = y (a rotation, never a reflection)."""
    p = np.asarray(points, dtype=np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def shift_to_floor(joints: np.ndarray, percentile: float = 1.0) -> np.ndarray:
    """Shift z so that the given percentile of the foot joints' heights is 0.

    Used for sources without a defined floor; a percentile rather than the minimum so that one
    glitched frame does not lift the whole take.
    """
    feet = joints[:, list(FOOT_JOINTS), 2]
    out = np.array(joints, dtype=np.float64, copy=True)
    out[..., 2] -= float(np.percentile(feet, percentile))
    return out


@dataclass(frozen=True)
class JointMap:
    """Which source joint gives each of the 17 canonical joints (by name, in canonical order)."""

    source: str
    names: tuple[str, ...]
    # canonical joint -> why a nearest joint stands in for it (documentation, shown in reports)
    nearest: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if len(self.names) != NUM_JOINTS:
            raise ValueError(f"{self.source}: joint map needs {NUM_JOINTS} names, got {len(self.names)}")

    def indices(self, source_names: list[str] | tuple[str, ...]) -> list[list[int]]:
        """Source indices per canonical joint ("A+B" averages A and B); ValueError naming any missing."""
        lookup = {n: i for i, n in enumerate(source_names)}
        parts = [entry.split("+") for entry in self.names]
        missing = [n for p in parts for n in p if n not in lookup]
        if missing:
            raise ValueError(
                f"{self.source} joint map: the skeleton lacks joint(s) {missing}; it has {list(source_names)}"
            )
        return [[lookup[n] for n in p] for p in parts]

    def extract(self, positions: np.ndarray, source_names: list[str] | tuple[str, ...]) -> np.ndarray:
        """The 17 canonical joints (T, 17, 3) from source positions (T, J, 3)."""
        positions = np.asarray(positions, dtype=np.float64)
        return np.stack([positions[:, idx].mean(axis=1) for idx in self.indices(source_names)], axis=1)


def _limb_names(
    hip: str = "Hips",
    up: str = "{s}UpLeg",
    knee: str = "{s}Leg",
    foot: str = "{s}Foot",
    spine: str = "Spine",
    thorax: str = "Spine2",
    neck: str = "Neck",
    head: str = "Head",
    arm: str = "{s}Arm",
    fore: str = "{s}ForeArm",
    hand: str = "{s}Hand",
) -> tuple[str, ...]:
    # Fills the canonical order from per-side name patterns ("{s}" = Left/Right or similar): the
    # right leg, the left leg, the spine to the head, the left arm, the right arm. The defaults
    # are LAFAN1's names, which most other sources share.
    def side(s: str, *patterns: str) -> tuple[str, ...]:
        return tuple(q.format(s=s) for q in patterns)

    legs = side("Right", up, knee, foot) + side("Left", up, knee, foot)
    arms = side("Left", arm, fore, hand) + side("Right", arm, fore, hand)
    return (hip, *legs, spine, thorax, neck, head, *arms)


# LAFAN1 (22 joints): every canonical joint exists by name, no stand-ins.
LAFAN1_MAP = JointMap(
    "lafan1",
    _limb_names(),
)

# CMU cgspeed (31 joints): Hips, LowerBack (at the hips), Spine, Spine1, Neck (at Spine1), Neck1, Head.
# Its Hips root sits 10 cm above the hip joints (LHipJoint -> LeftUpLeg goes 1.79 units down), unlike
# every other source here, so Hip is the midpoint of the two UpLegs (pelvis centre at hip-joint level).
# There is no Spine2: the topmost spine joint Spine1 (at shoulder height) stands in for Thorax.
CMU_MAP = JointMap(
    "cmu",
    _limb_names(hip="LeftUpLeg+RightUpLeg", thorax="Spine1", neck="Neck1"),
    nearest={
        "Hip": "midpoint of LeftUpLeg and RightUpLeg (the Hips root is 10 cm higher)",
        "Thorax": "Spine1 (no Spine2 in CMU)",
        "Neck": "Neck1 (CMU's Neck sits on Spine1 with a zero offset)",
    },
)

# Boxing_Toes (21 joints): Hips, Ab, Chest, Neck, Head; {Side}Hip/Knee/Ankle/Toes;
# {Side}Collar/Shoulder/Elbow/Wrist.
# Its Shoulder is the upper-arm joint (Collar is the clavicle), so it maps to LAFAN1's Arm.
BOXING_MAP = JointMap(
    "boxing",
    _limb_names(
        up="{s}Hip",
        knee="{s}Knee",
        foot="{s}Ankle",
        spine="Ab",
        thorax="Chest",
        arm="{s}Shoulder",
        fore="{s}Elbow",
        hand="{s}Wrist",
    ),
    nearest={"Spine": "Ab (8 cm above the hips)", "Thorax": "Chest (31 cm above the hips)"},
)

# DeepMimic humanoid: the names are the points deepmimic.py computes from the URDF. It has a single
# chest link and a single neck link and no head joint, so Thorax, Neck and Head are points fixed in
# those links (see deepmimic.py); Spine is the chest joint itself.
DEEPMIMIC_MAP = JointMap(
    "deepmimic",
    (
        "root",
        "right_hip",
        "right_knee",
        "right_ankle",
        "left_hip",
        "left_knee",
        "left_ankle",
        "chest",
        "thorax",
        "neck",
        "head",
        "left_shoulder",
        "left_elbow",
        "left_wrist",
        "right_shoulder",
        "right_elbow",
        "right_wrist",
    ),
    nearest={
        "Spine": "chest joint (base of the single chest link)",
        "Thorax": "midpoint of chest joint and neck joint, fixed in the chest link",
        "Neck": "neck joint (base of the single neck link)",
        "Head": "centre of the head sphere of the neck link",
    },
)

# Climbing takes (53 joints, MOCAP_DEMO_JOINTS of holosoma_retargeting): Hips, Spine, Spine1, Neck, Head,
# arms and legs by LAFAN1-style names. No Spine2: Spine1 (the upper spine) stands in for Thorax.
CLIMB_MAP = JointMap(
    "climb",
    _limb_names(thorax="Spine1"),
    nearest={"Thorax": "Spine1 (no Spine2 in this skeleton)"},
)
