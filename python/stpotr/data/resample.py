"""Resampling to the model's 10 Hz, keeping every phase offset of the source rate.

A 30 fps take gives 3 sequences (source frames 0, 3, 6, ...; 1, 4, 7, ...; 2, 5, 8, ...): near
duplicates of each other, so split before resampling (windows.py), never after.
"""

from __future__ import annotations

import math

import numpy as np

from ..skeleton import RATE

TARGET_FPS = RATE  # the model rate (skeleton.py)


def phase_count(fps: float, target_fps: float = TARGET_FPS) -> int:
    """Number of phase sequences: the rate ratio when it is an integer, else ceil(ratio).

    ceil keeps neighbouring phase offsets at most one source frame apart (16 fps -> 2, 24 fps -> 3).
    """
    ratio = fps / target_fps
    if ratio < 1.0 - 1e-9:
        raise ValueError(f"cannot resample {fps} fps up to {target_fps} fps")
    if _is_integer(ratio):
        return round(ratio)
    return math.ceil(ratio)


def _is_integer(ratio: float) -> bool:
    # Rates derived from rounded frame times (1 / 0.033333) miss a whole ratio by ~1e-5.
    return abs(ratio - round(ratio)) < 1e-4 * max(1.0, ratio)


def resample_phases(joints: np.ndarray, fps: float, target_fps: float = TARGET_FPS) -> list[np.ndarray]:
    """All phase-shifted target-rate sequences of a (T, ...) array sampled at ``fps``.

    Integer rate ratio r: exact decimation, r sequences joints[p::r] for p = 0..r-1.
    Otherwise: n = phase_count phases, phase p starts at t0 = p / (n * target_fps) (spread evenly
    over one output period) and samples t0 + k / target_fps by linear interpolation between the
    two neighbouring source frames, for every such time inside the take.
    """
    joints = np.asarray(joints, dtype=np.float64)
    n_phases = phase_count(fps, target_fps)
    if _is_integer(fps / target_fps):
        return [joints[p::n_phases] for p in range(n_phases)]
    duration = (joints.shape[0] - 1) / fps
    out = []
    for p in range(n_phases):
        t0 = p / (n_phases * target_fps)
        if t0 > duration + 1e-9:
            out.append(joints[:0])
            continue
        count = int(math.floor((duration - t0) * target_fps + 1e-9)) + 1
        out.append(at_frames(joints, (t0 + np.arange(count) / target_fps) * fps))
    return out


def at_frames(joints: np.ndarray, frames: np.ndarray, snap: float = 1e-9) -> np.ndarray:
    """A (T, ...) array at fractional frame indices (clipped to the take), linearly interpolated
    between the two neighbouring frames. An index less than `snap` below an integer counts as that
    frame (resampling's clock; the training walks and the tracker study were made with 0)."""
    last = joints.shape[0] - 1
    f = np.clip(np.asarray(frames, dtype=np.float64), 0, last)
    lo = np.clip(np.floor(f + snap).astype(int), 0, last)
    hi = np.minimum(lo + 1, last)
    w = (f - lo).reshape((-1,) + (1,) * (joints.ndim - 1))
    return joints[lo] * (1.0 - w) + joints[hi] * w
