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

The network predicts a residual over a prior (`priors`): the pose over the last observed pose,
the hip over the last hip moved on by its ground-plane velocity, a least-squares slope over the
last `prior_frames` observed frames, damped per frame by `traj_prior_decay` (0: held still, the
paper's parameterisation; 1: constant velocity). With `residual_ramp` R > 0 the network's
residual (its output minus the last observed frame, in metres) is scaled by min(1, (k + 1) / R)
at output frame k: the prediction starts where the person is and the network's noise cannot move
its first frames. Prior and ramp apply after de-normalising; for the pose (the hip: the same with
its last position 0):

    pred_k = last + ramp_k (denormalise(output_k) - last) + prior_k

That is what training learns against. At inference every model's output is one formula, the
gains': one weight per output frame and term (`Gains`, fitted after training by
python/stpotr/train/calibrate.py; without fitted gains, `recipe_gains`, the ramp and the prior's as gains),
with the hip's velocity over the last observed interval (constant velocity's) as a third term:

    pose_k = last + pose_residual_k (denormalise(output_k) - last) + pose_prior_k v_pose
    hip_k = hip_residual_k denormalise(output_k) + hip_prior_k v_hip + hip_last_k v_last
            [+ hip_vertical_k v_vertical] [+ hip_history_k v_history]

Both velocities of the hip lie on the ground plane; the optional `hip_vertical` row weighs the
vertical part of the last interval's velocity, which constant velocity carries and which does
extrapolate for the first frames. The optional `hip_history` row weighs the hip's ground velocity
fitted by least squares over every frame a prediction reads: `history` frames (a config field;
unset: n_in), of which the network and every other term see the last `n_in` only. Over a second
or two of walking the fit averages the gait's sway away.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from stpotr.skeleton import LHIP, RHIP

STD_FLOOR = 1e-3  # metres: a dimension that never moves must not blow up the normalisation
# The pose's least-squares velocity (the gains' `pose_prior` term) is fitted over this many last
# observed frames.
POSE_PRIOR_FRAMES = 2


@dataclass(frozen=True)
class Stats:
    pose_mean: np.ndarray  # (48,)
    pose_std: np.ndarray
    traj_mean: np.ndarray  # (3,)
    traj_std: np.ndarray

    def to_dict(self) -> dict[str, list[float]]:
        keys = ["pose_mean", "pose_std", "traj_mean", "traj_std"]
        return {k: [float(x) for x in getattr(self, k)] for k in keys}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Stats:
        keys = ("pose_mean", "pose_std", "traj_mean", "traj_std")
        return cls(**{k: np.asarray(d[k], dtype=np.float64) for k in keys})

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


# One value per output frame: any sequence of floats in, a tuple of floats once made.
Row = tuple[float, ...] | Sequence[float] | np.ndarray


@dataclass(frozen=True)
class Gains:
    """Per output frame, the weight of each term of the prediction (the module's docstring),
    fitted on validation data after training (python/stpotr/train/calibrate.py); inference only."""

    pose_residual: Row
    pose_prior: Row
    hip_residual: Row
    hip_prior: Row
    hip_last: Row
    # Optional (None: not weighed, and left out of files): the hip's vertical velocity over the
    # last observed interval, which the other hip terms leave out.
    hip_vertical: Row | None = None
    # Optional: the hip's ground velocity fitted over every frame the prediction reads (`history`).
    hip_history: Row | None = None

    def __post_init__(self) -> None:
        for name in self.rows():
            values = tuple(float(v) for v in getattr(self, name))
            if not all(np.isfinite(values)):
                raise ValueError(f"gains.{name} must be finite")
            object.__setattr__(self, name, values)
        if len({len(getattr(self, n)) for n in self.rows()}) != 1:
            raise ValueError("every gains row needs one value per output frame")

    def rows(self) -> list[str]:
        """The names of the rows this file weighs (an unset optional row is not one)."""
        return [n for n in self.__dataclass_fields__ if getattr(self, n) is not None]

    def as_dict(self) -> dict[str, list[float]]:
        """The rows as stored in a file's config (unset optional rows left out)."""
        return {n: list(getattr(self, n)) for n in self.rows()}

    def __len__(self) -> int:
        return len(self.pose_residual)

    @classmethod
    def coerce(cls, value: Gains | dict[str, Any] | None) -> Gains | None:
        """A config field's value as read back from JSON (a dict) or given (a Gains or None)."""
        return cls(**value) if isinstance(value, dict) else value

    def column(self, name: str) -> np.ndarray:
        """One row as (1, N, 1), to broadcast over (B, N, D)."""
        return np.asarray(getattr(self, name))[None, :, None]


@dataclass(frozen=True)
class FrameConfig:
    """The model-frame fields of a model's config (STPOTR's or a baseline's), and their defaults
    (the paper's), which both configs take from here."""

    canonical_frame: bool = True  # translate to the last observed hip, rotate the heading to +x
    traj_prior_decay: float = 0.0  # hip: residual over its damped ground velocity (0: held still)
    prior_frames: int = 2  # the hip's velocity: a least-squares slope over this many last frames
    residual_ramp: int = 0  # the network's residual grows to full over this many output frames
    gains: Gains | None = None  # inference only: per-frame gains in place of the ramp and prior
    # Frames a prediction reads (None: n_in); the network sees the last n_in of them, the gains'
    # `hip_history` row all (inference only).
    history: int | None = None
    n_in: int | None = None  # the network's frames (the model configs set it; None: all given)

    @classmethod
    def of(cls, cfg: object) -> FrameConfig:
        return cls(**{k: getattr(cfg, k) for k in cls.__dataclass_fields__ if hasattr(cfg, k)})


def prior_gain(decay: float, n_out: int) -> np.ndarray:
    """(n_out,): frames of velocity travelled by output frame k: sum of decay^i for i = 1..k."""
    gain = np.zeros(n_out)
    acc, power = 0.0, 1.0
    for k in range(n_out):
        power *= decay
        acc += power
        gain[k] = acc
    return gain


def slope(x: np.ndarray, frames: int) -> np.ndarray:
    """Least-squares velocity per frame over the last `frames` frames of (B, M, D) -> (B, D)."""
    tail = x[:, -frames:]
    tau = np.arange(frames, dtype=np.float64) - (frames - 1) / 2.0
    centred = tail - tail.mean(axis=1, keepdims=True)
    return (tau[None, :, None] * centred).sum(axis=1) / float((tau * tau).sum())


def prior(traj: np.ndarray, fc: FrameConfig, n_out: int) -> np.ndarray:
    """What the prior adds to the held last hip (B, N, 3), model frame, from the network's frames."""
    dt = np.zeros((len(traj), n_out, 3))
    if fc.traj_prior_decay > 0:
        v = slope(traj, fc.prior_frames)
        v[:, 2] = 0.0  # the ground plane only: a gait's vertical bob does not extrapolate
        dt = v[:, None, :] * prior_gain(fc.traj_prior_decay, n_out)[:, None]
    return dt


@dataclass
class Prepared:
    """One batch's per-sample frame: what `finish` needs to take a prediction back to the world."""

    origin: np.ndarray  # (B, 3)
    cs: np.ndarray  # (B, 2)
    prior_traj: np.ndarray  # (B, N, 3): the training targets' hip prior
    last_pose: np.ndarray  # (B, 1, 48): the last observed pose, model frame (the hip's is 0)
    ramp: np.ndarray | None  # (N,) the residual's scale per output frame; None: 1 everywhere
    gains: Gains  # the output's terms: the config's fitted gains, else `recipe_gains`
    fitted: bool  # whether `gains` were fitted (inference only: no training targets)
    # v_pose, v_hip, v_last (ground plane), v_vertical (the last interval's vertical part) and
    # v_history (ground plane, over every frame read): the velocities the gains weigh
    velocities: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def recipe_gains(fc: FrameConfig, n_out: int) -> Gains:
    """The training recipe's output as gains: the residual scaled by the ramp, the hip's prior
    velocity damped by `traj_prior_decay`; no other term."""
    r = ramp(fc.residual_ramp, n_out)
    r = np.ones(n_out) if r is None else r
    zero = np.zeros(n_out)
    hip_prior = prior_gain(fc.traj_prior_decay, n_out) if fc.traj_prior_decay > 0 else zero
    return Gains(r, zero, r, hip_prior, zero)


def ramp(frames: int, n_out: int) -> np.ndarray | None:
    """min(1, (k + 1) / frames) for output frames k; None when off (frames = 0)."""
    if frames <= 0:
        return None
    return np.minimum(1.0, (np.arange(n_out) + 1.0) / frames)


def frames_read(cfg: object) -> int:
    """The frames a prediction of a model with config `cfg` reads: its `history`, else its n_in."""
    return int(getattr(cfg, "history", None) or cfg.n_in)  # type: ignore[attr-defined]


def observed(history: np.ndarray, frames: int) -> np.ndarray:
    """The last `frames` frames of histories (B, M, 17, 3): what a model reading that many
    (`frames_read`) sees of windows cut longer (`dataset.Options.history`), so models of different
    n_in share windows."""
    if history.shape[1] < frames:
        raise ValueError(f"histories have {history.shape[1]} frames, the model needs {frames}")
    return history[:, history.shape[1] - frames :]


def prepare(
    history: np.ndarray, fc: FrameConfig, stats: Stats, n_out: int
) -> tuple[Prepared, np.ndarray, np.ndarray]:
    """World history (B, M, 17, 3) -> its frame and the normalised model input (pose, traj): the
    last `fc.n_in` frames (all M if unset) make the frame and the network's input; `hip_history`
    reads all M."""
    seen = history if fc.n_in is None else observed(history, fc.n_in)
    origin, cs = transform(seen, fc.canonical_frame)
    pose, traj = to_model(seen, origin, cs)
    # Every frame's hip (the last n_in of them are `traj`'s, to the bit): the `hip_history` row
    # fits its velocity over all of them.
    hips = to_model(history[:, :, :1], origin, cs)[1]
    gains = fc.gains if fc.gains is not None else recipe_gains(fc, n_out)
    if len(gains) != n_out:
        raise ValueError(f"gains have {len(gains)} frames, the model predicts {n_out}")
    v_hip, v_last = slope(traj, fc.prior_frames), slope(traj, 2)
    v_vertical = np.zeros_like(v_last)
    v_vertical[:, 2] = v_last[:, 2]
    for v in (v_hip, v_last):
        v[:, 2] = 0.0  # the ground plane only, as the prior's
    v_history = slope(hips, history.shape[1])
    v_history[:, 2] = 0.0
    prep = Prepared(
        origin,
        cs,
        prior(traj, fc, n_out),
        pose[:, -1:].copy(),
        ramp(fc.residual_ramp, n_out),
        gains,
        fc.gains is not None,
        (slope(pose, POSE_PRIOR_FRAMES), v_hip, v_last, v_vertical, v_history),
    )
    return prep, *normalise(pose, traj, stats)


def targets(future: np.ndarray, prep: Prepared, stats: Stats) -> tuple[np.ndarray, np.ndarray]:
    """World future (B, N, 17, 3) -> the normalised targets of the network (training)."""
    if prep.fitted:
        raise ValueError("gains are fitted after training: train without them")
    pose, traj = to_model(future, prep.origin, prep.cs)
    traj = traj - prep.prior_traj
    if prep.ramp is not None:  # the inverse of the recipe's ramp
        r = prep.ramp[None, :, None]
        pose = prep.last_pose + (pose - prep.last_pose) / r
        traj = traj / r
    return normalise(pose, traj, stats)


def finish(pose: np.ndarray, traj: np.ndarray, prep: Prepared, stats: Stats) -> np.ndarray:
    """Normalised network output (B, N, 48), (B, N, 3) -> world joints (B, N, 17, 3)."""
    p, t = denormalise(pose, traj, stats)
    g, (v_pose, v_hip, v_last, v_vertical, v_history) = prep.gains, prep.velocities
    p = prep.last_pose + g.column("pose_residual") * (p - prep.last_pose)
    p = p + g.column("pose_prior") * v_pose[:, None]
    t = g.column("hip_residual") * t + g.column("hip_prior") * v_hip[:, None]
    t = t + g.column("hip_last") * v_last[:, None]
    if g.hip_vertical is not None:
        t = t + g.column("hip_vertical") * v_vertical[:, None]
    if g.hip_history is not None:
        t = t + g.column("hip_history") * v_history[:, None]
    return to_world(p, t, prep.origin, prep.cs)


def normalise(pose: np.ndarray, traj: np.ndarray, stats: Stats) -> tuple[np.ndarray, np.ndarray]:
    return (pose - stats.pose_mean) / stats.pose_std, (traj - stats.traj_mean) / stats.traj_std


def denormalise(pose: np.ndarray, traj: np.ndarray, stats: Stats) -> tuple[np.ndarray, np.ndarray]:
    return pose * stats.pose_std + stats.pose_mean, traj * stats.traj_std + stats.traj_mean


def compute_stats(x: np.ndarray, y: np.ndarray, fc: FrameConfig | bool) -> Stats:
    """Statistics of the model-frame windows (observed and future frames) of the training split."""
    fc = fc if isinstance(fc, FrameConfig) else FrameConfig(canonical_frame=fc)
    x = x if fc.n_in is None else observed(x, fc.n_in)  # the network's frames, as `prepare`'s
    origin, cs = transform(x, fc.canonical_frame)
    pose, traj = to_model(np.concatenate([x, y], axis=1), origin, cs)
    pose, traj = pose.reshape(-1, pose.shape[-1]), traj.reshape(-1, 3)
    return Stats(
        pose.mean(0),
        np.maximum(pose.std(0), STD_FLOOR),
        traj.mean(0),
        np.maximum(traj.std(0), STD_FLOOR),
    )
