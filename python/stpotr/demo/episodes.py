"""One closed-loop episode at 10 Hz: the goal, the receding-horizon controller and the
drive, scored against the truth every step; and the clairvoyant bound of an episode."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .. import follow
from ..skeleton import DT, N_IN, N_OUT
from .methods import CLAIRVOYANT, Window, control_steps
from .paths import Scenario
from .reward import (
    COLLISION_DISTANCE,
    COLLISION_PENALTY,
    END_DISTANCE,
    NEAR_MISS_DISTANCE,
    distance_bearing,
    in_zone,
    lbgp_reward,
)

Array = npt.NDArray[np.float64]

STARTS = ("left", "right", "front", "behind")
# Bearing of each start in the human's frame at the first control step (degrees, 0 = ahead).
START_BEARING = {"front": 0.0, "left": 90.0, "behind": 180.0, "right": -90.0}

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
    """Goal placement, robot, controller and scenario settings shared by every method."""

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
    control: follow.ControllerConfig = field(default_factory=follow.ControllerConfig)
    clairvoyant: follow.ControllerConfig = field(default_factory=clairvoyant_config)

    def controller_config(self, base: follow.ControllerConfig | None = None) -> follow.ControllerConfig:
        """``control`` (or ``base``) with this config's follow pose: distance, speed gain, band
        and the mode's bearing."""
        return follow.controller_config_for(self.goal_config(-1), self.control if base is None else base)

    def controller(self, method: str) -> follow.Controller:
        """What drives a method's robot: the receding-horizon controller (the clairvoyant
        reference its own)."""
        base = self.clairvoyant if method == CLAIRVOYANT else None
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
) -> follow.Goal:
    """The goal of control step ``n`` (frame ``t``)."""
    if predicted is None:
        # LBGP's naive baseline: the goal ahead of the human as seen now, the human standing still.
        seen = observed[t - n_in + 1 : t + 1]
        return cfg.goal_config(-1).goal(seen, previous_heading, step_offset=1 - n_in)
    return cfg.goal_config(cfg.goal_frame).goal(predicted[n], previous_heading)


def run_episode(
    scenario: Scenario,
    start: str,
    method: str,
    cfg: SimConfig,
    predicted: Array | None,
    observed: Array,
    controller: follow.Controller | None = None,
    headings: Array | None = None,
    window: Window = (N_IN, N_OUT),
    others: Sequence[tuple[Array | None, Array]] = (),
) -> Episode:
    """One episode: ``predicted`` from :func:`predictions` (None for no-prediction); ``others``:
    each bystander's (predicted, observed), kept clear of by the receding-horizon controller."""
    truth = scenario.joints
    controller = controller or cfg.controller(method)
    headings = true_headings(truth) if headings is None else headings
    steps = control_steps(len(truth), window)
    n_in = window[0]
    ep, state = _begin(scenario, start, method, cfg, headings, steps)
    cmd = follow.Command()
    prev_heading: float | None = None
    offset = cfg.bearing_offset_deg()
    warm: follow.Solution | None = None
    for n, t in enumerate(steps):
        goal = goal_at(cfg, observed, predicted, n, t, n_in, prev_heading)
        # No prediction: the person as seen now, standing still.
        person = observed[t : t + 1] if predicted is None else predicted[n]
        tracks = [
            observed_o[t : t + 1, 0, :2] if pred_o is None else pred_o[n] for pred_o, observed_o in others
        ]
        seen = [observed, *(o for _, o in others)]
        now = np.stack([follow.now_of(o[: t + 1], cfg.now_velocity_frames) for o in seen])
        plan = warm = controller.control(
            state,
            person,
            cmd,
            others=tracks,
            now=now,
            previous_heading=prev_heading,
            warm=warm,
        )
        prev_heading = goal.theta
        ep.infeasible_steps += not plan.feasible
        state, cmd = controller.drive.step(state, cmd, plan.command)
        ep.goals.append(goal.as_tuple())
        if _scored(ep, scenario, headings, t, state, cmd, offset):
            break
    return ep


def _begin(
    scenario: Scenario, start: str, method: str, cfg: SimConfig, headings: Array, steps: range
) -> tuple[Episode, follow.RobotState]:
    """An episode's record at its first control step, and the robot's state there."""
    truth, t0 = scenario.joints, steps.start
    ep = Episode(scenario.name, start, method, first_frame=t0)
    state = start_state(truth[t0, 0, :2], float(headings[t0]), start, cfg.start_distance)
    ep.robot.append(state.as_tuple())
    ep.human.append((float(truth[t0, 0, 0]), float(truth[t0, 0, 1]), float(headings[t0])))
    return ep, state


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
    ``clairvoyant_bound``: collisions forbidden, and no gain from ending an episode early); the
    best of them, driven and scored as every episode is."""
    from .._core import clairvoyant_bound as optimise

    truth = scenario.joints
    steps = control_steps(len(truth), window)
    after = np.asarray(steps) + 1
    drive = follow.DiffDrive(cfg.limits, DT)
    ep, state = _begin(scenario, start, CLAIRVOYANT, cfg, headings, steps)
    best: tuple[float, Array] | None = None
    for run in online:
        init = np.zeros((len(after), 2))
        init[: len(run.commands)] = np.asarray(run.commands, dtype=np.float64).reshape(-1, 2)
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
    cmd = follow.Command()
    offset = cfg.bearing_offset_deg()
    for n, t in enumerate(steps):
        state, cmd = drive.step(state, cmd, (float(commands[n, 0]), float(commands[n, 1])))
        ep.goals.append(online[0].goals[min(n, len(online[0].goals) - 1)])
        if _scored(ep, scenario, headings, t, state, cmd, offset):
            break
    return ep
