"""Type stubs for the Rust extension `stpotr._core` (checked with mypy.stubtest)."""

from typing import final

import numpy as np
import numpy.typing as npt

__all__ = [
    "MAX_COORDINATE",
    "MAX_THREADS",
    "Model",
    "Planner",
    "WeightsError",
    "__version__",
    "diff_drive_step",
    "follow_goal",
    "follow_heading",
    "kernels",
]
__version__: str
MAX_THREADS: int
MAX_COORDINATE: float

def kernels() -> str:
    """The instruction set the weight products run on: `avx512f`, `avx2+fma` or `portable`."""

class WeightsError(ValueError):
    """The weights file is not a valid stpotr model (truncated, corrupt, or not matching its config)."""

@final
class Model:
    """A loaded model: immutable, shareable between threads."""

    @staticmethod
    def load(path: str, threads: int = ...) -> Model: ...  # threads: 1 .. MAX_THREADS, default 1
    @staticmethod
    def from_bytes(data: bytes, threads: int = ...) -> Model: ...  # default 1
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

# Follow-ahead (src/follow), wrapped by stpotr.follow.

def follow_heading(
    frames: npt.NDArray[np.float64],
    index: int = ...,  # -1: the last frame
    previous: float | None = None,
    min_hip_width: float = 0.05,
    min_speed: float = 0.15,
    dt: float = 0.1,
) -> tuple[float, str]: ...
def follow_goal(
    frames: npt.NDArray[np.float64],
    distance: float = 1.5,
    mode: str = "ahead",
    angle: float = 0.0,
    frame: int = ...,  # -1: the last frame
    speed_gain: float = 0.0,
    min_distance: float = 0.5,
    max_distance: float = 4.0,
    previous_heading: float | None = None,
    min_hip_width: float = 0.05,
    min_speed: float = 0.15,
    dt: float = 0.1,
) -> tuple[float, float, float, float, float, float, float, int, str]: ...
def diff_drive_step(
    x: float, y: float, theta: float, v: float, omega: float, dt: float
) -> tuple[float, float, float]: ...

@final
class Planner:
    """The sampling planner with its robot model: immutable, shareable between threads."""

    def __new__(
        cls,
        *,
        v_max: float = 0.8,
        v_min: float = ...,  # -0.2
        omega_max: float = 1.8,
        accel_max: float = 1.0,
        alpha_max: float = 2.0,
        radius: float = 0.2,
        dt: float = 0.1,
        horizon: int = 20,
        v_samples: int = 11,
        omega_samples: int = 15,
        min_clearance: float = 0.7,
        safe_clearance: float = 1.0,
        clearance_growth: float = 0.3,
        w_position: float = 1.0,
        w_heading: float = 0.2,
        w_clearance: float = 4.0,
        w_smooth: float = 0.05,
        brake_candidates: bool = True,
    ) -> Planner: ...
    @property
    def horizon(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def limits(self) -> tuple[float, float, float, float, float, float]: ...
    def limit(self, previous: tuple[float, float], desired: tuple[float, float]) -> tuple[float, float]: ...
    def step(
        self, state: tuple[float, float, float], previous: tuple[float, float], desired: tuple[float, float]
    ) -> tuple[tuple[float, float, float], tuple[float, float]]: ...
    def plan(
        self,
        state: tuple[float, float, float],
        previous: tuple[float, float],
        humans: npt.NDArray[np.float64],
        goal: tuple[float, float, float],
        goal_step: int,
    ) -> tuple[float, float, float, float, bool, float, float, int]: ...
    def rollout(
        self,
        state: tuple[float, float, float],
        previous: tuple[float, float],
        target: tuple[float, float],
        hold: int,
    ) -> npt.NDArray[np.float64]: ...
