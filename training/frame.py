"""World frame <-> normalised model frame: the reference implementation (numpy, float64).

Inference runs the same steps in Rust (`src/frame.rs`); the parity tests compare the two, so this
file is the specification. Steps, for a history of M frames and any number of frames to convert:

1. origin = the last observed hip (3D); the hip becomes an offset from it.
2. With the canonical frame on, rotate about z so the observed heading faces +x. The heading is
   the sum over the observed frames of (left hip - right hip) on the ground plane, turned -90
   degrees; cos/sin come from normalising that vector (no trigonometry, so Rust and numpy agree to
   the last bit). If it is shorter than 1e-9 m the rotation is the identity.
3. trajectory = hip (3 values); pose = the 16 other joints minus the hip of the same frame (48).
4. z-score each with the training-split statistics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RHIP, LHIP = 1, 4
STD_FLOOR = 1e-3  # metres: a dimension that never moves must not blow up the normalisation


@dataclass(frozen=True)
class Stats:
    pose_mean: np.ndarray  # (48,)
    pose_std: np.ndarray
    traj_mean: np.ndarray  # (3,)
    traj_std: np.ndarray

    def to_dict(self) -> dict[str, list[float]]:
        return {
            k: [float(x) for x in getattr(self, k)]
            for k in ("pose_mean", "pose_std", "traj_mean", "traj_std")
        }

    @classmethod
    def from_dict(cls, d: dict[str, list[float]]) -> Stats:
        return cls(
            **{
                k: np.asarray(d[k], dtype=np.float64)
                for k in ("pose_mean", "pose_std", "traj_mean", "traj_std")
            }
        )

    @classmethod
    def identity(cls) -> Stats:
        return cls(np.zeros(48), np.ones(48), np.zeros(3), np.ones(3))


def transform(history: np.ndarray, canonical: bool) -> tuple[np.ndarray, np.ndarray]:
    """(B, M, 17, 3) -> origin (B, 3) and (cos, sin) of the heading (B, 2)."""
    origin = history[:, -1, 0, :].copy()
    cs = np.zeros((history.shape[0], 2))
    cs[:, 0] = 1.0
    if canonical:
        r = (history[:, :, LHIP, :2] - history[:, :, RHIP, :2]).sum(axis=1)
        fx, fy = r[:, 1], -r[:, 0]
        norm = np.sqrt(fx * fx + fy * fy)
        ok = norm >= 1e-9
        cs[ok, 0] = fx[ok] / norm[ok]
        cs[ok, 1] = fy[ok] / norm[ok]
    return origin, cs


def to_model(joints: np.ndarray, origin: np.ndarray, cs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World joints (B, T, 17, 3) -> un-normalised model-frame (pose (B, T, 48), traj (B, T, 3))."""
    p = joints - origin[:, None, None, :]
    c, s = cs[:, 0, None, None], cs[:, 1, None, None]
    x, y = p[..., 0], p[..., 1]
    q = np.stack([c * x + s * y, -s * x + c * y, p[..., 2]], axis=-1)
    traj = q[:, :, 0, :]
    pose = (q[:, :, 1:, :] - q[:, :, :1, :]).reshape(*q.shape[:2], -1)
    return pose, traj


def to_world(pose: np.ndarray, traj: np.ndarray, origin: np.ndarray, cs: np.ndarray) -> np.ndarray:
    """Un-normalised model-frame pose (B, N, 48) and traj (B, N, 3) -> world joints (B, N, 17, 3)."""
    b, n = traj.shape[:2]
    q = np.concatenate([traj[:, :, None, :], pose.reshape(b, n, -1, 3) + traj[:, :, None, :]], axis=2)
    c, s = cs[:, 0, None, None], cs[:, 1, None, None]
    x, y = q[..., 0], q[..., 1]
    w = np.stack([c * x - s * y, s * x + c * y, q[..., 2]], axis=-1)
    return w + origin[:, None, None, :]


def normalise(pose: np.ndarray, traj: np.ndarray, stats: Stats) -> tuple[np.ndarray, np.ndarray]:
    return (pose - stats.pose_mean) / stats.pose_std, (traj - stats.traj_mean) / stats.traj_std


def denormalise(pose: np.ndarray, traj: np.ndarray, stats: Stats) -> tuple[np.ndarray, np.ndarray]:
    return pose * stats.pose_std + stats.pose_mean, traj * stats.traj_std + stats.traj_mean


def compute_stats(x: np.ndarray, y: np.ndarray, canonical: bool) -> Stats:
    """Statistics of the model-frame windows (observed and future frames) of the training split."""
    origin, cs = transform(x, canonical)
    pose, traj = to_model(np.concatenate([x, y], axis=1), origin, cs)
    pose, traj = pose.reshape(-1, pose.shape[-1]), traj.reshape(-1, 3)
    return Stats(
        pose.mean(0),
        np.maximum(pose.std(0), STD_FLOOR),
        traj.mean(0),
        np.maximum(traj.std(0), STD_FLOOR),
    )
