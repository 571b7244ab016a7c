"""The training windows' augmentation (`python/stpotr/train/train.py` applies it to every batch): another
window's body carried along this one's hip path, random body proportions, the body turned away from
its path, and pose-estimator noise on the observed frames. Pure numpy, drawn from the caller's
generator, so a seeded run draws the same windows.
"""

from __future__ import annotations

import numpy as np

from stpotr.data import BONE_GROUPS, scale_bones
from stpotr.train import frame


def yawed(rel: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Hip-relative joints (..., 3) turned about the vertical axis by the angle of cosine `c` and
    sine `s` (broadcast over the joints)."""
    return np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1], rel[..., 2]], -1)


def swap_styles(
    x: np.ndarray, y: np.ndarray, rng: np.random.Generator, share: float
) -> tuple[np.ndarray, np.ndarray]:
    """For `share` of the windows, the body (hip-relative joints, past and future) of another
    window carried along this window's own hip path, turned to this window's heading: how fast a
    person goes must not be read from whose body it is."""
    pick = np.flatnonzero(rng.random(len(x)) < share)
    if len(pick) == 0:
        return x, y
    donor = rng.integers(0, len(x), len(pick))
    joints = np.concatenate([x, y], axis=1)
    _, cs = frame.transform(x, True)
    # rotation from the donor's heading to the window's: R(a - b) as cos/sin of the difference
    c = cs[pick, 0] * cs[donor, 0] + cs[pick, 1] * cs[donor, 1]
    s = cs[pick, 1] * cs[donor, 0] - cs[pick, 0] * cs[donor, 1]
    rel = joints[donor] - joints[donor][:, :, :1]
    c, s = c[:, None, None], s[:, None, None]
    out = joints.copy()
    out[pick] = yawed(rel, c, s) + joints[pick][:, :, :1]
    m = x.shape[1]
    return out[:, :m], out[:, m:]


def augment(
    x: np.ndarray,
    y: np.ndarray,
    rng: np.random.Generator,
    noise: float,
    bone_scale: float,
    turn: float = 0.0,
    swap: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Another window's body on this one's path (`swap`: the fraction of windows), random body
    proportions (one draw per window, past and future alike: the same person), the body turned
    away from its path (`turn`: the fraction of windows), and pose-estimator noise on the observed
    frames only (the future is the truth the robot wants)."""
    if swap > 0:
        x, y = swap_styles(x, y, rng, swap)
    if turn > 0:
        # People side-step, back up and walk crabwise; most of our recordings walk where they face.
        # Turning every frame's body about its own hip by one random yaw keeps the hip path and the
        # pose in the body's frame, and only changes which way the body faces along the path.
        joints = np.concatenate([x, y], axis=1)
        yaw = np.where(rng.random(len(x)) < turn, rng.uniform(-np.pi, np.pi, len(x)), 0.0)
        c, s = np.cos(yaw)[:, None, None], np.sin(yaw)[:, None, None]
        joints = yawed(joints - joints[:, :, :1], c, s) + joints[:, :, :1]
        x, y = joints[:, : x.shape[1]], joints[:, x.shape[1] :]
    if bone_scale > 0:
        b = len(x)
        scale = rng.uniform(1 - bone_scale, 1 + bone_scale, (b, 1, 1)) * np.ones((1, 1, 17))
        for group in ("legs", "torso"):  # and non-uniformly: long legs, short torso, ...
            scale[..., list(BONE_GROUPS[group])] *= rng.uniform(1 - bone_scale, 1 + bone_scale, (b, 1, 1))
        x, y = scale_bones(x, scale), scale_bones(y, scale)
    if noise > 0:
        x = x + rng.normal(0.0, noise, x.shape)
    return x, y
