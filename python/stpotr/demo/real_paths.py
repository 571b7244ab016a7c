"""Follow-ahead on people's own recorded paths (`stpotr demo --real`).

The steered demo (`stpotr.demo.real_scenarios`) bends one gait cycle along hand-made curves. Here
every recording with sustained walking is cut into 20 s episodes along its own path, unbent and
at 1x: people speed up, stop, hesitate and turn as they did. Each episode runs from the four robot
starts with every method, with and without observation noise, on a robot that can keep up
(`FAST_BASE`). Beside the LBGP reward: time in the follow zone, distance and bearing percentiles,
collisions, near misses, infeasible controller steps, the share of time behind the person; and where
STPOTR's reward is lost (`loss_split`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .. import demo, follow
from ..skeleton import N_IN, N_OUT, RATE

Array = np.ndarray

METHODS = (
    "stpotr",
    "no-prediction",
    "constant-velocity",
    "fitted-velocity",
    "oracle",
    demo.CLAIRVOYANT,
)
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
ROBOTS = {"fast": FAST_BASE, "turtlebot": follow.RobotLimits()}
BYSTANDERS = (0, 1, 2)  # bystander variants, on the fast base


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
    window: demo.Window = (N_IN, N_OUT),
    cache_dir: str | None = None,
) -> list[demo.Scenario]:
    """Consecutive episodes of `seconds` of control (plus the model's window) along the
    recording's own path at 10 Hz and 1x, those that walk sustainedly (`walking_share`).
    A looping clip (DeepMimic) is tiled along its own path first."""
    from .. import data
    from ..data import resample_phases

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
            out.append(demo.Scenario(f"{recording}#{i}", seg, source))
    return out


# Bystanders: other held-out people who cross the followed person's path at right angles, where
# the robot should be, at these seconds into each episode's control (one, then two of them).
CROSSINGS_S = (7.0, 14.0)
CROSS_AHEAD_S = 1.2  # s: they cross at the point the followed person reaches this much later


def _travel_heading(hip: Array, i: int, half: int = 5) -> float:
    """The direction of travel on the ground at frame i (over +-half frames)."""
    a, b = hip[max(0, i - half), :2], hip[min(len(hip) - 1, i + half), :2]
    return math.atan2(b[1] - a[1], b[0] - a[0])


def crossing(followed: Array, other: Array, at: int, side: float, ahead: int) -> Array:
    """`other` (T, 17, 3), moved rigidly and in time so that at frame `at` its hip is on the
    ground point the followed person reaches `ahead` frames later, walking across their path
    (`side` +1: from their right to their left, -1: the other way). Its middle walking frame is
    the one that crosses; before and after its own frames it stands where it began or ended."""
    hip = other[:, 0]
    speed = np.linalg.norm(np.diff(hip[:, :2], axis=0), axis=-1) * RATE
    walking = np.flatnonzero(speed >= WALKING_SPEED)
    mid = int(walking[len(walking) // 2]) if len(walking) else len(other) // 2
    target = followed[min(at + ahead, len(followed) - 1), 0, :2]
    want = _travel_heading(followed[:, 0], min(at + ahead, len(followed) - 1)) + side * math.pi / 2
    turn = want - _travel_heading(hip, mid)
    c, s = math.cos(turn), math.sin(turn)
    rel = other[..., :2] - hip[mid, :2]
    moved = other.copy()
    moved[..., 0] = target[0] + c * rel[..., 0] - s * rel[..., 1]
    moved[..., 1] = target[1] + s * rel[..., 0] + c * rel[..., 1]
    frames = np.clip(np.arange(len(followed)) - at + mid, 0, len(other) - 1)
    return np.ascontiguousarray(moved[frames])


def with_bystanders(
    scenarios: Sequence[demo.Scenario], count: int, window: demo.Window
) -> list[demo.Scenario]:
    """Each episode with `count` (1 or 2) bystanders: the next episodes' people (in the list's
    order, wrapping), crossing the followed person's path at `CROSSINGS_S`, the first from their
    right, the second from their left."""
    if not 1 <= count <= len(CROSSINGS_S):
        raise ValueError(f"count must be between 1 and {len(CROSSINGS_S)}, got {count}")
    t0 = demo.control_steps(len(scenarios[0].joints), window).start
    out = []
    for i, sc in enumerate(scenarios):
        others = tuple(
            crossing(
                sc.joints,
                scenarios[(i + 1 + k) % len(scenarios)].joints,
                t0 + round(CROSSINGS_S[k] * RATE),
                1.0 if k == 0 else -1.0,
                round(CROSS_AHEAD_S * RATE),
            )
            for k in range(count)
        )
        names = ", ".join(scenarios[(i + 1 + k) % len(scenarios)].name for k in range(count))
        out.append(replace(sc, others=others, source=f"{sc.source}; crossed by {names}"))
    return out


@dataclass
class RealStudy:
    """One noise level, robot and number of bystanders: the episodes of every method and start,
    and the loss split."""

    noise: float
    study: demo.Study
    split: dict[str, float]
    robot: str = "fast"
    bystanders: int = 0

    @property
    def name(self) -> str:
        crowd = (
            f", {self.bystanders} bystander{'s' if self.bystanders > 1 else ''}" if self.bystanders else ""
        )
        return f"{self.robot}{crowd}, {self.noise * 100:g} cm"


def perfect_tracking_reward(
    scenario: demo.Scenario, method: str, study: demo.Study, skip: int
) -> tuple[float, int]:
    """The reward of a robot that is, at every step, exactly where the method's goal of n_out - 1
    steps earlier put it (the goal is placed for the human n_out frames ahead): the method's
    prediction with a perfect controller and drive. Summed over the steps from `skip` on; and
    their count."""
    cfg = study.config
    n_in, n_out = study.window
    truth, observed = scenario.joints, study.observed[scenario.name]
    predicted = study.predictions[(scenario.name, method)]
    headings = demo.true_headings(truth)
    steps = demo.control_steps(len(truth), study.window)
    goals: list[follow.Goal] = []
    prev: float | None = None
    total, count = 0.0, 0
    offset = cfg.bearing_offset_deg()
    for n, t in enumerate(steps):
        goal = demo.goal_at(cfg, observed, predicted, n, t, n_in, prev)
        prev = goal.theta
        goals.append(goal)
        if n < skip:
            continue
        g = goals[n - (n_out - 1)]
        hx, hy, hh = float(truth[t + 1, 0, 0]), float(truth[t + 1, 0, 1]), float(headings[t + 1])
        total += demo.lbgp_reward(*demo.distance_bearing(g.x - hx, g.y - hy, hh, offset))
        count += 1
    return total, count


def loss_split(study: demo.Study, method: str = "stpotr") -> dict[str, float]:
    """Where `method`'s reward is lost against the ideal (the true future executed perfectly), over
    the steps from n_out - 1 on of every episode (the first goal a perfect robot can reach), two
    ways:

    - through the controller: ideal - oracle (what the controller and drive lose even with the
      true future), then oracle - method (what the prediction loses through the same controller);
    - executed literally: ideal - method executed perfectly (`perfect_tracking_reward`: the robot
      always where the goal of 1.9 s before put it), then the controller's part as the rest.

    Perfect execution does not depend on the robot's start: it counts once per start, as the
    controller's episodes do."""
    skip = study.window[1] - 1
    starts = len({e.start for e in study.episodes})
    perfect = {}
    for m in (method, "oracle"):
        perfect[m] = starts * sum(
            perfect_tracking_reward(sc, m, study, skip)[0] for sc in study.scenarios.values()
        )
    actual = {
        m: sum(
            sum(e.rewards[skip:]) + (demo.COLLISION_PENALTY if e.collided else 0.0)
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
        "controller_loss": perfect["oracle"] - actual["oracle"],
        "prediction_loss_through_controller": actual["oracle"] - actual[method],
        "prediction_loss_literally": perfect["oracle"] - perfect[method],
        "steps_from": float(skip),
    }


def run(
    predictor: Any,
    recordings: Sequence[str] = RECORDINGS,
    noises: Sequence[float] = NOISES,
    robots: Sequence[str] = tuple(ROBOTS),
    bystanders: Sequence[int] = BYSTANDERS,
    seconds: float = EPISODE_S,
    methods: Sequence[str] = METHODS,
    seed: int = 0,
) -> list[RealStudy]:
    """Every (robot, bystanders, noise) study. The bystander variants run on the fast base only,
    without the clairvoyant bound."""
    window = demo.window_of(predictor)
    scenarios = [sc for r in recordings for sc in episodes_from(r, seconds, window)]
    if not scenarios:
        raise ValueError(f"no episode of {seconds} s with sustained walking in {list(recordings)}")
    out = []
    reuse: dict[tuple[str, ...], demo.Episode] = {}  # the clairvoyant bound, once per robot
    for robot in robots:
        for crowd in bystanders:
            if crowd and robot != "fast":
                continue
            scenes = with_bystanders(scenarios, crowd, window) if crowd else scenarios
            ms = list(methods)
            if crowd:
                ms = [m for m in ms if m != demo.CLAIRVOYANT]
            for noise in noises:
                cfg = replace(demo.SimConfig(noise=noise, seed=seed), limits=ROBOTS[robot])
                rs = RealStudy(noise, None, {}, robot, crowd)  # type: ignore[arg-type]
                label = f"follow_real: own paths, 1x, {len(scenes)} episodes, {rs.name}"
                rs.study = demo.run_study(scenes, ms, cfg=cfg, predictor=predictor, label=label, reuse=reuse)
                rs.split = loss_split(rs.study) if "oracle" in ms and "stpotr" in ms else {}
                out.append(rs)
    return out


def reference_table(studies: Sequence[RealStudy]) -> str:
    """Each method's total reward as a fraction of the clairvoyant bound's (whole episodes),
    and of the ideal's (the true future executed perfectly, from the step it can be reached)."""
    rows = [rs for rs in studies if demo.CLAIRVOYANT in rs.study.totals()]
    if not rows:
        return ""
    methods = [m for m in rows[0].study.totals() if m != demo.CLAIRVOYANT]
    lines = [
        "| study | clairvoyant | ideal | " + " | ".join(methods) + " |",
        "|---|---:|---:|" + "---:|" * len(methods),
    ]
    for rs in rows:
        tot = rs.study.totals()
        ref = tot[demo.CLAIRVOYANT]["reward"]
        skip = rs.study.window[1] - 1
        late = {m: sum(sum(e.rewards[skip:]) for e in rs.study.episodes if e.method == m) for m in methods}
        ideal = rs.split.get("ideal", math.nan)
        cells = " | ".join(f"{tot[m]['reward'] / ref:.2f} / {late[m] / ideal:.2f}" for m in methods)
        lines.append(f"| {rs.name} | {ref:.1f} | {ideal:.1f} | {cells} |")
    return "\n".join(lines)


def drawable(study: demo.Study) -> demo.Study:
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
    ("infeasible_steps", "{:.0f}", "infeasible controller steps"),
    ("time_in_zone", "{:.2f}", "time in zone"),
    ("behind", "{:.2f}", "time behind the person"),
    ("bystander_near_misses", "{:.0f}", "near-miss steps to a bystander"),
    ("distance_mean", "{:.2f}", "mean distance (m)"),
    ("distance_p10", "{:.2f}", "distance p10 / p50 / p90 (m)"),
    ("distance_p50", "{:.2f}", ""),
    ("distance_p90", "{:.2f}", ""),
    ("bearing_abs_mean", "{:.1f}", "mean abs bearing (deg)"),
    ("bearing_abs_p50", "{:.1f}", "abs bearing p50 / p90 (deg)"),
    ("bearing_abs_p90", "{:.1f}", ""),
    ("facing_error_0.5s", "{:.1f}", "facing error 0.5 / 1 / 2 s (deg)"),
    ("facing_error_1s", "{:.1f}", ""),
    ("facing_error_2s", "{:.1f}", ""),
)


def totals_table(studies: Sequence[RealStudy]) -> str:
    methods = list(dict.fromkeys(e.method for rs in studies for e in rs.study.episodes))
    lines = ["| study | | " + " | ".join(methods) + " |", "|---|---|" + "---:|" * len(methods)]
    for rs in studies:
        tot = rs.study.totals()
        rows: list[tuple[str, list[str]]] = []
        for key, fmt, name in TOTAL_ROWS:
            cells = [fmt.format(tot[m][key]) if key in tot.get(m, {}) else "" for m in methods]
            if name:
                rows.append((name, cells))
            else:  # a percentile joins the row above
                rows[-1] = (
                    rows[-1][0],
                    [f"{a} / {b}" if b else a for a, b in zip(rows[-1][1], cells, strict=True)],
                )
        for name, cells in rows:
            lines.append(f"| {rs.name} | {name} | {' | '.join(cells)} |")
        lines.append(f"| {rs.name} | oracle beats every predictor | {rs.study.wins():.2f} of the episodes |")
    return "\n".join(lines)


def split_table(studies: Sequence[RealStudy]) -> str:
    lines = [
        "| study | ideal | oracle | stpotr | stpotr executed literally | "
        "controller loss (ideal - oracle) | prediction loss through the controller (oracle - stpotr) | "
        "prediction loss executed literally (ideal - literal) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for rs in studies:
        s = rs.split
        if not s:
            continue
        lines.append(
            f"| {rs.name} | {s['ideal']:.1f} | {s['oracle']:.1f} | {s['stpotr']:.1f} | "
            f"{s['stpotr_executed_literally']:.1f} | {s['controller_loss']:.1f} | "
            f"{s['prediction_loss_through_controller']:.1f} | {s['prediction_loss_literally']:.1f} |"
        )
    return "\n".join(lines)


def by_recording(study: demo.Study) -> str:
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
    return {
        "noise": rs.noise,
        "robot": rs.robot,
        "bystanders": rs.bystanders,
        "loss_split": rs.split,
        **demo.study_json(rs.study),
    }


__all__ = [
    "BYSTANDERS",
    "CROSSINGS_S",
    "EPISODE_S",
    "FAST_BASE",
    "METHODS",
    "NOISES",
    "RECORDINGS",
    "ROBOTS",
    "RealStudy",
    "by_recording",
    "crossing",
    "drawable",
    "episodes_from",
    "loss_split",
    "perfect_tracking_reward",
    "reference_table",
    "run",
    "split_table",
    "study_json",
    "totals_table",
    "walking_share",
    "with_bystanders",
]
