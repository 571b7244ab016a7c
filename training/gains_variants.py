"""Variants of the gains that the core cannot run yet, scored on validation only (round O,
docs/results/selection.md): is there more to take from the terms the model already has?

    python -m training.gains_variants runs/sel13/N1_hip_history10.safetensors \
        runs/sel13/N1_hip_history10_s1.safetensors

Each variant adds terms to the model's calibrated ones (`training/calibrate.py`: its parts with
`--vertical --hip-history`) and is fitted and cross-fitted by `calibrate.fit`, with the score
the model was trained with, on the validation groups of the model's windows:

- `gate:NAME` and `gate:NAME:all`: a copy of the hip's `hip_history` term (`:all`: of every hip
  term) weighed by a per-window gate in [0, 1] read from the observed hip (`GATES`), so that
  steady walkers may get other weights than everyone else;
- `along`: the network's hip residual's part along the observed direction of travel as a term of
  its own, so the gains may undo the network's slowing of a walker without undoing its turns;
- `ensemble` (with two files or more): the networks' residual terms averaged over the files
  (same recipe, other seeds), the gains fitted on the average.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from stpotr.skeleton import N_IN, RATE
from training import calibrate, export, frame, validation

# Speed (m/s) at which the speed gates open fully.
SPEED_FULL = (0.5, 1.0)
# m/s added to the fitted speed in `agree`'s denominator: a standing person has no direction to agree on.
AGREE_FLOOR = 0.1


def _ground(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hip's ground velocity (m/s) fitted over every observed frame and over the network's
    last N_IN, for histories (B, M, 17, 3)."""
    hip = x[:, :, 0, :2]
    return frame.slope(hip, hip.shape[1]) * RATE, frame.slope(hip, min(N_IN, hip.shape[1])) * RATE


def speed_gate(full: float) -> Callable[[np.ndarray], np.ndarray]:
    def gate(x: np.ndarray) -> np.ndarray:
        return np.minimum(1.0, np.linalg.norm(_ground(x)[0], axis=1) / full)

    return gate


def straightness(x: np.ndarray) -> np.ndarray:
    """The fitted speed over the mean speed of the observed intervals: 1 on a straight, even path."""
    fitted = np.linalg.norm(_ground(x)[0], axis=1)
    path = np.linalg.norm(np.diff(x[:, :, 0, :2], axis=1), axis=2).mean(1) * RATE
    return np.minimum(1.0, fitted / np.maximum(path, 1e-9))


def agreement(x: np.ndarray) -> np.ndarray:
    """1 - |the last half-second's velocity - the whole history's| / (its speed + AGREE_FLOOR),
    clipped to [0, 1]: 1 for a walker as fast and in the same direction as a second ago."""
    v_all, v_recent = _ground(x)
    off = np.linalg.norm(v_recent - v_all, axis=1) / (np.linalg.norm(v_all, axis=1) + AGREE_FLOOR)
    return 1.0 - np.minimum(1.0, off)


GATES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "speed05": speed_gate(SPEED_FULL[0]),
    "speed1": speed_gate(SPEED_FULL[1]),
    "straight": straightness,
    "agree": agreement,
}


def gated(terms: calibrate.Terms, w: np.ndarray, term: str) -> np.ndarray:
    """`term`'s prediction with its move from the held frame scaled per window by `w` (B,)."""
    held = terms[None]
    return held + w[:, None, None, None] * (terms[term] - held)


def along(terms: calibrate.Terms, x: np.ndarray, term: str) -> np.ndarray:
    """`term`'s prediction with only the part of its hip move along the direction of the hip's
    fitted ground velocity (no move where the person stands still)."""
    v = _ground(x)[0]
    n = np.linalg.norm(v, axis=1, keepdims=True)
    u = np.where(n > 1e-9, v / np.maximum(n, 1e-9), 0.0)
    held = terms[None]
    d = terms[term][:, :, 0, :2] - held[:, :, 0, :2]
    out = held.copy()
    out[..., :2] += ((d * u[:, None]).sum(-1, keepdims=True) * u[:, None])[:, :, None]
    return out


def variants() -> list[str]:
    names = [f"gate:{g}" for g in GATES] + [f"gate:{g}:all" for g in ("speed1", "agree")]
    return ["base", *names, "along"]


def with_variant(
    name: str, terms: calibrate.Terms, x: np.ndarray, base: calibrate.Parts
) -> tuple[calibrate.Terms, calibrate.Parts]:
    """The terms and parts of variant `name` of one group (`variants`)."""
    if name == "base":
        return terms, base
    out = dict(terms)
    if name == "along":
        out["hip_residual@along"] = along(terms, x, "hip_residual")
        return out, {"pose": base["pose"], "hip": (*base["hip"], "hip_residual@along")}
    _, gate, *scope = name.split(":")
    which = base["hip"] if scope == ["all"] else (calibrate.HISTORY,)
    w = GATES[gate](x)
    for t in which:
        out[f"{t}@{gate}"] = gated(terms, w, t)
    return out, {"pose": base["pose"], "hip": (*base["hip"], *(f"{t}@{gate}" for t in which))}


def score_line(name: str, report: dict) -> str:
    parts = report["val_parts"]
    cells = ", ".join(
        f"{p['trajectory_fde_ratio']:.3f} / {p['pose_ade_ratio']:.3f} / {p['anchor_ratio']:.3f}"
        for p in parts.values()
    )
    metres = ", ".join(f"{p['trajectory_fde']:.3f}" for p in parts.values())
    return f"| {name} | {report['val_score']:.4f} | {cells} | {metres} |"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights", type=Path, nargs="+", help="calibrated files of one recipe (seeds)")
    ap.add_argument("--data", default="selection")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    loaded = [export.load(p) for p in args.weights]
    cfg = loaded[0][0].cfg
    if cfg.gains is None or cfg.gains.hip_history is None:
        raise SystemExit(f"{args.weights[0]} has no hip_history gains (calibrate --hip-history)")
    score = json.loads(loaded[0][2].get("training", "{}")).get("score", "fde")
    groups = validation.load_groups(args.data, frame.frames_read(cfg))
    base = calibrate.with_history(calibrate.with_vertical(calibrate.MODEL_PARTS))
    names = calibrate.names_of(base)
    terms = []
    for model, stats, _ in loaded:
        terms.append({n: calibrate.model_terms(model, stats, g.x, names) for n, g in groups.items()})
    print(f"score {score}; groups: " + ", ".join(f"{n} {len(g.x)}" for n, g in groups.items()))
    for path, t in zip(args.weights, terms, strict=True):
        for name in variants():
            pairs = {n: with_variant(name, t[n], groups[n].x, base) for n in groups}
            parts = next(iter(pairs.values()))[1]
            _, report = calibrate.fit({n: p[0] for n, p in pairs.items()}, groups, parts, score)
            print(score_line(f"{path.stem} {name}", report), flush=True)
    if len(terms) > 1:
        mean = {}
        for n in groups:
            mean[n] = dict(terms[0][n])
            for k in ("pose_residual", "hip_residual"):
                mean[n][k] = np.mean([t[n][k] for t in terms], axis=0)
        _, report = calibrate.fit(mean, groups, base, score)
        print(score_line(f"ensemble of {len(terms)}", report), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
