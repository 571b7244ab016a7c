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

import os

from ._core import FrameRefused, Pushed, TrackerConfig
from ._core import Tracker as _CoreTracker
from .predictor import Prediction, Predictor, default_predictor
from .skeleton import DT

__all__ = ["FrameRefused", "Pushed", "Tracker", "TrackerConfig"]


class Tracker(_CoreTracker):
    """A streaming front end for one person and one model (``predictor``: a ``Predictor``, a
    weights file's path, or None for the bundled default): the core's tracker (``push``,
    ``ready``, ``history``, ``reset``, ``span``, ``restarts`` ...), told the frames the model
    reads, with the model beside it. Shareable between threads: calls take turns; ``copy.copy``
    gives an independent tracker with the same frames and model."""

    predictor: Predictor

    def __new__(
        cls, predictor: Predictor | str | os.PathLike[str] | None = None, config: TrackerConfig | None = None
    ) -> Tracker:
        if isinstance(predictor, str | os.PathLike):
            predictor = Predictor.load(predictor)
        elif predictor is not None and not isinstance(predictor, Predictor):
            raise TypeError(
                "predictor must be a stpotr.Predictor, a weights file's path or None, "
                f"got {type(predictor).__name__}"
            )
        model = predictor or default_predictor()
        self = super().__new__(cls, model.history_frames, DT, config)
        self.predictor = model
        return self

    def predict(self) -> Prediction:
        """The prediction from ``history()``: 0.1 ... 2.0 s after the newest frame."""
        return self.predictor.predict(self.history())

    def __repr__(self) -> str:
        return f"Tracker(predictor={self.predictor!r}, config={self.config!r}, frames={len(self)})"
