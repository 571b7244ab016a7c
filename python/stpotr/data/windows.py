"""Training windows (n_in observed + 20 future frames) and leak-free splits.

Split first (by recording, or by contiguous time segment of one recording), then resample and window
each part on its own: phase sequences and overlapping windows of one stretch of motion are near
duplicates, so a split by window index lets validation see its training data.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import replace

import numpy as np

from ..skeleton import N_IN, N_OUT
from .motion import Recording
from .resample import TARGET_FPS, resample_phases
from .skeleton import NUM_JOINTS


def make_windows(
    seqs: Iterable[np.ndarray], n_in: int = N_IN, n_out: int = N_OUT, stride: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Cut every sequence (T, 17, 3) into windows: X (N, n_in, 17, 3), Y (N, n_out, 17, 3), float64.

    Windows never cross from one sequence into another; sequences shorter than n_in + n_out add none.
    """
    if n_in < 1 or n_out < 1 or stride < 1:
        raise ValueError(f"n_in, n_out and stride must be >= 1, got {n_in}, {n_out}, {stride}")
    length = n_in + n_out
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    for seq in seqs:
        seq = np.asarray(seq, dtype=np.float64)
        if seq.ndim != 3 or seq.shape[1:] != (NUM_JOINTS, 3):
            raise ValueError(f"sequences must be (T, {NUM_JOINTS}, 3), got {seq.shape}")
        starts = np.arange(0, seq.shape[0] - length + 1, stride)
        if starts.size == 0:
            continue
        idx = starts[:, None] + np.arange(length)[None, :]
        win = seq[idx]
        xs.append(win[:, :n_in])
        ys.append(win[:, n_in:])
    if not xs:
        return np.zeros((0, n_in, NUM_JOINTS, 3)), np.zeros((0, n_out, NUM_JOINTS, 3))
    return np.concatenate(xs), np.concatenate(ys)


def split_segments(recording: Recording, fractions: Sequence[float]) -> list[Recording]:
    """Cut a recording's frames into contiguous time parts of the given relative lengths.

    Names get a ``#i`` suffix. Parts share no source frame, so windows made from each part after
    resampling cannot share one either.
    """
    if len(fractions) == 0 or any(f <= 0 for f in fractions):
        raise ValueError(f"fractions must be positive, got {list(fractions)}")
    total = float(sum(fractions))
    edges = np.round(np.cumsum([0.0, *fractions]) / total * recording.num_frames).astype(int)
    edges[-1] = recording.num_frames
    return [
        replace(recording, name=f"{recording.name}#{i}", joints=recording.joints[a:b].copy())
        for i, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True))
    ]


def recording_windows(
    recordings: Iterable[Recording],
    n_in: int = N_IN,
    n_out: int = N_OUT,
    stride: int = 1,
    target_fps: float = TARGET_FPS,
) -> tuple[np.ndarray, np.ndarray]:
    """Resample every recording to all its target-rate phases, then window them (one split's data)."""
    seqs: list[np.ndarray] = []
    for rec in recordings:
        seqs.extend(resample_phases(rec.joints, rec.fps, target_fps))
    return make_windows(seqs, n_in, n_out, stride)
