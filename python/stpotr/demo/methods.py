"""What the robot believes the person will do: each method's predictions for every control step,
from what a pose estimator observes."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from ..skeleton import N_IN, N_OUT, RATE

Array = npt.NDArray[np.float64]


METHODS = ("stpotr", "no-prediction", "constant-velocity", "oracle")
# The clairvoyant bound: the robot's whole path optimised offline, everyone's whole future known
# (`clairvoyant_bound`), from the controller's paths with the true future.
CLAIRVOYANT = "clairvoyant"
# `stpotr demo`'s rows: the methods and the clairvoyant bound.
DEMO_METHODS = (*METHODS, CLAIRVOYANT)

# Methods: what the robot believes the human will do


def observations(joints: Array, noise: float, seed: int) -> Array:
    """What the pose estimator reports: the truth plus Gaussian noise (m, per coordinate)."""
    if noise < 0 or not math.isfinite(noise):
        raise ValueError(f"noise must be a finite number >= 0, got {noise}")
    if noise == 0:
        return joints
    rng = np.random.default_rng(seed)
    return joints + rng.normal(0.0, noise, joints.shape)


Window = tuple[int, int]  # (n_in, n_out): the model's observed and predicted frames


def shortest_seconds(window: Window = (N_IN, N_OUT)) -> float:
    """The shortest human path (s) with a whole episode: one control step, with the model's
    n_in observed frames and the n_out true future frames it is scored against."""
    n_in, n_out = window
    return (n_in + n_out - 1) / RATE


def window_of(predictor: Any | None) -> Window:
    """The predictor's window, or the shipped configs' without one."""
    return (predictor.history_frames, predictor.n_out) if predictor is not None else (N_IN, N_OUT)


def control_steps(n_frames: int, window: Window = (N_IN, N_OUT)) -> range:
    """Frame indices t at which the robot acts: n_in frames seen, n_out true future frames left."""
    n_in, n_out = window
    return range(n_in - 1, n_frames - n_out)


def future(truth: Array, t: int, frames: int) -> Array:
    """The true frames t + 1 .. t + frames, the last one held past the recording's end."""
    idx = np.minimum(np.arange(t + 1, t + 1 + frames), len(truth) - 1)
    return truth[idx]


def predictions(
    method: str,
    truth: Array,
    observed: Array,
    predictor: Any | None,
    batch: int = 256,
    clairvoyant_frames: int = N_OUT,
) -> Array | None:
    """(steps, n_out, 17, 3) predicted joints for every control step; None for no-prediction."""
    n_in, n_out = window = window_of(predictor)
    steps = control_steps(len(truth), window)
    if len(steps) == 0:
        raise ValueError(
            f"a path of {len(truth)} frames at {RATE:g} Hz has no control step: it needs at least "
            f"{n_in + n_out} ({n_in} observed + {n_out} predicted), {shortest_seconds(window):g} s"
        )
    if method == "no-prediction":
        return None
    if method == "oracle":
        return np.stack([truth[t + 1 : t + 1 + n_out] for t in steps])
    if method == CLAIRVOYANT:
        return np.stack([future(truth, t, clairvoyant_frames) for t in steps])
    hist = np.stack([observed[t - n_in + 1 : t + 1] for t in steps])
    if method == "constant-velocity":
        from ..metrics import constant_velocity

        return np.asarray(constant_velocity(hist, n_out), dtype=np.float64)
    if method == "fitted-velocity":
        from ..metrics import fitted_velocity

        return np.asarray(fitted_velocity(hist, n_out), dtype=np.float64)
    if method == "stpotr":
        if predictor is None:
            raise ValueError("method 'stpotr' needs a predictor")
        return np.concatenate(
            [predictor.predict(hist[i : i + batch]).joints for i in range(0, len(hist), batch)]
        )
    raise ValueError(f"method must be one of {(*METHODS, 'fitted-velocity', CLAIRVOYANT)}, got {method!r}")
