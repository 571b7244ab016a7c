"""stpotr: predict where a person will be and how their body will move over the next 2 seconds.

The public names are imported lazily so that ``stpotr.data`` (pure Python) works without
loading the Rust extension.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

if TYPE_CHECKING:
    from ._core import FrameRefused, WeightsError
    from .predictor import Prediction, Predictor, predict
    from .tracker import Tracker, TrackerConfig

__all__ = [
    "FrameRefused",
    "Prediction",
    "Predictor",
    "Tracker",
    "TrackerConfig",
    "WeightsError",
    "predict",
    "__version__",
]

_LAZY = {
    "Prediction": "predictor",
    "Predictor": "predictor",
    "predict": "predictor",
    "Tracker": "tracker",
    "TrackerConfig": "tracker",
    "WeightsError": "_core",
    "FrameRefused": "_core",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'stpotr' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # later lookups skip this hook (stpotr.predict is on the hot path)
    return value


def __dir__() -> list[str]:
    # The public API only: the lazy names (not in globals() until first used) and none of the
    # module's helpers (`Any`, `TYPE_CHECKING`, `annotations`, `_LAZY`, ...).
    return sorted(__all__)
