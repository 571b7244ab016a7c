"""World frame <-> normalised model frame: the reference implementation (numpy, float64).

Inference runs the same steps in Rust (`src/frame.rs`); the parity tests compare the two, so this
file is the specification. Steps, for a history of M frames and any number of frames to convert:

1. origin = the last observed hip (3D); the hip becomes an offset from it.
2. With the canonical frame on, rotate about z so the observed heading faces +x. The heading is
   the sum over the observed frames of (left hip - right hip) on the ground plane, turned -90
   degrees; cos/sin come from normalising that vector (no trigonometry, so Rust and numpy agree to
   the last bit). If it is shorter than 1e-9 m the rotation is the identity.
3. trajectory = hip (3 values); pose = the 16 other joints minus the hip of the same frame (48).
4. With canonical bones on, every bone (PARENTS[j] -> j) is scaled by `bone_factors`: the
   training bodies' mean length over this person's, measured as the mean over the observed frames
   (clipped to [1/3, 3]; 1 for a bone shorter than 1e-6 m), rebuilt outward from the hip. The
   model sees every person with the same proportions; the prediction gets the person's back (the
   exact inverse).
5. z-score each with the training-split statistics.

The network predicts a residual over a prior (`priors`): the pose over the last observed pose
moved on by its velocity, the hip over the last hip moved on by its ground-plane velocity, each
velocity a least-squares slope over the last `pose_prior_frames` / `prior_frames` observed frames
(the pose's within the network's `n_in`, the hip's within every frame read, `history`),
damped per frame by `pose_prior_decay` / `traj_prior_decay` (0: held still, the paper's
parameterisation; 1: constant velocity). With `residual_ramp` R > 0 the network's residual (its
output minus the last observed frame, in metres) is scaled by min(1, (k + 1) / R) at output frame
k: the prediction starts where the person is and the network's noise cannot move its first
frames. `pose_residual_scale` (s <= 1, set after training on validation data by
training/calibrate.py, never seen by training) shrinks the pose's motion (residual and prior)
towards the held pose: what a network trained on a few bodies predicts for a new one is worth
only part of its word. Prior and ramp apply after de-normalising (and before restoring the bone
lengths); for the pose (the hip: the same with s = 1 and its last position 0):

    pred_k = last + s (ramp_k (denormalise(output_k) - last) + prior_k)

`gains` (a `Gains`, also fitted after training by training/calibrate.py) replaces the ramp, the
prior's gains and s by one fitted number per output frame and term, and adds the hip's velocity
over the last observed interval (constant velocity's) as a third term of the hip:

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

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stpotr.skeleton import LHIP, PARENTS, RHIP

STD_FLOOR = 1e-3  # metres: a dimension that never moves must not blow up the normalisation
MIN_BONE = 1e-6  # m: a shorter bone has no length to rescale
BONE_FACTOR_RANGE = (1.0 / 3.0, 3.0)


@dataclass(frozen=True)
class Stats:
    pose_mean: np.ndarray  # (48,)
    pose_std: np.ndarray
    traj_mean: np.ndarray  # (3,)
    traj_std: np.ndarray
    bone_lengths: np.ndarray | None = field(default=None)  # (16,) for joints 1..16: canonical bones

    def to_dict(self) -> dict[str, list[float]]:
        keys = ["pose_mean", "pose_std", "traj_mean", "traj_std"]
        keys += ["bone_lengths"] if self.bone_lengths is not None else []
        return {k: [float(x) for x in getattr(self, k)] for k in keys}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Stats:
        keys = ("pose_mean", "pose_std", "traj_mean", "traj_std", "bone_lengths")
        return cls(**{k: np.asarray(d[k], dtype=np.float64) for k in keys if k in d})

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


@dataclass(frozen=True)
class Gains:
    """Per output frame, the weight of each term of the prediction (the module's docstring),
    fitted on validation data after training (training/calibrate.py); inference only."""

    pose_residual: tuple[float, ...]
    pose_prior: tuple[float, ...]
    hip_residual: tuple[float, ...]
    hip_prior: tuple[float, ...]
    hip_last: tuple[float, ...]
    # Optional (None: not weighed, and left out of files): the hip's vertical velocity over the
    # last observed interval, which the other hip terms leave out.
    hip_vertical: tuple[float, ...] | None = None
    # Optional: the hip's ground velocity fitted over every frame the prediction reads (`history`).
    hip_history: tuple[float, ...] | None = None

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
    canonical_bones: bool = False  # every person seen with the training bodies' mean proportions
    pose_prior_decay: float = 0.0  # pose: residual over its damped velocity (0: the last pose)
    traj_prior_decay: float = 0.0  # hip: residual over its damped ground velocity (0: held still)
    prior_frames: int = 2  # the hip's velocity: a least-squares slope over this many last frames
    pose_prior_frames: int = 2  # the pose's
    residual_ramp: int = 0  # the network's residual grows to full over this many output frames
    pose_residual_scale: float = 1.0  # inference only: the pose residual shrunk (training/calibrate.py)
    gains: Gains | None = None  # inference only: per-frame gains in place of the three above
    # Frames a prediction reads (None: n_in); the network sees the last n_in of them, the gains'
    # `hip_history` row all (inference only).
    history: int | None = None
    n_in: int | None = None  # the network's frames (the model configs set it; None: all given)

    @classmethod
    def of(cls, cfg: object) -> FrameConfig:
        return cls(**{k: getattr(cfg, k) for k in cls.__dataclass_fields__ if hasattr(cfg, k)})


def bone_lengths(pose: np.ndarray) -> np.ndarray:
    """Mean bone lengths over the frames of model-frame poses (B, T, 48) -> (B, 16)."""
    q = pose.reshape(*pose.shape[:2], 16, 3)
    parent = np.stack([np.zeros_like(q[:, :, 0]) if p == 0 else q[:, :, p - 1] for p in PARENTS[1:]], 2)
    return np.sqrt(((q - parent) ** 2).sum(-1)).mean(axis=1)


def bone_factors(pose_history: np.ndarray, canonical: np.ndarray) -> np.ndarray:
    """Per-sample factors (B, 16) that give the observed person the canonical bone lengths."""
    length = bone_lengths(pose_history)
    ok = length >= MIN_BONE
    f = np.where(ok, canonical / np.where(ok, length, 1.0), 1.0)
    return np.clip(f, *BONE_FACTOR_RANGE)


def scale_pose(pose: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """Every bone of model-frame poses (B, T, 48) times `factors` (B, 16), rebuilt from the hip."""
    q = pose.reshape(*pose.shape[:2], 16, 3)
    out = np.empty_like(q)
    for j in range(16):
        p = PARENTS[j + 1] - 1  # index of the parent in the pose (-1: the hip, at the origin)
        bone = q[:, :, j] - (q[:, :, p] if p >= 0 else 0.0)
        out[:, :, j] = (out[:, :, p] if p >= 0 else 0.0) + factors[:, None, j, None] * bone
    return out.reshape(pose.shape)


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


def priors(
    pose_hist: np.ndarray, traj_hist: np.ndarray, fc: FrameConfig, n_out: int
) -> tuple[np.ndarray, np.ndarray]:
    """What the prior adds to the held last frame: pose (B, N, 48) and hip (B, N, 3), model frame,
    from the network's poses and the hip of every frame read (`prior_frames` may exceed n_in)."""
    b = len(pose_hist)
    dp, dt = np.zeros((b, n_out, pose_hist.shape[-1])), np.zeros((b, n_out, 3))
    if fc.pose_prior_decay > 0:
        gain = prior_gain(fc.pose_prior_decay, n_out)[:, None]
        dp = slope(pose_hist, fc.pose_prior_frames)[:, None, :] * gain
    if fc.traj_prior_decay > 0:
        v = slope(traj_hist, fc.prior_frames)
        v[:, 2] = 0.0  # the ground plane only: a gait's vertical bob does not extrapolate
        dt = v[:, None, :] * prior_gain(fc.traj_prior_decay, n_out)[:, None]
    return dp, dt


@dataclass
class Prepared:
    """One batch's per-sample frame: what `finish` needs to take a prediction back to the world."""

    origin: np.ndarray  # (B, 3)
    cs: np.ndarray  # (B, 2)
    factors: np.ndarray | None  # (B, 16) bone factors, None without canonical bones
    prior_pose: np.ndarray  # (B, N, 48)
    prior_traj: np.ndarray  # (B, N, 3)
    last_pose: np.ndarray  # (B, 1, 48): the last observed pose, model frame (the hip's is 0)
    ramp: np.ndarray | None  # (N,) the residual's scale per output frame; None: 1 everywhere
    pose_scale: float = 1.0  # the calibrated shrinkage of the pose residual (inference only)
    gains: Gains | None = None  # per-frame gains (inference only) and the velocities they weigh
    # v_pose, v_hip, v_last (ground plane), v_vertical (the last interval's vertical part) and
    # v_history (ground plane, over every frame read)
    velocities: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None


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
    factors = None
    if fc.canonical_bones:
        if stats.bone_lengths is None:
            raise ValueError("canonical bones need the canonical bone_lengths in the stats")
        factors = bone_factors(pose, stats.bone_lengths)
        pose = scale_pose(pose, factors)
    # Every frame's hip (the last n_in of them are `traj`'s, to the bit): the hip's prior may fit
    # its velocity over more frames than the network sees, the `hip_history` row over all.
    hips = to_model(history[:, :, :1], origin, cs)[1]
    dp, dt = priors(pose, hips, fc, n_out)
    velocities = None
    if fc.gains is not None:
        if len(fc.gains) != n_out:
            raise ValueError(f"gains have {len(fc.gains)} frames, the model predicts {n_out}")
        v_hip, v_last = slope(hips, fc.prior_frames), slope(traj, 2)
        v_vertical = np.zeros_like(v_last)
        v_vertical[:, 2] = v_last[:, 2]
        for v in (v_hip, v_last):
            v[:, 2] = 0.0  # the ground plane only, as the prior's
        v_history = slope(hips, history.shape[1])
        v_history[:, 2] = 0.0
        velocities = (slope(pose, fc.pose_prior_frames), v_hip, v_last, v_vertical, v_history)
    prep = Prepared(
        origin,
        cs,
        factors,
        dp,
        dt,
        pose[:, -1:].copy(),
        ramp(fc.residual_ramp, n_out),
        fc.pose_residual_scale,
        fc.gains,
        velocities,
    )
    return prep, *normalise(pose, traj, stats)


def targets(future: np.ndarray, prep: Prepared, stats: Stats) -> tuple[np.ndarray, np.ndarray]:
    """World future (B, N, 17, 3) -> the normalised targets of the network (training)."""
    if prep.gains is not None:
        raise ValueError("gains are fitted after training: train without them")
    pose, traj = to_model(future, prep.origin, prep.cs)
    if prep.factors is not None:
        pose = scale_pose(pose, prep.factors)
    pose, traj = pose - prep.prior_pose, traj - prep.prior_traj
    if prep.ramp is not None:  # the inverse of finish's ramp
        r = prep.ramp[None, :, None]
        pose = prep.last_pose + (pose - prep.last_pose) / r
        traj = traj / r
    return normalise(pose, traj, stats)


def finish(pose: np.ndarray, traj: np.ndarray, prep: Prepared, stats: Stats) -> np.ndarray:
    """Normalised network output (B, N, 48), (B, N, 3) -> world joints (B, N, 17, 3)."""
    p, t = denormalise(pose, traj, stats)
    if prep.gains is not None and prep.velocities is not None:
        g, (v_pose, v_hip, v_last, v_vertical, v_history) = prep.gains, prep.velocities
        p = prep.last_pose + g.column("pose_residual") * (p - prep.last_pose)
        p = p + g.column("pose_prior") * v_pose[:, None]
        t = g.column("hip_residual") * t + g.column("hip_prior") * v_hip[:, None]
        t = t + g.column("hip_last") * v_last[:, None]
        if g.hip_vertical is not None:
            t = t + g.column("hip_vertical") * v_vertical[:, None]
        if g.hip_history is not None:
            t = t + g.column("hip_history") * v_history[:, None]
    else:
        if prep.ramp is not None or prep.pose_scale != 1.0:
            r = (np.ones(pose.shape[1]) if prep.ramp is None else prep.ramp)[None, :, None]
            p = prep.last_pose + (prep.pose_scale * r) * (p - prep.last_pose)
            t = r * t
        p, t = p + prep.pose_scale * prep.prior_pose, t + prep.prior_traj
    if prep.factors is not None:
        p = scale_pose(p, 1.0 / prep.factors)
    return to_world(p, t, prep.origin, prep.cs)


def normalise(pose: np.ndarray, traj: np.ndarray, stats: Stats) -> tuple[np.ndarray, np.ndarray]:
    return (pose - stats.pose_mean) / stats.pose_std, (traj - stats.traj_mean) / stats.traj_std


def denormalise(pose: np.ndarray, traj: np.ndarray, stats: Stats) -> tuple[np.ndarray, np.ndarray]:
    return pose * stats.pose_std + stats.pose_mean, traj * stats.traj_std + stats.traj_mean


def compute_stats(x: np.ndarray, y: np.ndarray, fc: FrameConfig | bool) -> Stats:
    """Statistics of the model-frame windows (observed and future frames) of the training split;
    with canonical bones, the canonical lengths (the mean person's) and the retargeted poses'."""
    fc = fc if isinstance(fc, FrameConfig) else FrameConfig(canonical_frame=fc)
    x = x if fc.n_in is None else observed(x, fc.n_in)  # the network's frames, as `prepare`'s
    origin, cs = transform(x, fc.canonical_frame)
    pose, traj = to_model(np.concatenate([x, y], axis=1), origin, cs)
    lengths = None
    if fc.canonical_bones:
        lengths = bone_lengths(pose[:, : x.shape[1]]).mean(axis=0)
        pose = scale_pose(pose, bone_factors(pose[:, : x.shape[1]], lengths))
    pose, traj = pose.reshape(-1, pose.shape[-1]), traj.reshape(-1, 3)
    return Stats(
        pose.mean(0),
        np.maximum(pose.std(0), STD_FLOOR),
        traj.mean(0),
        np.maximum(traj.std(0), STD_FLOOR),
        lengths,
    )
