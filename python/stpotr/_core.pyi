"""Type stubs for the Rust extension `stpotr._core` (checked with mypy.stubtest)."""

from collections.abc import Iterator
from typing import Final, Literal, Self, TypeAlias, final

import numpy as np
import numpy.typing as npt
from typing_extensions import disjoint_base

__all__ = [
    "MAX_COORDINATE",
    "MAX_HIP_SPEED",
    "MAX_THREADS",
    "NOW_VELOCITY_FRAMES",
    "Model",
    "Command",
    "Controller",
    "ControllerConfig",
    "DiffDrive",
    "FollowStep",
    "FrameRefused",
    "Goal",
    "GoalConfig",
    "Pushed",
    "RobotLimits",
    "RobotState",
    "Solution",
    "Tracker",
    "TrackerConfig",
    "WeightsError",
    "__version__",
    "clairvoyant_bound",
    "diff_drive_step",
    "follow_step",
    "goal_pose",
    "heading",
    "heading_with_source",
    "in_zone",
    "kernels",
    "lbgp_reward",
    "now_of",
]
__version__: str
MAX_THREADS: int
MAX_COORDINATE: float
# m/s: a hip predicted farther from the last observed one than this x its frame's time: ValueError.
MAX_HIP_SPEED: float
# Frames of observed history a person's velocity now is measured over (0.5 s at 10 Hz).
NOW_VELOCITY_FRAMES: int

def kernels() -> str:
    """The instruction set the weight products run on: `avx512f`, `avx2+fma` or `portable`."""

class WeightsError(ValueError):
    """The weights file is not a valid stpotr model (truncated, corrupt, or not matching its config)."""

class FrameRefused(ValueError):
    """A tracker refused a frame it cannot use (the hip lost, too many joints missing, coordinates
    out of range); the buffer is as it was."""

_Precision: TypeAlias = Literal["f32", "bf16", "f16", "int8"]

@final
class Model:
    """A loaded model: immutable, shareable between threads."""

    # threads: 1 .. MAX_THREADS, default 1.
    @staticmethod
    def load(path: str, threads: int = ..., precision: _Precision = "f32") -> Model: ...
    @staticmethod
    def from_bytes(data: bytes, threads: int = ..., precision: _Precision = "f32") -> Model: ...
    threads: Final[int]
    precision: Final[_Precision]
    history_frames: Final[int]
    n_out: Final[int]
    config_json: Final[str]
    metadata: Final[dict[str, str]]
    has_spread: Final[bool]
    def predict(self, history: npt.ArrayLike) -> npt.NDArray[np.float64]: ...
    def predict_spread(
        self, history: npt.ArrayLike
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(hip_cov (..., N, 2, 2), joint_spread (..., N, 17), facing_spread (..., N))."""
    def predict_with_spread(
        self, history: npt.ArrayLike
    ) -> tuple[
        npt.NDArray[np.float64],
        tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]],
    ]:
        """`predict` and `predict_spread` in one call."""
    def spread_radius(self, what: str, level: float) -> npt.NDArray[np.float64]: ...

# Follow-ahead (src/follow, bound in src/python/follow/), re-exported by stpotr.follow. Every
# default is the Rust `Default` (written `...` here; `RobotLimits()` etc. show the values).

@final
class RobotState:
    """Robot pose on the ground plane: position (m) and heading `theta` (rad, 0 = facing +x)."""

    def __new__(cls, x: float, y: float, theta: float) -> RobotState: ...
    x: Final[float]
    y: Final[float]
    theta: Final[float]
    def as_tuple(self) -> tuple[float, float, float]: ...
    def __iter__(self) -> Iterator[float]: ...
    def __reduce__(self) -> tuple[type[RobotState], tuple[float, float, float]]: ...

@final
class Command:
    """Forward speed `v` (m/s) and turn rate `omega` (rad/s). Unpacks as `v, omega = command`."""

    def __new__(cls, v: float = 0.0, omega: float = 0.0) -> Command: ...
    v: Final[float]
    omega: Final[float]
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
    v_max: Final[float]
    v_min: Final[float]
    omega_max: Final[float]
    accel_max: Final[float]
    alpha_max: Final[float]
    radius: Final[float]
    def as_dict(self) -> dict[str, float]: ...
    def __reduce__(self) -> tuple[type[RobotLimits], tuple[float, ...]]: ...

@final
class DiffDrive:
    """The robot model: limits and control period. `step` limits the command, then moves exactly."""

    def __new__(cls, limits: RobotLimits | None = None, dt: float = ...) -> DiffDrive: ...
    limits: Final[RobotLimits]
    dt: Final[float]
    def limit(
        self, previous: Command | tuple[float, float], desired: Command | tuple[float, float]
    ) -> Command: ...
    def step(
        self,
        state: RobotState | tuple[float, float, float],
        previous: Command | tuple[float, float],
        desired: Command | tuple[float, float],
    ) -> tuple[RobotState, Command]: ...

def clairvoyant_bound(
    drive: DiffDrive,
    start: RobotState | tuple[float, float, float],
    hips: npt.ArrayLike,
    headings: npt.ArrayLike,
    others: list[npt.ArrayLike],
    init: npt.ArrayLike,
    *,
    bearing_deg: float,
    collision: float,
    end: float,
    penalty: float,
    seed: int = 0,
) -> tuple[npt.NDArray[np.float64], float]:
    """One episode's robot commands optimised offline with everyone's whole future known."""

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
    distance: Final[float]
    mode: Final[str | float]
    frame: Final[int]
    speed_gain: Final[float]
    min_distance: Final[float]
    max_distance: Final[float]
    min_hip_width: Final[float]
    min_speed: Final[float]
    dt: Final[float]
    def goal(
        self, joints: npt.ArrayLike, previous_heading: float | None = None, *, step_offset: int = ...
    ) -> Goal: ...

@final
class Goal:
    """A goal pose and what it was made from (`step`: the control step it is meant for)."""

    x: Final[float]
    y: Final[float]
    theta: Final[float]
    human_x: Final[float]
    human_y: Final[float]
    speed: Final[float]
    distance: Final[float]
    frame: Final[int]
    step: Final[int]
    heading_source: Final[str]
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
    step_offset: int = ...,  # 1: joints[0] is the next control step
    min_hip_width: float = ...,
    min_speed: float = ...,
    dt: float = ...,
) -> Goal:
    """The goal pose around the human of ``joints[frame]`` ((T, 17, 3), e.g. a prediction)."""

@final
class ControllerConfig:
    """Horizon, sampling and per-step costs of the MPPI follow-ahead controller."""

    def __new__(
        cls,
        horizon: int = ...,
        samples: int = ...,
        iterations: int = ...,
        knot_every: int = ...,
        sigma_v: float = ...,
        sigma_omega: float = ...,
        temperature: float = ...,
        distance: float = ...,
        speed_gain: float = ...,
        min_distance: float = ...,
        max_distance: float = ...,
        bearing: float = ...,
        w_distance: float = ...,
        w_bearing: float = ...,
        w_reward: float = ...,
        w_heading: float = ...,
        w_smooth: float = ...,
        w_clearance: float = ...,
        discount: float = ...,
        min_clearance: float = ...,
        safe_clearance: float = ...,
        clearance_growth: float = ...,
        now_steps: int = ...,
        now_accel: float = ...,
        w_now: float = ...,
        seed: int = ...,
        threads: int = ...,
    ) -> ControllerConfig: ...
    horizon: Final[int]
    samples: Final[int]
    iterations: Final[int]
    knot_every: Final[int]
    sigma_v: Final[float]
    sigma_omega: Final[float]
    temperature: Final[float]
    distance: Final[float]
    speed_gain: Final[float]
    min_distance: Final[float]
    max_distance: Final[float]
    bearing: Final[float]
    w_distance: Final[float]
    w_bearing: Final[float]
    w_reward: Final[float]
    w_heading: Final[float]
    w_smooth: Final[float]
    w_clearance: Final[float]
    discount: Final[float]
    min_clearance: Final[float]
    safe_clearance: Final[float]
    clearance_growth: Final[float]
    now_steps: Final[int]
    now_accel: Final[float]
    w_now: Final[float]
    seed: Final[int]
    threads: Final[int]
    def as_dict(self) -> dict[str, float | int | bool]: ...
    def __reduce__(self) -> tuple[type[ControllerConfig], tuple[float | int | bool, ...]]: ...

@final
class Solution:
    """The controller's answer; unpacks as `v, omega = solution`."""

    command: Final[Command]
    v: Final[float]
    omega: Final[float]
    commands: Final[npt.NDArray[np.float64]]
    path: Final[npt.NDArray[np.float64]]
    cost: Final[float]
    min_clearance: Final[float]
    feasible: Final[bool]
    def __iter__(self) -> Iterator[float]: ...

@final
class Controller:
    """Receding-horizon follow-ahead (MPPI): immutable, shareable between threads."""

    def __new__(
        cls, limits: RobotLimits | None = None, config: ControllerConfig | None = None, dt: float = ...
    ) -> Controller: ...
    limits: Final[RobotLimits]
    config: Final[ControllerConfig]
    dt: Final[float]
    horizon: Final[int]
    drive: Final[DiffDrive]
    def control(
        self,
        state: RobotState | tuple[float, float, float],
        predicted: npt.ArrayLike,
        previous: Command | tuple[float, float] | None = None,
        *,
        others: list[npt.ArrayLike] = ...,
        now: npt.ArrayLike | None = None,
        previous_heading: float | None = None,
        warm: Solution | None = None,
        margins: list[npt.ArrayLike] | None = None,
    ) -> Solution: ...

def now_of(observed: npt.ArrayLike, frames: int = ..., dt: float = ...) -> npt.NDArray[np.float64]:
    """`(4,)`: the newest observed hip on the ground and its velocity over the last `frames` frames."""

@final
class FollowStep:
    """One control step's prediction, goal and controller answer (`follow_step`)."""

    joints: Final[npt.NDArray[np.float64]]
    goal: Final[Goal]
    solution: Final[Solution]
    hip_cov: Final[npt.NDArray[np.float64] | None]
    facing_spread: Final[npt.NDArray[np.float64] | None]

def follow_step(
    tracker: Tracker,
    model: Model,
    goal: GoalConfig,
    controller: Controller,
    state: RobotState | tuple[float, float, float],
    previous: Command | tuple[float, float] | None = None,
    *,
    others: list[npt.ArrayLike] = ...,
    others_now: npt.ArrayLike | None = None,
    warm: Solution | None = None,
) -> FollowStep:
    """The tracker's history, the model's prediction, the goal and the controller's answer."""

def lbgp_reward(distance: float, bearing_deg: float) -> float:
    """LBGP's per-step follow-ahead reward; in [-1, 1]."""

def in_zone(distance: float, bearing_deg: float) -> bool:
    """LBGP's bonus zone: 1-2 m away and within 25 degrees of the wanted bearing."""

@final
class TrackerConfig:
    """How the tracker treats gaps and missing joints."""

    def __new__(
        cls, max_gap: float = ..., min_confidence: float = ..., max_missing: int = ..., hold: float = ...
    ) -> TrackerConfig: ...
    max_gap: Final[float]
    min_confidence: Final[float]
    max_missing: Final[int]
    hold: Final[float]
    def as_dict(self) -> dict[str, float | int]: ...
    def __reduce__(self) -> tuple[type[TrackerConfig], tuple[float | int, ...]]: ...

@final
class Pushed:
    """What one accepted frame did."""

    restarted: Final[bool]
    filled: Final[int]

@disjoint_base
class Tracker:
    """Frames at any rate in, the model's history out (src/tracker.rs); `stpotr.Tracker` adds a
    model to it."""

    def __new__(cls, history_frames: int, dt: float = ..., config: TrackerConfig | None = None) -> Self: ...
    def push(self, t: float, joints: npt.ArrayLike, confidence: npt.ArrayLike | None = None) -> Pushed: ...
    def history(self) -> npt.NDArray[np.float64]: ...
    def reset(self) -> None: ...
    def __copy__(self) -> Self: ...
    def __deepcopy__(self, memo: object, /) -> Self: ...
    ready: Final[bool]
    buffered: Final[float]
    span: Final[float]
    last_time: Final[float | None]
    restarts: Final[int]
    history_frames: Final[int]
    dt: Final[float]
    config: Final[TrackerConfig]
    def __len__(self) -> int: ...
