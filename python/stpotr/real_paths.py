"""Follow-ahead on people's own recorded paths (`stpotr demo --real`).

The steered demo (`stpotr.sim.real_scenarios`) bends one gait cycle along hand-made curves. Here
every recording with sustained walking is cut into 20 s episodes along its own path, unbent and
at 1x: people speed up, stop, hesitate and turn as they did. Each episode runs from the four robot
starts with every method, with and without observation noise, on a robot that can keep up
(`FAST_BASE`). Beside the LBGP reward: time in the follow zone, distance and bearing percentiles,
collisions, near misses, infeasible planner steps, the share of time behind the person; and where
STPOTR's reward is lost (`loss_split`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from . import follow, sim
from .skeleton import N_IN, N_OUT, RATE

Array = np.ndarray

METHODS = ("stpotr", "no-prediction", "constant-velocity", "fitted-velocity", "oracle")
EPISODE_S = 20.0  # s of control per episode
# A segment walks "sustainedly" when its hip moves at >= WALKING_SPEED over at least this share
# of its frames (speed over 1 s, ground plane).
WALKING_SPEED = 0.5  # m/s
MIN_WALKING_SHARE = 0.5
# The held-out recordings that walk: LAFAN1's two takes (CC BY-NC-ND: evaluation only, never drawn
# in committed pictures) and the permissive walk the bundled default never trained on. The other
# permissive walks are the default's training data.
RECORDINGS = ("deepmimic/0walk_forward", "lafan1/test", "lafan1/test2")
PERMISSIVE = ("deepmimic/",)  # prefixes whose episodes may be drawn in committed pictures
NOISES = (0.0, 0.01, 0.03)  # m, Gaussian per coordinate on the observed frames

# A robot that keeps up with people at 1.0-1.5 m/s: a fast differential-drive base (Clearpath
# Jackal-class: about 2 m/s top speed), derated to 1.8 m/s. The default `RobotLimits` is a
# TurtleBot2-class base (0.8 m/s), which falls behind any brisk walker whatever it predicts.
FAST_BASE = follow.RobotLimits(
    v_max=1.8, v_min=-0.3, omega_max=2.5, accel_max=1.5, alpha_max=3.0, radius=0.25
)


def walking_share(joints: Array, rate: float = RATE) -> float:
    """The share of frames whose hip moves at >= WALKING_SPEED (ground plane, over 1 s)."""
    k = max(1, round(rate))
    hip = joints[:, 0, :2]
    if len(hip) <= k:
        return 0.0
    speed = np.linalg.norm(hip[k:] - hip[:-k], axis=-1) * rate / k
    return float(np.mean(speed >= WALKING_SPEED))


def episodes_from(
    recording: str,
    seconds: float = EPISODE_S,
    window: sim.Window = (N_IN, N_OUT),
    cache_dir: str | None = None,
) -> list[sim.Scenario]:
    """Consecutive episodes of `seconds` of control (plus the model's window) along the
    recording's own path at 10 Hz and 1x, those that walk sustainedly (`walking_share`).
    A looping clip (DeepMimic) is tiled along its own path first."""
    from . import data
    from .data import resample_phases

    rec = data.load_recording(recording, cache_dir)
    n_in, n_out = window
    length = round(seconds * RATE) + n_in + n_out
    joints = rec.joints
    if recording.startswith("deepmimic/"):
        joints = data.tile_loop(joints, int(math.ceil(length * rec.fps / RATE)) + 2)
    tenhz = resample_phases(joints, rec.fps, RATE)[0] if rec.fps != RATE else joints
    out = []
    for i, start in enumerate(range(0, len(tenhz) - length + 1, length)):
        seg = np.ascontiguousarray(tenhz[start : start + length], dtype=np.float64)
        if walking_share(seg) >= MIN_WALKING_SHARE:
            source = f"{recording} ({rec.licence}), {start / RATE:.0f}-{(start + length) / RATE:.0f} s"
            out.append(sim.Scenario(f"{recording}#{i}", seg, source))
    return out


@dataclass
class RealStudy:
    """One noise level: the episodes of every method and start, and the loss split."""

    noise: float
    study: sim.Study
    split: dict[str, float]


def perfect_tracking_reward(
    scenario: sim.Scenario, method: str, study: sim.Study, skip: int
) -> tuple[float, int]:
    """The reward of a robot that is, at every step, exactly where the method's goal of n_out - 1
    steps earlier put it (the goal is placed for the human n_out frames ahead): the method's
    prediction with a perfect planner and drive. Summed over the steps from `skip` on; and
    their count."""
    cfg = study.config
    n_in, n_out = study.window
    truth, observed = scenario.joints, study.observed[scenario.name]
    predicted = study.predictions[(scenario.name, method)]
    headings = sim.true_headings(truth)
    steps = sim.control_steps(len(truth), study.window)
    goals: list[follow.Goal] = []
    prev: float | None = None
    total, count = 0.0, 0
    offset = cfg.bearing_offset_deg()
    for n, t in enumerate(steps):
        goal, _ = sim.goal_at(cfg, observed, predicted, n, t, n_in, prev)
        prev = goal.theta
        goals.append(goal)
        if n < skip:
            continue
        g = goals[n - (n_out - 1)]
        hx, hy, hh = float(truth[t + 1, 0, 0]), float(truth[t + 1, 0, 1]), float(headings[t + 1])
        total += sim.lbgp_reward(*sim.distance_bearing(g.x - hx, g.y - hy, hh, offset))
        count += 1
    return total, count


def loss_split(study: sim.Study, method: str = "stpotr") -> dict[str, float]:
    """Where `method`'s reward is lost against the ideal (the true future executed perfectly), over
    the steps from n_out - 1 on of every episode (the first goal a perfect robot can reach), two
    ways:

    - through the planner: ideal - oracle (what the planner and drive lose even with the true
      future), then oracle - method (what the prediction loses through the same planner);
    - executed literally: ideal - method executed perfectly (`perfect_tracking_reward`: the robot
      always where the goal of 1.9 s before put it), then the planner's part as the rest.

    Perfect execution does not depend on the robot's start: it counts once per start, as the
    planner's episodes do."""
    skip = study.window[1] - 1
    starts = len({e.start for e in study.episodes})
    perfect = {}
    for m in (method, "oracle"):
        perfect[m] = starts * sum(
            perfect_tracking_reward(sc, m, study, skip)[0] for sc in study.scenarios.values()
        )
    actual = {
        m: sum(
            sum(e.rewards[skip:]) + (sim.COLLISION_PENALTY if e.collided else 0.0)
            for e in study.episodes
            if e.method == m
        )
        for m in (method, "oracle")
    }
    return {
        "ideal": perfect["oracle"],
        "oracle": actual["oracle"],
        method: actual[method],
        f"{method}_executed_literally": perfect[method],
        "planner_loss": perfect["oracle"] - actual["oracle"],
        "prediction_loss_through_planner": actual["oracle"] - actual[method],
        "prediction_loss_literally": perfect["oracle"] - perfect[method],
        "steps_from": float(skip),
    }


def run(
    predictor: Any,
    recordings: Sequence[str] = RECORDINGS,
    noises: Sequence[float] = NOISES,
    limits: follow.RobotLimits = FAST_BASE,
    seconds: float = EPISODE_S,
    methods: Sequence[str] = METHODS,
    seed: int = 0,
) -> list[RealStudy]:
    window = sim.window_of(predictor)
    scenarios = [sc for r in recordings for sc in episodes_from(r, seconds, window)]
    if not scenarios:
        raise ValueError(f"no episode of {seconds} s with sustained walking in {list(recordings)}")
    out = []
    for noise in noises:
        cfg = replace(sim.SimConfig(noise=noise, seed=seed), limits=limits)
        label = f"follow_real: own paths, 1x, {len(scenarios)} episodes, noise {noise} m"
        study = sim.run_study(scenarios, methods, cfg=cfg, predictor=predictor, label=label)
        out.append(RealStudy(noise, study, loss_split(study)))
    return out


def drawable(study: sim.Study) -> sim.Study:
    """The study's episodes of permissive recordings only (what committed pictures may show)."""
    keep = {n for n, sc in study.scenarios.items() if n.startswith(PERMISSIVE)}
    return replace(
        study,
        episodes=[e for e in study.episodes if e.scenario in keep],
        scenarios={n: sc for n, sc in study.scenarios.items() if n in keep},
    )


TOTAL_ROWS = (
    ("reward", "{:.1f}", "**total reward**"),
    ("collisions", "{:.0f}", "collisions"),
    ("near_misses", "{:.0f}", "near-miss steps (< 0.5 m)"),
    ("infeasible_steps", "{:.0f}", "infeasible planner steps"),
    ("time_in_zone", "{:.2f}", "time in zone"),
    ("behind", "{:.2f}", "time behind the person"),
    ("distance_mean", "{:.2f}", "mean distance (m)"),
    ("bearing_abs_mean", "{:.1f}", "mean abs bearing (deg)"),
)


def totals_table(studies: Sequence[RealStudy]) -> str:
    methods = list(dict.fromkeys(e.method for e in studies[0].study.episodes))
    lines = ["| noise | | " + " | ".join(methods) + " |", "|---|---|" + "---:|" * len(methods)]
    for rs in studies:
        tot = rs.study.totals()
        for key, fmt, name in TOTAL_ROWS:
            cells = " | ".join(fmt.format(tot[m][key]) for m in methods)
            lines.append(f"| {rs.noise * 100:g} cm | {name} | {cells} |")
    return "\n".join(lines)


def split_table(studies: Sequence[RealStudy]) -> str:
    lines = [
        "| noise | ideal | oracle (planner) | stpotr (planner) | stpotr executed literally | "
        "planner loss (ideal - oracle) | prediction loss through the planner (oracle - stpotr) | "
        "prediction loss executed literally (ideal - literal) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for rs in studies:
        s = rs.split
        lines.append(
            f"| {rs.noise * 100:g} cm | {s['ideal']:.1f} | {s['oracle']:.1f} | {s['stpotr']:.1f} | "
            f"{s['stpotr_executed_literally']:.1f} | {s['planner_loss']:.1f} | "
            f"{s['prediction_loss_through_planner']:.1f} | {s['prediction_loss_literally']:.1f} |"
        )
    return "\n".join(lines)


def by_recording(study: sim.Study) -> str:
    """Total reward per recording and method."""
    methods = list(dict.fromkeys(e.method for e in study.episodes))
    recs = list(dict.fromkeys(e.scenario.split("#")[0] for e in study.episodes))
    lines = ["| recording | episodes | " + " | ".join(methods) + " |", "|---|---:|" + "---:|" * len(methods)]
    for r in recs:
        eps = [e for e in study.episodes if e.scenario.split("#")[0] == r]
        n = len({e.scenario for e in eps})
        cells = " | ".join(f"{sum(e.total for e in eps if e.method == m):.1f}" for m in methods)
        lines.append(f"| `{r}` | {n} | {cells} |")
    return "\n".join(lines)


def study_json(rs: RealStudy) -> dict[str, Any]:
    return {"noise": rs.noise, "loss_split": rs.split, **sim.study_json(rs.study)}


__all__ = [
    "EPISODE_S",
    "FAST_BASE",
    "METHODS",
    "NOISES",
    "RECORDINGS",
    "RealStudy",
    "by_recording",
    "drawable",
    "episodes_from",
    "loss_split",
    "perfect_tracking_reward",
    "run",
    "split_table",
    "study_json",
    "totals_table",
    "walking_share",
]
