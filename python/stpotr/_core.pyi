"""Type stubs for the Rust extension `stpotr._core` (checked with mypy.stubtest)."""

from collections.abc import Iterator
from typing import final

import numpy as np
import numpy.typing as npt

__all__ = [
    "MAX_COORDINATE",
    "MAX_THREADS",
    "Model",
    "Command",
    "DiffDrive",
    "Goal",
    "GoalConfig",
    "Plan",
    "Planner",
    "PlannerConfig",
    "RobotLimits",
    "RobotState",
    "WeightsError",
    "__version__",
    "diff_drive_step",
    "goal_pose",
    "heading",
    "heading_with_source",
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

# Follow-ahead (src/follow, bound in src/python/follow.rs), re-exported by stpotr.follow. Every
# default is the Rust `Default` (written `...` here; `RobotLimits()` etc. show the values).

@final
class RobotState:
    """Robot pose on the ground plane: position (m) and heading `theta` (rad, 0 = facing +x)."""

    def __new__(cls, x: float, y: float, theta: float) -> RobotState: ...
    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def theta(self) -> float: ...
    def as_tuple(self) -> tuple[float, float, float]: ...
    def __iter__(self) -> Iterator[float]: ...
    def __reduce__(self) -> tuple[type[RobotState], tuple[float, float, float]]: ...

@final
class Command:
    """Forward speed `v` (m/s) and turn rate `omega` (rad/s). Unpacks as `v, omega = command`."""

    def __new__(cls, v: float = 0.0, omega: float = 0.0) -> Command: ...
    @property
    def v(self) -> float: ...
    @property
    def omega(self) -> float: ...
    def as_tuple(self) -> tuple[float, float]: ...
    def __iter__(self) -> Iterator[float]: ...
    def __reduce__(self) -> tuple[type[Command], tuple[float, float]]: ...

@final
class RobotLimits:
    """Velocity and acceleration limits and the footprint radius (TurtleBot2-class defaults)."""

    def __new__(
        cls,
        v_max: float = ...,
        v_min: float = ...,
        omega_max: float = ...,
        accel_max: float = ...,
        alpha_max: float = ...,
        radius: float = ...,
    ) -> RobotLimits: ...
    @property
    def v_max(self) -> float: ...
    @property
    def v_min(self) -> float: ...
    @property
    def omega_max(self) -> float: ...
    @property
    def accel_max(self) -> float: ...
    @property
    def alpha_max(self) -> float: ...
    @property
    def radius(self) -> float: ...
    def as_dict(self) -> dict[str, float]: ...
    def __reduce__(self) -> tuple[type[RobotLimits], tuple[float, ...]]: ...

@final
class DiffDrive:
    """The robot model: limits and control period. `step` limits the command, then moves exactly."""

    def __new__(cls, limits: RobotLimits | None = None, dt: float = ...) -> DiffDrive: ...
    @property
    def limits(self) -> RobotLimits: ...
    @property
    def dt(self) -> float: ...
    def limit(
        self, previous: Command | tuple[float, float], desired: Command | tuple[float, float]
    ) -> Command: ...
    def step(
        self,
        state: RobotState | tuple[float, float, float],
        previous: Command | tuple[float, float],
        desired: Command | tuple[float, float],
    ) -> tuple[RobotState, Command]: ...

def diff_drive_step(
    state: RobotState | tuple[float, float, float], command: Command | tuple[float, float], dt: float = ...
) -> RobotState: ...
def heading_with_source(
    joints: npt.ArrayLike,
    index: int = ...,  # -1: the last frame
    previous: float | None = None,
    *,
    min_hip_width: float = ...,
    min_speed: float = ...,
    dt: float = ...,
) -> tuple[float, str]:
    """Heading (rad) of ``joints[index]`` and the cue that gave it (``"hip_line"``, ``"velocity"``,
    ``"previous"``, ``"default"``)."""

def heading(
    joints: npt.ArrayLike,
    index: int = ...,
    previous: float | None = None,
    *,
    min_hip_width: float = ...,
    min_speed: float = ...,
    dt: float = ...,
) -> float:
    """Heading (rad) of the human in ``joints`` ((17, 3) or (T, 17, 3))."""

@final
class GoalConfig:
    """Where the goal sits around the human (`mode`: a name or an angle in radians) and how far."""

    def __new__(
        cls,
        distance: float = ...,
        mode: str | float | None = None,
        *,
        frame: int = ...,  # -1: the last frame
        speed_gain: float = ...,
        min_distance: float = ...,
        max_distance: float = ...,
        min_hip_width: float = ...,
        min_speed: float = ...,
        dt: float = ...,
    ) -> GoalConfig: ...
    @property
    def distance(self) -> float: ...
    @property
    def mode(self) -> str | float: ...
    @property
    def frame(self) -> int: ...
    @property
    def speed_gain(self) -> float: ...
    @property
    def min_distance(self) -> float: ...
    @property
    def max_distance(self) -> float: ...
    @property
    def min_hip_width(self) -> float: ...
    @property
    def min_speed(self) -> float: ...
    @property
    def dt(self) -> float: ...

@final
class Goal:
    """A goal pose and what it was made from (`step`: the planner step it is meant for)."""

    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def theta(self) -> float: ...
    @property
    def human_x(self) -> float: ...
    @property
    def human_y(self) -> float: ...
    @property
    def speed(self) -> float: ...
    @property
    def distance(self) -> float: ...
    @property
    def frame(self) -> int: ...
    @property
    def step(self) -> int: ...
    @property
    def heading_source(self) -> str: ...
    def as_tuple(self) -> tuple[float, float, float]: ...

def goal_pose(
    joints: npt.ArrayLike,
    distance: float = ...,
    mode: str | float | None = None,  # None: "ahead"
    *,
    frame: int = ...,  # -1: the last frame
    speed_gain: float = ...,
    min_distance: float = ...,
    max_distance: float = ...,
    previous_heading: float | None = None,
    step_offset: int = ...,  # 1: joints[0] is the next planner step
    min_hip_width: float = ...,
    min_speed: float = ...,
    dt: float = ...,
) -> Goal:
    """The goal pose around the human of ``joints[frame]`` ((T, 17, 3), e.g. a prediction)."""

@final
class PlannerConfig:
    """Sampling, horizon and cost weights of the planner."""

    def __new__(
        cls,
        horizon: int = ...,
        v_samples: int = ...,
        omega_samples: int = ...,
        min_clearance: float = ...,
        safe_clearance: float = ...,
        clearance_growth: float = ...,
        w_position: float = ...,
        w_heading: float = ...,
        w_clearance: float = ...,
        w_smooth: float = ...,
        brake_candidates: bool = ...,
    ) -> PlannerConfig: ...
    @property
    def horizon(self) -> int: ...
    @property
    def v_samples(self) -> int: ...
    @property
    def omega_samples(self) -> int: ...
    @property
    def min_clearance(self) -> float: ...
    @property
    def safe_clearance(self) -> float: ...
    @property
    def clearance_growth(self) -> float: ...
    @property
    def w_position(self) -> float: ...
    @property
    def w_heading(self) -> float: ...
    @property
    def w_clearance(self) -> float: ...
    @property
    def w_smooth(self) -> float: ...
    @property
    def brake_candidates(self) -> bool: ...
    def as_dict(self) -> dict[str, float | int | bool]: ...

@final
class Plan:
    """The planner's choice; unpacks as `v, omega = plan`."""

    @property
    def command(self) -> Command: ...
    @property
    def target(self) -> Command: ...
    @property
    def hold(self) -> int: ...
    @property
    def cost(self) -> float: ...
    @property
    def min_clearance(self) -> float: ...
    @property
    def feasible(self) -> bool: ...
    @property
    def v(self) -> float: ...
    @property
    def omega(self) -> float: ...
    def __iter__(self) -> Iterator[float]: ...

@final
class Planner:
    """The sampling planner with its robot model: immutable, shareable between threads."""

    def __new__(
        cls, limits: RobotLimits | None = None, config: PlannerConfig | None = None, dt: float = ...
    ) -> Planner: ...
    @property
    def limits(self) -> RobotLimits: ...
    @property
    def config(self) -> PlannerConfig: ...
    @property
    def dt(self) -> float: ...
    @property
    def horizon(self) -> int: ...
    @property
    def drive(self) -> DiffDrive: ...
    def plan(
        self,
        state: RobotState | tuple[float, float, float],
        predicted: npt.ArrayLike,
        goal: Goal | tuple[float, float, float],
        previous: Command | tuple[float, float] | None = None,
        goal_step: int | None = None,
    ) -> Plan: ...
    def rollout(
        self,
        state: RobotState | tuple[float, float, float],
        target: Command | tuple[float, float],
        previous: Command | tuple[float, float] | None = None,
        hold: int | None = None,
    ) -> npt.NDArray[np.float64]: ...
