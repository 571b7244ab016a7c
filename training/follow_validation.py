"""The follow-ahead studies on validation people, where follow-ahead controllers and margins are
chosen. Validation only; the test studies (`stpotr demo`, `stpotr demo --real`) are computed once,
after a choice.

Two settings, both walked by the selection protocol's held-out people (`dataset.NEW_BODIES`):

- **steered**: `stpotr demo`'s straight, S and U paths walked by their clean gait cycles, looped,
  at the demo's 0.6x, on the demo's TurtleBot2-class robot;
- **walks**: 20 s walks generated from the same people's walking (`python/stpotr/train/walks.py`: steered
  along random curves, sharp turns and turns on the spot, re-timed to stop, slow and hurry), those
  that walk at least half the time (`stpotr.demo.real_paths.walking_share`), at 1x on the fast base of
  `stpotr demo --real` (`real_paths.FAST_BASE`).

    python -m training.follow_validation runs/sel11/L1_vertical.safetensors \\
        runs/sel13/N1_hip_history10.safetensors         # models, steered setting only
    python -m training.follow_validation --controllers R0 R1 --json runs/follow_sel/r.json

Give the selection twin's weights (`runs/sel14/Z1.safetensors`, `training/accuracy.sh` section 1p)
to score the controllers through a model that never saw these people: the bundled default trained
on them, and through it STPOTR never collided here (rounds R-Y), where through the twin it does.

Every model acts on the same control steps: the windows are as long as the longest history of
the models given, and each reads its own last frames of them (`Aligned`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

import stpotr
from stpotr import data as sd
from stpotr import demo, follow
from stpotr.demo import real_paths
from stpotr.skeleton import N_IN, N_OUT
from stpotr.train import dataset, frame, walks

PLAYBACK = 0.6  # the demo's (`stpotr demo`): its walker played at LBGP's human speed
SECONDS = 18.0
NOISES = (0.0, 0.01)  # the demo's noise-free table and its main one
METHODS = ("stpotr", "constant-velocity")
WALK_MINUTES = 4.0  # generated validation walks (before the walking-share filter)
WALK_SEED = 0
WALK_NOISES = real_paths.NOISES


class Aligned:
    """A predictor shown `frames` observed frames that reads its own last `history_frames` of them."""

    def __init__(self, predictor: stpotr.Predictor, frames: int) -> None:
        if frames < predictor.history_frames:
            raise ValueError(f"{frames} frames is fewer than the model's {predictor.history_frames}")
        self.inner, self.history_frames, self.n_out = predictor, frames, predictor.n_out

    def predict(self, history: np.ndarray) -> stpotr.Prediction:
        """Histories (B, frames, 17, 3), as `stpotr.demo` batches them."""
        return self.inner.predict(np.ascontiguousarray(frame.observed(history, self.inner.history_frames)))


def scenarios(recordings: list[sd.Recording]) -> list[demo.Scenario]:
    """The demo's paths for every walker of `recordings` with a clean gait cycle."""
    out = []
    for src in walks.sources_of(recordings):
        fps = src.fps * PLAYBACK
        need = math.ceil(SECONDS * fps) + 1
        joints = sd.tile_loop(src.joints, need) if src.loop else src.joints
        if len(joints) < need:
            continue
        for shape in demo.SHAPES:
            sc = demo.scenario_from_walk(joints[:need], fps, shape, src.name)
            out.append(demo.Scenario(f"{src.name}:{shape}", sc.joints, sc.source))
    return out


def walk_scenarios(recordings: list[sd.Recording], minutes: float = WALK_MINUTES) -> list[demo.Scenario]:
    """Generated walks of `recordings`' people that walk at least half the time."""
    out = []
    for rec in walks.synthetic_walks(walks.sources_of(recordings), minutes, WALK_SEED):
        if real_paths.walking_share(rec.joints) >= real_paths.MIN_WALKING_SHARE:
            out.append(demo.Scenario(rec.name, rec.joints, rec.source))
    return out


def study(predictors: dict[str, Any], scenes: list[demo.Scenario]) -> dict[str, dict[str, dict]]:
    """noise -> model -> method -> totals (`demo.Study.totals`), every model on the same steps."""
    frames = max(p.history_frames for p in predictors.values())
    out: dict[str, dict[str, dict]] = {}
    for noise in NOISES:
        cfg = demo.SimConfig(noise=noise)
        out[f"{noise:g}"] = {
            name: demo.run_study(
                scenes, methods=METHODS, cfg=cfg, predictor=Aligned(p, frames), show_progress=False
            ).totals()
            for name, p in predictors.items()
        }
    return out


# ---------------------------------------------------------------------------------------------
# Choosing the controller: candidates are registered here (and in docs/results/selection.md)
# before they are scored; each is a set of `follow.ControllerConfig` fields changed from the
# core's default.

CANDIDATES: dict[str, dict[str, Any]] = {
    "R0": {},  # the core's default
    "R1": {"w_distance": 0.0, "w_bearing": 0.0, "w_reward": 4.0},  # the reward alone
    "R2": {"w_reward": 0.0},  # the shaped terms alone
    "R3": {"clearance_growth": 0.0},
    "R4": {"clearance_growth": 0.3},  # the earlier planner's growth
    "R5": {"discount": 0.9},
    "R6": {"temperature": 0.1},
    "R7": {"samples": 128, "iterations": 3},
    "R8": {"knot_every": 2},
    "R9": {"w_heading": 0.0, "w_smooth": 0.05},
    # Round S: round R's winner (R0) within the compute budget.
    "S1": {"samples": 128},
    "S2": {"samples": 96},
    # Round T: every person as observed now carried on at their velocity over the last 0.5 s
    # (a `demo.SimConfig` field: what the controller is told), over its first steps.
    "T1": {"now_velocity_frames": 5},
    # Round U: T1 kept clear of over the whole horizon, or with a wider hard clearance.
    "U1": {"now_velocity_frames": 5, "now_steps": 20},
    "U2": {"now_velocity_frames": 5, "min_clearance": 0.8, "safe_clearance": 1.1},
    # Round V: the default (T1), scored with bystanders (`--crowd`). Its rivals (fixed escape
    # sequences among the samples, V1-V3) and round W's (a near-term-first fallback, W1-W2)
    # lost; their options were deleted (docs/results/selection.md keeps their rows).
    "V0": {"now_velocity_frames": 5},
    # Round Y's rivals (the clearance widened by the prediction's spread, Y1-Y3) lost; the
    # option was deleted (docs/results/selection.md keeps their rows). So did round BB's (the
    # predictions steadied over control steps, BB1-BB3).
    # Round EE: a shorter horizon, or the wanted distance nearer or farther (the goal offset).
    "EE1": {"now_velocity_frames": 5, "horizon": 15},
    "EE2": {"now_velocity_frames": 5, "distance": 1.3},
    "EE3": {"now_velocity_frames": 5, "distance": 1.7},
    # Round FF (registered after round EE was seen): between the default of round EE, 1.5 m, and EE3's 1.7 m.
    "FF1": {"now_velocity_frames": 5, "distance": 1.6},
    # Round GG: the person as observed now, kept clear of harder (FF1 was the default then; each
    # sets both options, so it scores as it did: they default to round HH's HH3 since).
    "GG1": {"now_velocity_frames": 5, "now_accel": 1.0, "w_now": 0.0},  # their reach at 1 m/s^2
    "GG2": {"now_velocity_frames": 5, "now_accel": 0.0, "w_now": 20.0},  # the soft clearance from them too
    "GG3": {"now_velocity_frames": 5, "now_accel": 1.0, "w_now": 20.0},
    # Round HH (registered after round GG was seen): GG2's soft clearance heavier, longer, or with
    # a smaller reach.
    "HH1": {"now_velocity_frames": 5, "now_accel": 0.0, "w_now": 60.0},
    "HH2": {"now_velocity_frames": 5, "now_accel": 0.0, "w_now": 20.0, "now_steps": 15},
    "HH3": {"now_velocity_frames": 5, "w_now": 20.0, "now_accel": 0.5},
}
# Candidate fields that are the simulation's, not the core's (the goal's distance is handed to the
# controller).
SIM_FIELDS = ("now_velocity_frames", "distance")
CONTROLLER_METHODS = ("stpotr", "constant-velocity", "oracle")
# `--safety`: no prediction too; `--crowd`: every predictor of `stpotr demo --real`.
SAFETY_METHODS = (*CONTROLLER_METHODS, "no-prediction")
CROWD_METHODS = (*SAFETY_METHODS, "fitted-velocity")


Setting = tuple[str, list[demo.Scenario], follow.RobotLimits, float, str]

# `--slow`'s settings: the generated walks on the TurtleBot2-class robot, which these people
# outwalk (as they do on `stpotr demo --real`'s TurtleBot2-class rows), beside the clairvoyant
# bound. Reported apart from the score, which stays the earlier rounds' twelve settings.
SLOW = "slow walks"


def settings(
    recordings: list[sd.Recording],
    beside: bool = False,
    crowd: bool = False,
    window: demo.Window = (N_IN, N_OUT),
    slow_robot: bool = False,
) -> list[Setting]:
    """(name, scenarios, robot, noise, mode) of every validation setting; with `beside`, the
    steered paths followed beside (left) too, as `stpotr demo`'s follow-beside table; with
    `crowd`, the generated walks crossed by one and by two of the other validation walkers, as
    `stpotr demo --real`'s bystander studies (`real_paths.with_bystanders`); with `slow_robot`,
    the generated walks on the TurtleBot2-class robot (`SLOW`)."""
    steered, generated = scenarios(recordings), walk_scenarios(recordings)
    fast, slow = real_paths.FAST_BASE, follow.RobotLimits()
    out: list[Setting] = [(f"steered {n * 100:g} cm", steered, slow, n, "ahead") for n in NOISES]
    out += [(f"walks {n * 100:g} cm", generated, fast, n, "ahead") for n in WALK_NOISES]
    if beside:
        out.append(("steered beside 1 cm", steered, slow, 0.01, "beside-left"))
    if crowd:
        for k in (1, 2):
            crossed = real_paths.with_bystanders(generated, k, window)
            out += [(f"walks, {k} crossing, {n * 100:g} cm", crossed, fast, n, "ahead") for n in WALK_NOISES]
    if slow_robot:
        out += [(f"{SLOW} {n * 100:g} cm", generated, slow, n, "ahead") for n in WALK_NOISES]
    return out


def score_controller(
    predictor: stpotr.Predictor,
    changes: dict[str, Any],
    recordings: list[sd.Recording],
    methods: tuple[str, ...] = CONTROLLER_METHODS,
    beside: bool = False,
    crowd: bool = False,
    slow_robot: bool = False,
) -> dict[str, dict[str, dict]]:
    """setting -> method -> totals with the default controller changed by `changes` (`SLOW`'s
    settings with the clairvoyant bound too)."""
    core = {k: v for k, v in changes.items() if k not in SIM_FIELDS}
    own = {k: v for k, v in changes.items() if k in SIM_FIELDS}
    control = follow.replaced(follow.ControllerConfig(), **core)
    out = {}
    bounds: dict[tuple[str, ...], demo.Episode] = {}  # the bound is noise-free: made once per start
    window = demo.window_of(predictor)
    for name, scenes, limits, noise, mode in settings(recordings, beside, crowd, window, slow_robot):
        # Candidates change round R's baseline, in which the person observed now is held still.
        own = {"now_velocity_frames": 0, **own}
        base = demo.SimConfig(noise=noise, mode=mode, **own)  # type: ignore[arg-type]
        cfg = dataclasses.replace(base, limits=limits, control=control)
        ms = (*methods, demo.CLAIRVOYANT) if name.startswith(SLOW) else methods
        st = demo.run_study(scenes, ms, cfg=cfg, predictor=predictor, show_progress=False, reuse=bounds)
        out[name] = st.totals()
    return out


def controller_table(results: dict[str, dict[str, dict[str, dict]]]) -> str:
    """One row per candidate: STPOTR's reward per setting and in all (the score), the oracle's,
    STPOTR's time in the zone and collisions (`SLOW`'s settings left to `slow_table`)."""
    results = {c: {k: r for k, r in res.items() if not k.startswith(SLOW)} for c, res in results.items()}
    names = list(next(iter(results.values())))
    lines = [
        "| candidate | score (STPOTR, all) | "
        + " | ".join(f"{n}: STPOTR / CV / oracle" for n in names)
        + " | STPOTR zone | collisions (any method) | STPOTR near-miss steps |",
        "|---|---:|" + "---:|" * len(names) + "---:|---:|---:|",
    ]
    for cand, res in results.items():
        score = sum(r["stpotr"]["reward"] for r in res.values())
        cells = " | ".join(
            " / ".join(f"{r[m]['reward']:.0f}" for m in ("stpotr", "constant-velocity", "oracle"))
            for r in res.values()
        )
        zone = np.mean([r["stpotr"]["time_in_zone"] for r in res.values()])
        coll = sum(m["collisions"] for r in res.values() for m in r.values())
        near = sum(r["stpotr"]["near_misses"] + r["stpotr"]["bystander_near_misses"] for r in res.values())
        lines.append(f"| {cand} | {score:.1f} | {cells} | {zone:.2f} | {coll:.0f} | {near:.0f} |")
    return "\n".join(lines)


def slow_table(results: dict[str, dict[str, dict[str, dict]]]) -> str:
    """`SLOW`'s settings, one row per candidate and noise: each method's reward (collisions), the
    oracle's time in the zone, and the bound's reward and time in the zone."""
    lines = [
        "| candidate | setting | "
        + " | ".join(CROWD_METHODS)
        + " | oracle zone | clairvoyant (zone) | STPOTR near-miss steps |",
        "|---|---|" + "---:|" * len(CROWD_METHODS) + "---:|---:|---:|",
    ]
    for cand, res in results.items():
        for name, r in res.items():
            if not name.startswith(SLOW):
                continue
            cells = " | ".join(
                f"{r[m]['reward']:.1f}" + (f" ({r[m]['collisions']:.0f} C)" if r[m]["collisions"] else "")
                if m in r
                else ""
                for m in CROWD_METHODS
            )
            b = r[demo.CLAIRVOYANT]
            lines.append(
                f"| {cand} | {name} | {cells} | {r['oracle']['time_in_zone']:.2f} | "
                f"{b['reward']:.1f} ({b['time_in_zone']:.2f}) | {r['stpotr']['near_misses']:.0f} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights", nargs="*", help="models to compare on the steered setting")
    ap.add_argument("--controllers", nargs="+", metavar="NAME", help=f"score candidates {list(CANDIDATES)}")
    ap.add_argument("--json", type=Path, help="write the controller results here")
    ap.add_argument(
        "--safety",
        action="store_true",
        help="round T's scoring: no prediction among the methods, and the steered paths followed beside too",
    )
    ap.add_argument(
        "--crowd",
        action="store_true",
        help="round V's scoring: --safety, fitted velocity too, and the walks crossed by other walkers",
    )
    ap.add_argument(
        "--slow",
        action="store_true",
        help="the walks on the TurtleBot2-class robot too, beside the clairvoyant bound (reported apart)",
    )
    args = ap.parse_args(argv)
    recordings = [sd.load_recording(n) for n in dataset.NEW_BODIES]
    if args.controllers:
        unknown = [c for c in args.controllers if c not in CANDIDATES]
        if unknown:
            ap.error(f"unknown candidates {unknown}; registered: {list(CANDIDATES)}")
        predictor = stpotr.Predictor.load(args.weights[0] if args.weights else None)
        results = {}
        for c in args.controllers:
            methods = CROWD_METHODS if args.crowd else SAFETY_METHODS if args.safety else CONTROLLER_METHODS
            results[c] = score_controller(
                predictor, CANDIDATES[c], recordings, methods, args.safety or args.crowd, args.crowd,
                args.slow,
            )  # fmt: skip
            score = sum(r["stpotr"]["reward"] for k, r in results[c].items() if not k.startswith(SLOW))
            print(f"{c}: {score:.1f}", file=sys.stderr)
            if args.json:
                args.json.parent.mkdir(parents=True, exist_ok=True)
                args.json.write_text(json.dumps({"candidates": CANDIDATES, "results": results}, indent=1))
        print(controller_table(results))
        if args.slow:
            print()
            print(slow_table(results))
        return 0
    if not args.weights:
        ap.error("give weights to compare, or --controllers")
    scenes = scenarios(recordings)
    print(f"{len(scenes)} scenarios: {sorted({s.name.rsplit(':', 1)[0] for s in scenes})}", file=sys.stderr)
    predictors = {w: stpotr.Predictor.load(w) for w in args.weights}
    print("| noise (m) | weights | stpotr | constant velocity | collisions (stpotr) |")
    print("|---|---|---:|---:|---:|")
    for noise, by_model in study(predictors, scenes).items():
        for name, t in by_model.items():
            s, cv = t["stpotr"], t["constant-velocity"]
            print(f"| {noise} | `{name}` | {s['reward']:.1f} | {cv['reward']:.1f} | {s['collisions']:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
