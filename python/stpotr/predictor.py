"""The user-facing predictor: world-frame history in, world-frame prediction out."""

from __future__ import annotations

import json
import os
import threading
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from . import _core
from .skeleton import RATE

Precision = Literal["f32", "bf16", "f16", "int8"]
FRAME_RATE = RATE  # Hz: the rate of the history and of the prediction
DEFAULT_WEIGHTS = "small.safetensors"


def default_weights_path() -> Path:
    """The model that ships inside the wheel."""
    return Path(str(resources.files("stpotr") / "weights" / DEFAULT_WEIGHTS))


@dataclass(frozen=True, slots=True)
class Prediction:
    """A prediction in the world frame (right-handed, z up, metres).

    joints: (..., N, 17, 3) every joint; times: (N,) seconds after the last observed frame
    (0.1 ... 2.0). `trajectory` and `pose` are derived from `joints` when asked for.

    How sure it is, where the weights carry a spread model (else None), per predicted frame and
    calibrated on people the model never saw: `hip_cov` (..., N, 2, 2) the hip's ground-plane
    covariance (m^2), `joint_spread` (..., N, 17) each joint's spread (m, per axis) and
    `facing_spread` (..., N) the facing's (rad). Their Gaussian 90 % regions hold 90 % of the
    calibration windows; `Predictor.spread_radius` gives the region of other levels.
    """

    joints: npt.NDArray[np.float64]
    times: npt.NDArray[np.float64]
    hip_cov: npt.NDArray[np.float64] | None = None
    joint_spread: npt.NDArray[np.float64] | None = None
    facing_spread: npt.NDArray[np.float64] | None = None

    @property
    def trajectory(self) -> npt.NDArray[np.float64]:
        """(..., N, 3): the hip."""
        return self.joints[..., 0, :]

    @property
    def pose(self) -> npt.NDArray[np.float64]:
        """(..., N, 16, 3): the other joints relative to the hip of the same frame."""
        return self.joints[..., 1:, :] - self.joints[..., :1, :]


class Predictor:
    """A loaded model. Thread-safe; `predict` releases the GIL while Rust computes."""

    def __init__(self, model: _core.Model | None = None, path: Path | None = None) -> None:
        # Made by `load`; `Predictor()` or `Predictor("my.safetensors")` is a natural first guess.
        if model is None or isinstance(model, str | bytes | os.PathLike):
            raise TypeError(
                "make a Predictor with stpotr.Predictor.load(path) (no path: the bundled default), "
                f"not Predictor({'' if model is None else repr(model)})"
            )
        self._model = model
        self.path = path
        self.history_frames: int = model.history_frames
        self.n_out: int = model.n_out
        self._times = np.arange(1, self.n_out + 1, dtype=np.float64) / FRAME_RATE
        self._times.setflags(write=False)

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str] | None = None,
        *,
        threads: int = 1,
        precision: Precision = "f32",
    ) -> Predictor:
        """Load a weights file; `None` loads the bundled default model.

        `threads > 1` runs predictions on a pool of that many threads, started on first use and
        kept for the process: a batch's samples are split over them, and for models of 32 MB and
        more a single sample's large weight products too. Results are the same, to the bit, for
        every thread count.

        `precision` stores the weight matrices as f32 (the default), bfloat16, float16 or int8
        (one scale per output column): 16 bits halve the bytes each prediction reads, 8 bits
        quarter them (faster where memory is slow); the products still add in f32, and the
        prediction moves by the weights' rounding (docs/results/precision.md: under a millimetre
        for f16, up to 2.2 cm for int8). Each precision is deterministic like f32.
        """
        # `threads` is checked by the core (ValueError: an int from 1 to `_core.MAX_THREADS`).
        if isinstance(path, str | bytes) and not path:  # Path("") would be the current directory
            raise FileNotFoundError("the weights path is empty")
        resolved = default_weights_path() if path is None else Path(path)
        return cls(_core.Model.load(str(resolved), threads=threads, precision=precision), resolved)

    @property
    def times(self) -> npt.NDArray[np.float64]:
        """(n_out,): the predicted frames' times, s after the last observed frame (read-only)."""
        return self._times

    @property
    def threads(self) -> int:
        return self._model.threads

    @property
    def precision(self) -> Precision:
        """How the weight matrices are stored: "f32", "bf16", "f16" or "int8"."""
        return self._model.precision

    @property
    def metadata(self) -> dict[str, str]:
        """The weights file's metadata (format, config, stats, training) as strings."""
        return self._model.metadata

    @property
    def config(self) -> dict[str, Any]:
        return dict(json.loads(self._model.metadata["config"]))

    def predict(self, history: npt.ArrayLike) -> Prediction:
        """Predict the next 2 s from a world-frame history.

        history: (history_frames, 17, 3) or (B, history_frames, 17, 3) joints in metres, z up,
            10 Hz, float32 or float64 (`history_frames`: the frames the model reads, 10 for the
            bundled default).

        ValueError for a bad history, and for a prediction no person could follow: a non-finite
        one, or a hip farther from the last observed one than `_core.MAX_HIP_SPEED` times the
        time ahead (a history no person made, or corrupt weights).
        """
        # The core checks the shape and dtype (and every value), once.
        if not self.has_spread:
            return Prediction(self._model.predict(history), self._times)
        joints, spread = self._model.predict_with_spread(history)
        return Prediction(joints, self._times, *spread)

    @property
    def has_spread(self) -> bool:
        """Whether predictions carry their spread (`Prediction.hip_cov` ...)."""
        return self._model.has_spread

    def spread_radius(
        self, what: Literal["hip", "joints", "facing"], level: float
    ) -> npt.NDArray[np.float64]:
        """(n_out,): per predicted frame, the radius in units of the spread (the hip's Mahalanobis
        distance under `hip_cov`; a joint's or the facing's error over its spread) inside which
        `level` of the calibration windows fell (levels: 0.5, 0.8, 0.9, 0.95, 0.99)."""
        return self._model.spread_radius(what, level)

    def __repr__(self) -> str:
        return f"Predictor(path={str(self.path)!r}, threads={self.threads}, precision={self.precision!r})"


SPREAD_FIELDS = ("hip_cov", "joint_spread", "facing_spread")  # the fields of a prediction's spread


def predict_all(predictor: Predictor, x: np.ndarray, batch: int) -> Prediction:
    """Every window of `x` predicted, `batch` at a time (with the spread, where the weights
    carry one)."""
    parts = [predictor.predict(x[i : i + batch]) for i in range(0, len(x), batch)]
    spread = {
        n: np.concatenate([getattr(p, n) for p in parts]) for n in SPREAD_FIELDS if predictor.has_spread
    }
    return Prediction(np.concatenate([p.joints for p in parts]), parts[0].times, **spread)


_default: Predictor | None = None
_default_lock = threading.Lock()


def default_predictor() -> Predictor:
    """The bundled model, loaded once on first use."""
    global _default
    if _default is None:  # the lock only matters for the first call
        with _default_lock:
            if _default is None:
                _default = Predictor.load()
    return _default


def predict(history: npt.ArrayLike) -> Prediction:
    """Predict with the bundled default model (loaded lazily on the first call)."""
    return default_predictor().predict(history)
