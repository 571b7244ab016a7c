"""Closed-loop follow-ahead simulation at 10 Hz, scored with LBGP's reward (Nikdel et al., ICRA 2021).

The human is real 17-joint motion capture. ``walking_base`` takes a real walk: by default DeepMimic's
``walker/0walk_forward`` clip (zlib; the only continuous walking among the permissive recordings:
CMU 01_01/01_03 are jumps and climbing, the climbing takes crawl over boxes), tiled with its own
cycle offset and played at 0.6x (see ``walking_base``); LAFAN1 only when asked for. ``steer``
then bends that walk along a straight, S-shaped or U-shaped path: every frame is re-rotated about
its hip by the difference between the wanted heading and the take's own (smoothed) facing direction,
and the hip path is rebuilt from the take's own per-frame steps turned by that angle. The body
motion stays real; only the global path is bent. Then everything is resampled to 10 Hz.

Each control step: observe the model's last n_in frames (optionally with Gaussian pose-estimator
noise), predict 20 frames (by the method), place the goal, plan, move the robot. The human does
not react to the robot (as in LBGP), so the predictions of an episode are computed in one batch
up front: the same numbers as calling the predictor every step (the Rust core is
bit-deterministic in a batch).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from . import follow
from .skeleton import DT, N_IN, N_OUT, RATE

METHODS = ("stpotr", "no-prediction", "constant-velocity", "oracle")
# A method name with this suffix runs the earlier goal-and-planner pipeline (one goal 2 s ahead,
# `follow.Planner`) instead of the receding-horizon controller: the baseline row of each study.
PLANNER_SUFFIX = ":planner"
# The clairvoyant bound: the robot's whole path optimised offline, everyone's whole future known
# (`clairvoyant_bound`), from the controller's paths with the true future.
CLAIRVOYANT = "clairvoyant"
# `stpotr demo`'s rows: the methods, the clairvoyant bound and the planner baselines.
DEMO_METHODS = (*METHODS, CLAIRVOYANT, "stpotr" + PLANNER_SUFFIX, "oracle" + PLANNER_SUFFIX)
SHAPES = ("straight", "s-shape", "u-shape")
STARTS = ("left", "right", "front", "behind")
# Bearing of each start in the human's frame at the first control step (degrees, 0 = ahead).
START_BEARING = {"front": 0.0, "left": 90.0, "behind": 180.0, "right": -90.0}
COLLISION_DISTANCE = 0.3  # m: LBGP's collision distance
END_DISTANCE = 5.0  # m: the episode ends when the robot is farther than this
COLLISION_PENALTY = -0.5
NEAR_MISS_DISTANCE = 0.5  # m: closer than this is a near miss (reported, not penalised)

Array = npt.NDArray[np.float64]
T = TypeVar("T")


# ---------------------------------------------------------------------------------------------
# The reward


def lbgp_reward(d: float, theta_deg: float) -> float:
    """LBGP's per-step reward (d in m, theta in degrees):
    the core's, which the controller's cost weighs too."""
    return follow.lbgp_reward(d, theta_deg)


def in_zone(d: float, theta_deg: float) -> bool:
    """LBGP's bonus zone: 1-2 m away and within 25 degrees of the wanted bearing."""
    return follow.in_zone(d, theta_deg)


def wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def distance_bearing(dx: float, dy: float, heading: float, offset_deg: float) -> tuple[float, float]:
    """The robot's distance (m) from the human at offset (dx, dy) and its bearing (deg) from the
    wanted one (`offset_deg` from the human's heading, rad): what the reward scores."""
    return math.hypot(dx, dy), wrap_deg(math.degrees(math.atan2(dy, dx) - heading) - offset_deg)


# ---------------------------------------------------------------------------------------------
# Human paths from real motion capture


def _body_heading(joints: Array, fps: float, window_s: float = 0.5) -> Array:
    """Unwrapped facing direction (the hip line turned forward), averaged over +-window_s so the
    gait's hip swing cancels; defined when standing too, unlike the travel direction."""
    across = joints[:, 4, :2] - joints[:, 1, :2]
    h = np.unwrap(np.arctan2(-across[:, 0], across[:, 1]))
    w = max(1, round(window_s * fps))
    padded = np.concatenate([np.full(w, h[0]), h, np.full(w, h[-1])])
    kernel = np.ones(2 * w + 1) / (2 * w + 1)
    return np.convolve(padded, kernel, mode="valid")


def _rotate_about_hip(frame: Array, angle: float, new_hip_xy: Array) -> Array:
    c, s = math.cos(angle), math.sin(angle)
    rel = frame[:, :2] - frame[0, :2]
    out = frame.copy()
    out[:, 0] = new_hip_xy[0] + c * rel[:, 0] - s * rel[:, 1]
    out[:, 1] = new_hip_xy[1] + s * rel[:, 0] + c * rel[:, 1]
    return out


def wanted_heading(shape: str, t: Array) -> Array:
    """The path's heading (rad) over time (s), relative to its start."""
    if shape == "straight":
        return np.zeros_like(t)
    if shape == "s-shape":
        # Straight for 2 s, then one full sine period of +-55 degrees over 10 s: left, then right.
        u = np.clip((t - 2.0) / 10.0, 0.0, 1.0)
        return np.radians(55.0) * np.sin(2 * np.pi * u)
    if shape == "u-shape":
        # Straight for 3 s, a smooth 180-degree left turn over 6 s, then straight back.
        u = np.clip((t - 3.0) / 6.0, 0.0, 1.0)
        return np.pi * u * u * (3 - 2 * u)
    raise ValueError(f"shape must be one of {SHAPES}, got {shape!r}")


def steer(joints: Array, fps: float, shape: str) -> Array:
    """Bend a walk along ``shape``: each frame re-rotated about its hip, the hip path rebuilt from the
    walk's own steps turned by the same angle (see the module docstring)."""
    own = _body_heading(joints, fps)
    t = np.arange(len(joints)) / fps
    # The take's mean heading over its first second is the path's start direction.
    start = float(np.mean(own[: max(1, round(fps))]))
    return steer_along(joints, fps, start + wanted_heading(shape, t), own=own)


def steer_along(
    joints: Array, fps: float, heading: Array, step_scale: Array | None = None, own: Array | None = None
) -> Array:
    """The walk with its body facing ``heading`` (rad, per frame): each frame re-rotated about its
    hip by the difference to its own facing, the hip path rebuilt from the walk's own steps turned
    the same way and, with ``step_scale`` (per frame), lengthened or shortened."""
    hip = joints[:, 0]
    own = _body_heading(joints, fps) if own is None else own
    delta = heading - own
    scale = np.ones(len(joints)) if step_scale is None else step_scale
    out = np.empty_like(joints)
    pos = hip[0, :2].copy()
    for i in range(len(joints)):
        if i > 0:
            step = (hip[i, :2] - hip[i - 1, :2]) * scale[i - 1]
            c, s = math.cos(delta[i - 1]), math.sin(delta[i - 1])
            pos = pos + np.array([c * step[0] - s * step[1], s * step[0] + c * step[1]])
        out[i] = _rotate_about_hip(joints[i], float(delta[i]), pos)
    return out


@dataclass(frozen=True)
class Scenario:
    """A human path at 10 Hz: ``joints`` (T, 17, 3), world frame; ``others``: bystanders' joints
    on the same clock (each (T, 17, 3)), kept clear of but not followed."""

    name: str
    joints: Array
    source: str
    others: tuple[Array, ...] = ()


# The playback speed factors `walking_base` takes (1: the take's own speed).
PLAYBACK_RANGE = (0.1, 10.0)


def shortest_seconds(window: Window = (N_IN, N_OUT)) -> float:
    """The shortest human path (s) with a whole episode: one control step, with the model's
    n_in observed frames and the n_out true future frames it is scored against."""
    n_in, n_out = window
    return (n_in + n_out - 1) / RATE


def walking_base(
    recording: str = "deepmimic/0walk_forward", seconds: float = 18.0, playback: float = 0.6
) -> tuple[Array, float, str]:
    """A real walk of at least ``seconds`` (sim time) and its effective frame rate.

    Looping clips (DeepMimic) are tiled with their own cycle offset. ``playback`` < 1 plays the
    take slower: the permissive walking (DeepMimic's walker) goes 1 m/s, faster than a TurtleBot2's
    0.8 m/s, so by default it is played at 0.6x (0.6 m/s, LBGP's human speed): real poses, slower
    cadence.
    """
    from . import data

    low, high = PLAYBACK_RANGE
    if not (low <= playback <= high):
        raise ValueError(f"playback must be between {low:g} and {high:g}, got {playback}")
    if not (seconds > 0 and math.isfinite(seconds)):
        raise ValueError(f"seconds must be a finite number > 0, got {seconds}")
    rec = data.load_recording(recording)
    fps = rec.fps * playback
    need = int(math.ceil(seconds * fps)) + 1
    joints = rec.joints
    if recording.startswith("deepmimic/"):
        joints = data.tile_loop(joints, need)
    if len(joints) < need:
        raise ValueError(
            f"{recording} lasts {len(joints) / fps:.1f} s at playback {playback:g}, shorter than the "
            f"{seconds:g} s asked for"
        )
    return joints[:need], fps, f"{recording} ({rec.licence}) at {playback:g}x playback"


def scenario_from_walk(walk: Array, fps: float, shape: str, source: str) -> Scenario:
    from .data import resample_phases

    bent = steer(walk, fps, shape)
    joints = resample_phases(bent, fps, RATE)[0] if fps != RATE else bent
    return Scenario(shape, np.ascontiguousarray(joints, dtype=np.float64), f"{source}, steered {shape}")


def real_scenarios(
    recording: str = "deepmimic/0walk_forward", seconds: float = 18.0, playback: float = 0.6
) -> list[Scenario]:
    """Straight, S and U paths steered from a real recording's walking (needs ``stpotr fetch``)."""
    walk, fps, source = walking_base(recording, seconds, playback)
    return [scenario_from_walk(walk, fps, shape, source) for shape in SHAPES]


# ---------------------------------------------------------------------------------------------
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


def window_of(predictor: Any | None) -> Window:
    """The predictor's window, or the shipped configs' without one."""
    return (predictor.n_in, predictor.n_out) if predictor is not None else (N_IN, N_OUT)


def control_steps(n_frames: int, window: Window = (N_IN, N_OUT)) -> range:
    """Frame indices t at which the robot acts: n_in frames seen, n_out true future frames left."""
    n_in, n_out = window
    return range(n_in - 1, n_frames - n_out)


def base_method(method: str) -> str:
    """The predictor of a method name (without its planner suffix)."""
    return method.removesuffix(PLANNER_SUFFIX)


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
    method = base_method(method)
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
        from .metrics import constant_velocity

        return np.asarray(constant_velocity(hist, n_out), dtype=np.float64)
    if method == "fitted-velocity":
        from .metrics import fitted_velocity

        return np.asarray(fitted_velocity(hist, n_out), dtype=np.float64)
    if method == "stpotr":
        if predictor is None:
            raise ValueError("method 'stpotr' needs a predictor")
        return np.concatenate(
            [predictor.predict(hist[i : i + batch]).joints for i in range(0, len(hist), batch)]
        )
    raise ValueError(
        f"method must be one of {(*METHODS, 'fitted-velocity', CLAIRVOYANT)}, optionally with "
        f"{PLANNER_SUFFIX!r}, got {method!r}"
    )


# ---------------------------------------------------------------------------------------------
# Episodes


_GOAL = follow.GoalConfig()  # the goal placement's defaults are the Rust core's


def clairvoyant_config() -> follow.ControllerConfig:
    """The controller whose path (beside the default's with the true future) the clairvoyant
    bound starts from: the default's costs and horizon with four times the samples and twice the
    iterations (it knows the whole episode's future, and sees it as it is: the people's true
    positions, not their noisy observation)."""
    c = follow.ControllerConfig()
    return follow.replaced(c, samples=4 * c.samples, iterations=2 * c.iterations)


@dataclass(frozen=True)
class SimConfig:
    """Goal placement, robot, controller (or planner) and scenario settings shared by every method."""

    distance: float = _GOAL.distance
    mode: follow.Mode | float = "ahead"
    speed_gain: float = _GOAL.speed_gain
    min_distance: float = _GOAL.min_distance
    max_distance: float = _GOAL.max_distance
    goal_frame: int = -1  # which predicted frame the goal sits on (-1: the last, 2 s ahead)
    start_distance: float = 1.75
    # > 0: each person observed now moves on at their velocity over this many observed frames
    # (the controller keeps clear of that too, over its first steps); 0: held where they are.
    now_velocity_frames: int = follow.NOW_VELOCITY_FRAMES
    noise: float = 0.0
    seed: int = 0
    limits: follow.RobotLimits = field(default_factory=follow.RobotLimits)
    planner: follow.PlannerConfig = field(default_factory=follow.PlannerConfig)
    control: follow.ControllerConfig = field(default_factory=follow.ControllerConfig)
    clairvoyant: follow.ControllerConfig = field(default_factory=clairvoyant_config)

    def controller_config(self, base: follow.ControllerConfig | None = None) -> follow.ControllerConfig:
        """``control`` (or ``base``) with this config's follow pose: distance, speed gain, band
        and the mode's bearing."""
        return follow.controller_config_for(self.goal_config(-1), self.control if base is None else base)

    def controller(self, method: str) -> follow.Controller | follow.Planner:
        """What drives a method's robot: the receding-horizon controller (the clairvoyant
        reference its own), or for a method with the planner suffix the earlier planner."""
        if method.endswith(PLANNER_SUFFIX):
            return follow.Planner(self.limits, self.planner, DT)
        base = self.clairvoyant if base_method(method) == CLAIRVOYANT else None
        return follow.Controller(self.limits, self.controller_config(base), DT)

    def goal_config(self, frame: int) -> follow.GoalConfig:
        """The core's goal placement with these settings, on predicted frame ``frame``."""
        return follow.GoalConfig(
            self.distance,
            self.mode,
            frame=frame,
            speed_gain=self.speed_gain,
            min_distance=self.min_distance,
            max_distance=self.max_distance,
        )

    def bearing_offset_deg(self) -> float:
        """The bearing the goal mode wants: the reward measures theta from it."""
        return math.degrees(follow.bearing_of(self.mode))


@dataclass
class Episode:
    scenario: str
    start: str
    method: str
    rewards: list[float] = field(default_factory=list)
    distance: list[float] = field(default_factory=list)
    bearing: list[float] = field(default_factory=list)  # deg, from the wanted bearing
    behind: list[bool] = field(default_factory=list)  # the robot behind the human's shoulders' line
    robot: list[tuple[float, float, float]] = field(default_factory=list)
    human: list[tuple[float, float, float]] = field(default_factory=list)  # x, y, heading
    goals: list[tuple[float, float, float]] = field(default_factory=list)
    commands: list[tuple[float, float]] = field(default_factory=list)
    bystander: list[float] = field(default_factory=list)  # m to the nearest bystander, per step
    infeasible_steps: int = 0
    collided: bool = False
    ended: str = "path end"
    first_frame: int = 0

    @property
    def total(self) -> float:
        return float(sum(self.rewards)) + (COLLISION_PENALTY if self.collided else 0.0)

    def summary(self) -> dict[str, float]:
        d, b = np.asarray(self.distance), np.abs(np.asarray(self.bearing))
        zone = [in_zone(x, y) for x, y in zip(self.distance, self.bearing, strict=True)]
        return {
            "reward": self.total,
            "steps": float(len(self.rewards)),
            "distance_mean": float(d.mean()) if len(d) else math.nan,
            "distance_std": float(d.std()) if len(d) else math.nan,
            "bearing_abs_mean": float(b.mean()) if len(b) else math.nan,
            "bearing_abs_std": float(b.std()) if len(b) else math.nan,
            "time_in_zone": float(np.mean(zone)) if zone else 0.0,
            "min_distance": float(d.min()) if len(d) else math.nan,
            "collisions": float(self.collided),
            "infeasible_steps": float(self.infeasible_steps),
            "near_misses": float(np.sum(d < NEAR_MISS_DISTANCE)) if len(d) else 0.0,
            "bystander_near_misses": float(np.sum(np.asarray(self.bystander) < NEAR_MISS_DISTANCE)),
            "bystander_min_distance": float(min(self.bystander)) if self.bystander else math.nan,
            "behind": float(np.mean(self.behind)) if self.behind else 0.0,
            **{f"distance_p{q}": float(np.percentile(d, q)) if len(d) else math.nan for q in (10, 50, 90)},
            **{f"bearing_abs_p{q}": float(np.percentile(b, q)) if len(b) else math.nan for q in (50, 90)},
        }


def true_headings(truth: Array) -> Array:
    """The human's heading at every frame (hip line, with the fallbacks of ``follow.heading``)."""
    out = np.empty(len(truth))
    prev: float | None = None
    for i in range(len(truth)):
        prev = follow.heading(truth[max(0, i - 1) : i + 1], -1, prev)
        out[i] = prev
    return out


def start_state(human_xy: Array, heading: float, start: str, distance: float) -> follow.RobotState:
    """The robot ``distance`` from the human at the start's bearing, facing the human's way."""
    if start not in START_BEARING:
        raise ValueError(f"start must be one of {STARTS}, got {start!r}")
    a = heading + math.radians(START_BEARING[start])
    return follow.RobotState(
        float(human_xy[0] + distance * math.cos(a)), float(human_xy[1] + distance * math.sin(a)), heading
    )


def goal_at(
    cfg: SimConfig,
    observed: Array,
    predicted: Array | None,
    n: int,
    t: int,
    n_in: int,
    previous_heading: float | None,
) -> tuple[follow.Goal, Array]:
    """The goal of control step ``n`` (frame ``t``) and the human positions the planner avoids."""
    if predicted is None:
        # LBGP's naive baseline: the goal ahead of the human as seen now, the human standing still.
        seen = observed[t - n_in + 1 : t + 1]
        goal = cfg.goal_config(-1).goal(seen, previous_heading, step_offset=1 - n_in)
        return goal, seen[-1:, 0, :2]
    return cfg.goal_config(cfg.goal_frame).goal(predicted[n], previous_heading), predicted[n][:, 0, :2]


def run_episode(
    scenario: Scenario,
    start: str,
    method: str,
    cfg: SimConfig,
    predicted: Array | None,
    observed: Array,
    planner: follow.Planner | follow.Controller | None = None,
    headings: Array | None = None,
    window: Window = (N_IN, N_OUT),
    others: Sequence[tuple[Array | None, Array]] = (),
) -> Episode:
    """One episode: ``predicted`` from :func:`predictions` (None for no-prediction); ``others``:
    each bystander's (predicted, observed), kept clear of by the receding-horizon controller.

    ``planner`` is a ``follow.Controller`` (receding horizon) or, for a method with the planner
    suffix, a ``follow.Planner`` (one goal, the earlier pipeline)."""
    truth = scenario.joints
    planner = planner or cfg.controller(method)
    headings = true_headings(truth) if headings is None else headings
    steps = control_steps(len(truth), window)
    n_in = window[0]
    ep = Episode(scenario.name, start, method, first_frame=steps.start)
    t0 = steps.start
    state = start_state(truth[t0, 0, :2], float(headings[t0]), start, cfg.start_distance)
    cmd = follow.Command()
    prev_heading: float | None = None
    offset = cfg.bearing_offset_deg()
    warm: follow.Solution | None = None
    ep.robot.append(state.as_tuple())
    ep.human.append((float(truth[t0, 0, 0]), float(truth[t0, 0, 1]), float(headings[t0])))
    for n, t in enumerate(steps):
        goal, humans = goal_at(cfg, observed, predicted, n, t, n_in, prev_heading)
        if isinstance(planner, follow.Planner):
            plan: follow.Plan | follow.Solution = planner.plan(state, humans, goal, previous=cmd)
        else:
            # No prediction: the person as seen now, standing still.
            person = observed[t : t + 1] if predicted is None else predicted[n]
            tracks = [
                observed_o[t : t + 1, 0, :2] if pred_o is None else pred_o[n] for pred_o, observed_o in others
            ]
            seen = [observed, *(o for _, o in others)]
            now = np.stack([follow.now_of(o[: t + 1], cfg.now_velocity_frames) for o in seen])
            plan = warm = planner.control(
                state, person, cmd, others=tracks, now=now, previous_heading=prev_heading, warm=warm
            )
        prev_heading = goal.theta
        ep.infeasible_steps += not plan.feasible
        state, cmd = planner.drive.step(state, cmd, plan.command)
        ep.goals.append(goal.as_tuple())
        if _scored(ep, scenario, headings, t, state, cmd, offset):
            break
    return ep


def _scored(
    ep: Episode, scenario: Scenario, headings: Array, t: int, state: follow.RobotState,
    cmd: follow.Command, offset: float,
) -> bool:  # fmt: skip
    """Scores the robot at ``state`` after the step from frame ``t`` against the truth at t + 1
    into ``ep``; True when the episode ends there (a collision, or too far)."""
    truth = scenario.joints
    hx, hy, hh = float(truth[t + 1, 0, 0]), float(truth[t + 1, 0, 1]), float(headings[t + 1])
    dx, dy = state.x - hx, state.y - hy
    d, bearing = distance_bearing(dx, dy, hh, offset)
    ep.rewards.append(lbgp_reward(d, bearing))
    ep.distance.append(d)
    ep.bearing.append(bearing)
    ep.behind.append(dx * math.cos(hh) + dy * math.sin(hh) < 0.0)  # behind the shoulders' line
    ep.robot.append(state.as_tuple())
    ep.human.append((hx, hy, hh))
    ep.commands.append(cmd.as_tuple())
    nearest = min(
        (math.hypot(state.x - o[t + 1, 0, 0], state.y - o[t + 1, 0, 1]) for o in scenario.others),
        default=math.inf,
    )
    if scenario.others:
        ep.bystander.append(nearest)
    if d < COLLISION_DISTANCE or nearest < COLLISION_DISTANCE:
        ep.collided, ep.ended = True, "collision"
        return True
    if d > END_DISTANCE:
        ep.ended = "too far"
        return True
    return False


def clairvoyant_bound(
    scenario: Scenario, start: str, cfg: SimConfig, online: Sequence[Episode], headings: Array, window: Window
) -> Episode:
    """The clairvoyant bound of one episode: each of the ``online`` episodes' robot paths (the
    receding-horizon controller's with the true future) optimised offline over the whole
    episode, everyone's whole future known, under the same drive (the core's
    ``clairvoyant_bound``); the best of them, driven and scored as every episode is. It earns at
    least what each of ``online`` earned."""
    from ._core import clairvoyant_bound as optimise

    truth = scenario.joints
    steps = control_steps(len(truth), window)
    after = np.asarray(steps) + 1
    drive = follow.DiffDrive(cfg.limits, DT)
    t0 = steps.start
    state = start_state(truth[t0, 0, :2], float(headings[t0]), start, cfg.start_distance)
    best: tuple[float, Array] | None = None
    for ep in online:
        init = np.zeros((len(after), 2))
        init[: len(ep.commands)] = np.asarray(ep.commands, dtype=np.float64).reshape(-1, 2)
        commands, total = optimise(
            drive, state, truth[after, 0, :2], headings[after], [o[after, 0, :2] for o in scenario.others],
            init, bearing_deg=cfg.bearing_offset_deg(), collision=COLLISION_DISTANCE, end=END_DISTANCE,
            penalty=COLLISION_PENALTY,
        )  # fmt: skip
        if best is None or total > best[0]:
            best = (total, commands)
    if best is None:
        raise ValueError("clairvoyant_bound needs at least one episode to start from")
    commands = best[1]
    ep = Episode(scenario.name, start, CLAIRVOYANT, first_frame=t0)
    ep.robot.append(state.as_tuple())
    ep.human.append((float(truth[t0, 0, 0]), float(truth[t0, 0, 1]), float(headings[t0])))
    cmd = follow.Command()
    offset = cfg.bearing_offset_deg()
    for n, t in enumerate(steps):
        state, cmd = drive.step(state, cmd, (float(commands[n, 0]), float(commands[n, 1])))
        ep.goals.append(online[0].goals[min(n, len(online[0].goals) - 1)])
        if _scored(ep, scenario, headings, t, state, cmd, offset):
            break
    return ep


# ---------------------------------------------------------------------------------------------
# A whole study


def progress(items: Sequence[T], desc: str = "") -> Iterator[T]:
    """A progress bar on stderr that fits the terminal, plain lines without one (`stpotr.progress`)."""
    from .progress import progress as bar_over

    yield from bar_over(items, desc)


@dataclass
class Study:
    """Every (scenario, start, method) episode of one configuration."""

    label: str
    config: SimConfig
    episodes: list[Episode]
    predictions: dict[tuple[str, str], Array | None]  # (scenario, method) -> predicted joints
    scenarios: dict[str, Scenario] = field(default_factory=dict)
    observed: dict[str, Array] = field(default_factory=dict)  # scenario -> observed joints
    window: Window = (N_IN, N_OUT)  # the model's (n_in, n_out)

    def wins(self, method: str = "oracle") -> float:
        """The share of (scenario, start) episodes in which `method` earns more than every
        predictor (the methods other than it, the clairvoyant bound and the planner rows)."""
        rivals = [
            m
            for m in dict.fromkeys(e.method for e in self.episodes)
            if m not in (method, CLAIRVOYANT) and not m.endswith(PLANNER_SUFFIX)
        ]
        by = {(e.scenario, e.start, e.method): e.total for e in self.episodes}
        keys = list(dict.fromkeys((e.scenario, e.start) for e in self.episodes))
        won = [all(by[(*k, method)] > by[(*k, r)] for r in rivals) for k in keys if (*k, method) in by]
        return float(np.mean(won)) if won else math.nan

    def totals(self) -> dict[str, dict[str, float]]:
        out: dict[str, dict[str, float]] = {}
        for m in dict.fromkeys(e.method for e in self.episodes):
            eps = [e for e in self.episodes if e.method == m]
            s = [e.summary() for e in eps]
            d = np.concatenate([e.distance for e in eps])
            b = np.concatenate([e.bearing for e in eps])
            out[m] = {
                "reward": float(sum(e.total for e in eps)),
                "collisions": float(sum(e.collided for e in eps)),
                "episodes": float(len(eps)),
                "distance_mean": float(np.mean([x["distance_mean"] for x in s])),
                "bearing_abs_mean": float(np.mean([x["bearing_abs_mean"] for x in s])),
                "time_in_zone": float(np.mean([x["time_in_zone"] for x in s])),
                "infeasible_steps": float(sum(x["infeasible_steps"] for x in s)),
                "near_misses": float(sum(x["near_misses"] for x in s)),
                "bystander_near_misses": float(sum(x["bystander_near_misses"] for x in s)),
                "behind": float(np.mean([x["behind"] for x in s])),
                # Pooled over every step of every episode.
                **{f"distance_p{q}": float(np.percentile(d, q)) for q in (10, 50, 90)},
                **{f"bearing_abs_p{q}": float(np.percentile(np.abs(b), q)) for q in (50, 90)},
            }
        return out


def run_study(
    scenarios: Sequence[Scenario],
    methods: Iterable[str] = METHODS,
    starts: Iterable[str] = STARTS,
    cfg: SimConfig | None = None,
    predictor: Any | None = None,
    label: str = "follow-ahead",
    show_progress: bool = True,
    reuse: dict[tuple[str, ...], Episode] | None = None,
) -> Study:
    """Every (scenario, start, method) episode. Bystanders (``Scenario.others``) are observed
    with their own noise and predicted by the same method as the person followed.

    The clairvoyant bound does not depend on the observation noise: given ``reuse`` (a dict
    shared between studies), its episodes are computed once per scenario, start, robot and
    controller and taken from there after."""
    cfg = cfg or SimConfig()
    methods, starts = list(methods), list(starts)
    controllers = {m: cfg.controller(m) for m in methods}
    window = window_of(predictor)
    episodes: list[Episode] = []
    preds: dict[tuple[str, str], Array | None] = {}
    jobs = [(s, st, m) for s in scenarios for st in starts for m in methods]
    cache: dict[str, tuple[Array, Array, list[Array]]] = {}
    others: dict[tuple[str, str], list[tuple[Array | None, Array]]] = {}
    it: Iterable[tuple[Scenario, str, str]] = progress(jobs, label) if show_progress else jobs
    for scenario, start, method in it:
        if scenario.name not in cache:
            seed = cfg.seed + sum(map(ord, scenario.name))
            cache[scenario.name] = (
                observations(scenario.joints, cfg.noise, seed),
                true_headings(scenario.joints),
                [observations(o, cfg.noise, seed + 1000 * (i + 1)) for i, o in enumerate(scenario.others)],
            )
        observed, headings, observed_others = cache[scenario.name]
        key = (scenario.name, method)
        if key not in preds:
            frames = cfg.clairvoyant.horizon
            preds[key] = predictions(method, scenario.joints, observed, predictor, clairvoyant_frames=frames)
            others[key] = [
                (predictions(method, o, oo, predictor, clairvoyant_frames=frames), oo)
                for o, oo in zip(scenario.others, observed_others, strict=True)
            ]
        if method == CLAIRVOYANT:
            # It sees the people as they are (no observation noise), so one run serves every noise.
            sig = (scenario.name, start, repr(cfg.limits), repr(cfg.controller_config(cfg.clairvoyant)))
            if reuse is not None and sig in reuse:
                episodes.append(reuse[sig])
                continue
            truths = [(p, o) for (p, _), o in zip(others[key], scenario.others, strict=True)]
            online = run_episode(
                scenario, start, method, cfg, preds[key], scenario.joints, controllers[method], headings,
                window, truths,
            )  # fmt: skip
            # The bound starts from it and from the default controller with the true future.
            oracle = predictions("oracle", scenario.joints, scenario.joints, predictor)
            told = [(predictions("oracle", o, o, predictor), o) for o in scenario.others]
            seen = run_episode(
                scenario, start, "oracle", cfg, oracle, scenario.joints, cfg.controller("oracle"), headings,
                window, told,
            )  # fmt: skip
            ep = clairvoyant_bound(scenario, start, cfg, [online, seen], headings, window)
            if reuse is not None:
                reuse[sig] = ep
            episodes.append(ep)
            continue
        episodes.append(
            run_episode(
                scenario,
                start,
                method,
                cfg,
                preds[key],
                observed,
                controllers[method],
                headings,
                window,
                others[key],
            )  # fmt: skip
        )
    observed_by_name = {name: obs for name, (obs, _, _) in cache.items()}
    return Study(label, cfg, episodes, preds, {s.name: s for s in scenarios}, observed_by_name, window)


def _plain(value: Any) -> Any:
    """A config field as JSON: the core's follow-ahead types by their fields."""
    return value.as_dict() if hasattr(value, "as_dict") else value


def study_json(study: Study) -> dict[str, Any]:
    return {
        "label": study.label,
        "config": {f.name: _plain(getattr(study.config, f.name)) for f in fields(study.config)},
        "totals": study.totals(),
        "episodes": [
            {"scenario": e.scenario, "start": e.start, "method": e.method, "ended": e.ended, **e.summary()}
            for e in study.episodes
        ],
    }


def markdown_table(study: Study) -> str:
    """Table 3 of the paper, our way: reward per (scenario, start) and method, then totals."""
    methods = list(dict.fromkeys(e.method for e in study.episodes))
    rows = list(dict.fromkeys((e.scenario, e.start) for e in study.episodes))
    by = {(e.scenario, e.start, e.method): e for e in study.episodes}
    lines = [
        f"### {study.label}",
        "",
        "| scenario | start | " + " | ".join(methods) + " |",
        "|---|---|" + "---:|" * len(methods),
    ]
    for sc, st in rows:
        cells = []
        for m in methods:
            e = by.get((sc, st, m))
            cells.append("" if e is None else f"{e.total:.1f}" + (" (C)" if e.collided else ""))
        lines.append(f"| {sc} | {st} | " + " | ".join(cells) + " |")
    tot = study.totals()
    for key, fmt, name in [
        ("reward", "{:.1f}", "**total reward**"),
        ("collisions", "{:.0f}", "collisions"),
        ("time_in_zone", "{:.2f}", "time in zone"),
        ("distance_mean", "{:.2f}", "mean distance (m)"),
        ("bearing_abs_mean", "{:.1f}", "mean abs bearing (deg)"),
    ]:
        lines.append(f"| {name} | | " + " | ".join(fmt.format(tot[m][key]) for m in methods) + " |")
    return "\n".join(lines)


def episode_details(study: Study) -> str:
    """Per-episode mean +- std of distance and bearing, collisions, time in the zone."""
    lines = [
        "| scenario | start | method | reward | distance (m) | abs bearing (deg) | in zone | collided |",
        "|---|---|---|---:|---:|---:|---:|---|",
    ]
    for e in study.episodes:
        s = e.summary()
        lines.append(
            f"| {e.scenario} | {e.start} | {e.method} | {s['reward']:.1f} | "
            f"{s['distance_mean']:.2f} +- {s['distance_std']:.2f} | "
            f"{s['bearing_abs_mean']:.1f} +- {s['bearing_abs_std']:.1f} | {s['time_in_zone']:.2f} | "
            f"{'yes' if e.collided else 'no'} |"
        )
    return "\n".join(lines)


def synthetic_scenario(joints: Array, name: str = "synthetic", fps: float = 30.0) -> Scenario:
    """A scenario from any (T, 17, 3) walk (e.g. ``training.dataset.synthetic_walk``), for tests."""
    from .data import resample_phases

    j = resample_phases(np.asarray(joints, dtype=np.float64), fps, RATE)[0] if fps != RATE else joints
    return Scenario(name, np.ascontiguousarray(j, dtype=np.float64), "synthetic")


__all__ = [
    "CLAIRVOYANT",
    "DEMO_METHODS",
    "METHODS",
    "PLANNER_SUFFIX",
    "PLAYBACK_RANGE",
    "SHAPES",
    "STARTS",
    "Episode",
    "Scenario",
    "SimConfig",
    "Study",
    "base_method",
    "clairvoyant_config",
    "control_steps",
    "distance_bearing",
    "episode_details",
    "goal_at",
    "in_zone",
    "lbgp_reward",
    "markdown_table",
    "observations",
    "predictions",
    "progress",
    "real_scenarios",
    "run_episode",
    "run_study",
    "scenario_from_walk",
    "shortest_seconds",
    "start_state",
    "steer",
    "study_json",
    "synthetic_scenario",
    "true_headings",
    "walking_base",
    "wanted_heading",
]
