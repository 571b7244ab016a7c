"""Errors of a prediction against the truth, and the two simple baselines every model must beat.

All arrays are world-frame joints (..., T, 17, 3) in metres. Pose errors use the hip-relative
pose: the paper's number is the L2 norm of the whole 48-value error vector (about 4x a per-joint
mean error); `pose_mpjpe` is the per-joint mean. The facing error (`facing_error`) is in degrees:
the angle between the predicted and the true hip-line heading (`facing`), the heading the
follow-ahead goal is placed along.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .skeleton import LHIP, N_IN, N_OUT, RATE, RHIP, frame_ahead

HORIZONS_S = (0.5, 1.0, 1.5, 2.0)
FRAME_RATE = RATE  # Hz (stpotr.skeleton)
# The follow-ahead regime: windows whose observed hip moved at least this fast (ground plane, over
# the last WALKING_FRAMES observed frames: one slice whatever history a model sees).
WALKING_SPEED = 0.5  # m/s
WALKING_FRAMES = N_IN
# Turning windows: the true facing leaves the last observed one by more than this at some predicted
# frame. The maximum over the horizon, not the net change from first to last: a turn and back
# within 2 s is just as hard to predict, and the goal follows each predicted frame's heading.
TURNING_DEG = 30.0


def facing(joints: np.ndarray) -> np.ndarray:
    """The hip-line heading (rad, counter-clockwise from +x) of each frame (..., 17, 3): the
    right-hip -> left-hip line on the ground plane turned -90 degrees (a person facing +x has the
    left hip at +y). `stpotr.follow.heading`'s first cue; it falls back to the hip's velocity only
    where the hips are under 5 cm apart on the ground, which a standing or walking body's are not."""
    across = joints[..., LHIP, :2] - joints[..., RHIP, :2]
    return np.asarray(np.arctan2(-across[..., 0], across[..., 1]))


def angle_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| in degrees, wrapped to [0, 180], for headings in radians."""
    d = np.remainder(np.asarray(a) - np.asarray(b) + np.pi, 2 * np.pi) - np.pi
    return np.asarray(np.degrees(np.abs(d)))


def facing_error(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Per frame (..., T): the angle (degrees, [0, 180]) between predicted and true facing."""
    return angle_error(facing(pred), facing(true))


def hold_facing_error(history: np.ndarray, future: np.ndarray) -> np.ndarray:
    """Per frame (..., T): the facing error of holding the last observed facing. Zero velocity's
    facing error exactly (it holds the whole frame); a reference any turn-aware method must beat."""
    return angle_error(facing(history[..., -1:, :, :]), facing(future))


def turning(history: np.ndarray, future: np.ndarray, degrees: float = TURNING_DEG) -> np.ndarray:
    """(B,) mask of the windows whose true facing leaves the last observed facing by more than
    `degrees` at some frame of the future (B, T, 17, 3)."""
    return np.asarray(hold_facing_error(history, future).max(axis=-1) > degrees)


def walking(history: np.ndarray, rate: float = FRAME_RATE, speed: float = WALKING_SPEED) -> np.ndarray:
    """(B,) mask of the walking windows of histories (B, M, 17, 3), judged on their last
    WALKING_FRAMES frames (all of them if fewer)."""
    hip = history[:, -WALKING_FRAMES:, 0, :2]
    seconds = (hip.shape[1] - 1) / rate
    return np.asarray(np.linalg.norm(hip[:, -1] - hip[:, 0], axis=-1) / seconds >= speed)


def zero_velocity(history: np.ndarray, n_out: int = N_OUT) -> np.ndarray:
    """The last observed frame, held still."""
    last = history[..., -1:, :, :]
    return np.repeat(last, n_out, axis=-3)


def constant_velocity(history: np.ndarray, n_out: int = N_OUT) -> np.ndarray:
    """Every joint keeps the velocity between the last two observed frames."""
    last = history[..., -1:, :, :]
    vel = last - history[..., -2:-1, :, :]
    steps = np.arange(1, n_out + 1, dtype=np.float64).reshape(-1, 1, 1)
    return last + steps * vel


def slope(history: np.ndarray, frames: int) -> np.ndarray:
    """Least-squares velocity per frame over the last `frames` observed frames: (..., M, J, 3) ->
    (..., J, 3)."""
    tail = history[..., -frames:, :, :]
    tau = np.arange(frames, dtype=np.float64) - (frames - 1) / 2.0
    centred = tail - tail.mean(axis=-3, keepdims=True)
    return np.asarray((tau[:, None, None] * centred).sum(axis=-3) / float((tau * tau).sum()))


def fitted_velocity(history: np.ndarray, n_out: int = N_OUT) -> np.ndarray:
    """Every joint moves on from its last observed position at its velocity fitted by least
    squares over all observed frames."""
    vel = slope(history, history.shape[-3])[..., None, :, :]
    steps = np.arange(1, n_out + 1, dtype=np.float64).reshape(-1, 1, 1)
    return np.asarray(history[..., -1:, :, :] + steps * vel)


def damped_velocity(
    history: np.ndarray,
    n_out: int,
    pose_decay: float,
    traj_decay: float,
    frames: int,
    traj_frames: int | None = None,
) -> np.ndarray:
    """The hip moves on at its ground-plane velocity and the hip-relative pose at its own, each a
    least-squares slope over the last `frames` (hip: `traj_frames`, default the same) frames,
    damped per frame: output frame k travels sum of decay^i, i = 1..k, frames of velocity. The
    model frame's prior (`python/stpotr/train/frame.py`), and a baseline whose decays are fitted on training
    data (`training/baselines.fit_damped`)."""

    def gain(decay: float) -> np.ndarray:
        return np.cumsum(decay ** np.arange(1, n_out + 1, dtype=np.float64)).reshape(-1, 1, 1)

    v = slope(history, frames)[..., None, :, :]
    hip_v = slope(history[..., :1, :], traj_frames or frames)[..., None, :, :].copy()
    hip_v[..., 2] = 0.0
    pose_v = v - v[..., :1, :]
    last = history[..., -1:, :, :]
    hip = last[..., :1, :] + gain(traj_decay) * hip_v
    pose = (last - last[..., :1, :]) + gain(pose_decay) * pose_v
    return np.asarray(hip + pose)


DAMPED = "damped velocity (fitted)"
BLEND = "velocity blend (fitted)"
BLEND_TERMS = ("pose_last", "pose_fit", "hip_last", "hip_fit")
# An optional fifth term: the vertical part of the hip's last-interval velocity (the others move
# the hip on the ground plane only).
BLEND_VERTICAL = "hip_vertical"


def velocity_blend(history: np.ndarray, n_out: int, **gains: Any) -> np.ndarray:
    """The last observed frame moved on by per-output-frame weighted velocities (`BLEND_TERMS`,
    each (n_out,) frames of velocity): the hip-relative pose's and the hip's (ground plane), each
    over the last observed interval (`*_last`, constant velocity's) and by least squares over all
    observed frames (`*_fit`), and optionally (`hip_vertical`) the hip's vertical velocity over the
    last interval. Zero, constant and fitted velocity are special cases; the weights, fitted on
    validation data like the model's own gains (`python/stpotr/train/calibrate.py`), make it the strongest
    linear extrapolation of the history."""
    names = tuple(BLEND_TERMS) + ((BLEND_VERTICAL,) if BLEND_VERTICAL in gains else ())
    if set(gains) != set(names):
        raise ValueError(
            f"velocity_blend needs the gains {BLEND_TERMS} (and optionally {BLEND_VERTICAL!r}), "
            f"got {sorted(gains)}"
        )
    out = np.repeat(history[..., -1:, :, :], n_out, axis=-3)
    velocity = {"last": slope(history, 2), "fit": slope(history, history.shape[-3])}
    for name in names:
        g = np.asarray(gains[name], dtype=np.float64)
        if g.shape != (n_out,):
            raise ValueError(f"gains {name!r} must have {n_out} values, got shape {g.shape}")
        v = velocity["last" if name == BLEND_VERTICAL else name.split("_")[1]][..., None, :, :]
        if name.startswith("hip"):
            step = np.repeat(v[..., :1, :], v.shape[-2], axis=-2)  # every joint moves with the hip
            if name == BLEND_VERTICAL:
                step[..., :2] = 0.0
            else:
                step[..., 2] = 0.0
        else:
            step = v - v[..., :1, :]
        out = out + g.reshape(-1, 1, 1) * step
    return np.asarray(out)


def baselines(
    history: np.ndarray,
    n_out: int = N_OUT,
    damped: dict[str, Any] | None = None,
    blend: dict[str, Any] | None = None,
) -> dict[str, np.ndarray]:
    """The simple predictors every table holds: zero, constant (last interval) and fitted velocity,
    and, given their fitted parameters, the damped velocity (`damped_velocity`'s keywords) and
    the velocity blend (`velocity_blend`'s gains)."""
    out = {
        "zero velocity": zero_velocity(history, n_out),
        "constant velocity": constant_velocity(history, n_out),
        "fitted velocity": fitted_velocity(history, n_out),
    }
    if damped:
        out[DAMPED] = damped_velocity(history, n_out, **damped)
    if blend:
        out[BLEND] = velocity_blend(history, n_out, **blend)
    return out


BASELINE_SOURCES = {
    "zero velocity": "the last observed frame held",
    "constant velocity": "every joint keeps the velocity of the last observed interval",
    "fitted velocity": "every joint keeps its least-squares velocity over all observed frames",
    DAMPED: "hip and pose velocities damped per frame, decays and fit lengths fitted on the training data",
    BLEND: "per output frame, weighted last-interval and least-squares velocities of hip and pose,"
    " the weights fitted on validation data like the model's gains",
}


def slices(history: np.ndarray, future: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The window masks every table reports: all windows, the walking ones (`walking`) and, given
    the true future, the turning ones (`turning`)."""
    out = {"all": np.ones(len(history), dtype=bool), "walking": walking(history)}
    if future is not None:
        out["turning"] = turning(history, future)
    return out


def frame_errors(pred: np.ndarray, true: np.ndarray) -> dict[str, np.ndarray]:
    """Per-frame errors (..., T): trajectory (3D hip), pose (48-norm), pose_mpjpe (per-joint mean),
    metres; facing (`facing_error`), degrees."""
    traj = np.linalg.norm(pred[..., 0, :] - true[..., 0, :], axis=-1)
    dp = (pred[..., 1:, :] - pred[..., :1, :]) - (true[..., 1:, :] - true[..., :1, :])
    pose = np.linalg.norm(dp.reshape(*dp.shape[:-2], -1), axis=-1)
    mpjpe = np.linalg.norm(dp, axis=-1).mean(axis=-1)
    return {"trajectory": traj, "pose": pose, "pose_mpjpe": mpjpe, "facing": facing_error(pred, true)}


def mean_per_frame(pred: np.ndarray, true: np.ndarray) -> dict[str, np.ndarray]:
    """Each quantity's error per predicted frame, averaged over windows: (T,) arrays."""
    return {k: e.reshape(-1, e.shape[-1]).mean(axis=0) for k, e in frame_errors(pred, true).items()}


def _summary(per_frame: dict[str, np.ndarray]) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, err in per_frame.items():
        if name == "facing":  # an angle: no displacement, and the last frame is the 2 s one
            out["facing_mean"] = float(err.mean())
        else:
            out[f"{name}_ade"] = float(err.mean())
            out[f"{name}_fde"] = float(err[-1])
        for h in HORIZONS_S:
            k = frame_ahead(h)
            if k < err.shape[0]:
                out[f"{name}_at_{h:g}s"] = float(err[k])
    return out


def summarise(pred: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """ADE, FDE and the error at each horizon, averaged over windows, for each quantity (facing:
    its mean and the error at each horizon)."""
    return _summary(mean_per_frame(pred, true))


def score(
    predictions: dict[str, np.ndarray], truth: np.ndarray, keep: np.ndarray | None = None
) -> dict[str, dict[str, Any]]:
    """Each method's `summarise` and its mean error per predicted frame, over the windows `keep`
    selects (all without it): the one evaluator of `stpotr eval` and the accuracy harness."""
    if keep is not None:
        truth = truth[keep]
    out: dict[str, dict[str, Any]] = {}
    for name, pred in predictions.items():
        per_frame = mean_per_frame(pred if keep is None else pred[keep], truth)
        lists = {k: v.tolist() for k, v in per_frame.items()}
        out[name] = {"summary": _summary(per_frame), "per_frame": lists}
    return out


HOLD = "hold heading"
HOLD_SOURCE = (
    "a facing-only reference: the last observed facing held over the horizon (zero velocity's"
    " facing, which holds the whole frame; constant velocity turns the hip line as each hip keeps"
    " its own velocity)"
)


def hold_heading(history: np.ndarray, truth: np.ndarray, keep: np.ndarray | None = None) -> dict[str, Any]:
    """`score`'s entry for holding the last observed facing (`hold_facing_error`), facing keys only."""
    if keep is not None:
        history, truth = history[keep], truth[keep]
    err = hold_facing_error(history, truth)
    per_frame = {"facing": err.reshape(-1, err.shape[-1]).mean(axis=0)}
    return {"summary": _summary(per_frame), "per_frame": {"facing": per_frame["facing"].tolist()}}


def spread_scores(
    pred: np.ndarray,
    true: np.ndarray,
    spread: dict[str, np.ndarray],
    radius: dict[str, np.ndarray],
    levels: Sequence[float] = (0.5, 0.9, 0.95),
) -> dict[str, Any]:
    """How well a predicted spread (`Prediction.hip_cov`, `joint_spread`, `facing_spread`)
    covers the truth. `radius[region]` (N, L): the radius of each calibrated level of `levels`
    (`Predictor.spread_radius`), in units of the spread. Returns per region (`hip`, `joints`,
    `facing`) the fraction inside each level's region, overall (L,) and per frame (L, N), and for
    the hip the mean Gaussian negative log-likelihood (nats) and the mean area of the region of
    `levels[1]` (m^2), per frame (N,)."""
    r = (true - pred)[..., 0, :2]
    cov = spread["hip_cov"]
    det = np.linalg.det(cov)
    hip = np.sqrt(np.einsum("...i,...ij,...j->...", r, np.linalg.inv(cov), r))
    units = {
        "hip": hip[..., None],
        "joints": np.linalg.norm(true - pred, axis=-1) / spread["joint_spread"],
        "facing": (np.radians(facing_error(pred, true)) / spread["facing_spread"])[..., None],
    }
    out: dict[str, Any] = {}
    for region, e in units.items():
        inside = e[None] <= radius[region].T[:, None, :, None]  # (L, B, N, J)
        out[region] = {"all": inside.mean(axis=(1, 2, 3)), "per_frame": inside.mean(axis=(1, 3))}
    out["nll"] = (np.log(2 * np.pi) + 0.5 * np.log(det) + 0.5 * hip**2).mean(axis=0)
    out["area"] = (np.pi * radius["hip"][:, 1] ** 2 * np.sqrt(det)).mean(axis=0)
    return out
