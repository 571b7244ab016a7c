"""Type stubs for the Rust extension `stpotr._core` (checked with mypy.stubtest)."""

from typing import final

import numpy as np
import numpy.typing as npt

__all__ = ["Model", "WeightsError", "__version__"]
__version__: str

class WeightsError(ValueError):
    """The weights file is not a valid stpotr model (truncated, corrupt, or not matching its config)."""

@final
class Model:
    """A loaded model: immutable, shareable between threads."""

    @staticmethod
    def load(path: str, threads: int = 1) -> Model: ...
    @staticmethod
    def from_bytes(data: bytes, threads: int = 1) -> Model: ...
    @property
    def threads(self) -> int: ...
    @property
    def n_in(self) -> int: ...
    @property
    def n_out(self) -> int: ...
    @property
    def config_json(self) -> str: ...
    @property
    def metadata(self) -> dict[str, str]: ...
    def predict(self, history: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...
