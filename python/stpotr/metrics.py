"""Errors of a prediction against the truth, and the two simple baselines every model must beat.

All arrays are world-frame joints (..., T, 17, 3) in metres. Pose errors use the hip-relative
pose: the paper's number is the L2 norm of the whole 48-value error vector (about 4x a per-joint
mean error, SPEC section 3); `pose_mpjpe` is the per-joint mean.
"""

from __future__ import annotations

import numpy as np

HORIZONS_S = (0.5, 1.0, 1.5, 2.0)
FRAME_RATE = 10.0


def zero_velocity(history: np.ndarray, n_out: int = 20) -> np.ndarray:
    """The last observed frame, held still."""
    last = history[..., -1:, :, :]
    return np.repeat(last, n_out, axis=-3)


def constant_velocity(history: np.ndarray, n_out: int = 20) -> np.ndarray:
    """Every joint keeps the velocity between the last two observed frames."""
    last = history[..., -1:, :, :]
    vel = last - history[..., -2:-1, :, :]
    steps = np.arange(1, n_out + 1, dtype=np.float64).reshape(-1, 1, 1)
    return last + steps * vel


def frame_errors(pred: np.ndarray, true: np.ndarray) -> dict[str, np.ndarray]:
    """Per-frame errors (..., T): trajectory (3D hip), pose (48-norm), pose_mpjpe (per-joint mean)."""
    traj = np.linalg.norm(pred[..., 0, :] - true[..., 0, :], axis=-1)
    dp = (pred[..., 1:, :] - pred[..., :1, :]) - (true[..., 1:, :] - true[..., :1, :])
    pose = np.linalg.norm(dp.reshape(*dp.shape[:-2], -1), axis=-1)
    mpjpe = np.linalg.norm(dp, axis=-1).mean(axis=-1)
    return {"trajectory": traj, "pose": pose, "pose_mpjpe": mpjpe}


def summarise(pred: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """ADE, FDE and the error at each horizon, averaged over windows, for each quantity."""
    out: dict[str, float] = {}
    for name, err in frame_errors(pred, true).items():
        per_frame = err.reshape(-1, err.shape[-1]).mean(axis=0)
        out[f"{name}_ade"] = float(per_frame.mean())
        out[f"{name}_fde"] = float(per_frame[-1])
        for h in HORIZONS_S:
            k = round(h * FRAME_RATE) - 1
            if k < per_frame.shape[0]:
                out[f"{name}_at_{h:g}s"] = float(per_frame[k])
    return out
