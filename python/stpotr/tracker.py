"""From a body tracker's stream to a prediction: frames at any rate, with jitter, drops and
missing joints, resampled to the model's grid.

    tracker = stpotr.Tracker()                    # the bundled model, default TrackerConfig
    for t, joints, confidence in camera:          # e.g. 30 Hz, (17, 3) metres, z up
        tracker.push(t, joints, confidence)       # NaN or low confidence: a missing joint
        if tracker.ready:                         # 0.9 s buffered for the bundled model
            p = tracker.predict()                 # stpotr.Prediction, 0.1 ... 2.0 s after t

The buffering, resampling and filling are the Rust core's (``src/tracker.rs``, which documents
the rules): the history is interpolated between the frames around each 0.1 s grid time, never
extrapolated; a stream at exactly 10 Hz gives the frames themselves, so the same bits as
``stpotr.predict`` on them. Timestamps that do not increase raise ``ValueError``; a pause longer
than ``max_gap`` restarts the buffer (``push`` returns ``Pushed(restarted=True, ...)``). A frame
whose hip cannot be found, with more than ``max_missing`` missing joints or with coordinates out
of range is refused with ``stpotr.FrameRefused`` (a ``ValueError``) and leaves the buffer as it
was; input of the wrong shape or type raises a plain ``ValueError``.
"""

from __future__ import annotations

import copy
import os

import numpy.typing as npt

from ._core import FrameRefused, Pushed, TrackerConfig
from ._core import Tracker as _CoreTracker
from .predictor import Prediction, Predictor, default_predictor
from .skeleton import DT

__all__ = ["FrameRefused", "Pushed", "Tracker", "TrackerConfig"]


class Tracker:
    """A streaming front end for one person and one model (``predictor``: a ``Predictor``, a
    weights file's path, or None for the bundled default). Shareable between threads: calls take
    turns; ``copy.copy`` gives an independent tracker with the same frames."""

    def __init__(
        self, predictor: Predictor | str | os.PathLike[str] | None = None, config: TrackerConfig | None = None
    ) -> None:
        if isinstance(predictor, str | os.PathLike):
            predictor = Predictor.load(predictor)
        elif predictor is not None and not isinstance(predictor, Predictor):
            raise TypeError(
                "predictor must be a stpotr.Predictor, a weights file's path or None, "
                f"got {type(predictor).__name__}"
            )
        self.predictor = predictor or default_predictor()
        self._core = _CoreTracker(self.predictor.history_frames, DT, config)

    def __copy__(self) -> Tracker:
        """A tracker with this one's frames that goes on alone (the model, immutable, is shared)."""
        other = Tracker.__new__(Tracker)
        other.predictor, other._core = self.predictor, copy.copy(self._core)
        return other

    def __deepcopy__(self, memo: dict[int, object]) -> Tracker:
        return self.__copy__()

    def push(self, t: float, joints: npt.ArrayLike, confidence: npt.ArrayLike | None = None) -> Pushed:
        """Add the frame seen at ``t`` seconds: ``joints`` (17, 3), NaN where missing;
        ``confidence`` (17,) optional (below ``config.min_confidence``: missing)."""
        return self._core.push(t, joints, confidence)

    @property
    def ready(self) -> bool:
        """Whether the buffer spans the model's history (``span`` seconds)."""
        return self._core.ready

    def history(self) -> npt.NDArray:
        """(history_frames, 17, 3): the model's history ending at the newest frame (ValueError
        if not ready)."""
        return self._core.history()

    def predict(self) -> Prediction:
        """The prediction from ``history()``: 0.1 ... 2.0 s after the newest frame."""
        return self.predictor.predict(self._core.history())

    def reset(self) -> None:
        """Forget every frame (a new person, a new session)."""
        self._core.reset()

    @property
    def config(self) -> TrackerConfig:
        return self._core.config

    @property
    def span(self) -> float:
        return self._core.span

    @property
    def buffered(self) -> float:
        return self._core.buffered

    @property
    def restarts(self) -> int:
        """How often a gap restarted the buffer."""
        return self._core.restarts

    @property
    def last_time(self) -> float | None:
        return self._core.last_time

    def __len__(self) -> int:
        return len(self._core)

    def __repr__(self) -> str:
        return f"Tracker(predictor={self.predictor!r}, config={self.config!r}, frames={len(self)})"
