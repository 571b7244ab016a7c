"""The streaming front end's cost in accuracy, on the held-out permissive recordings.

    python -m training.tracker_accuracy [--out docs/results/tracker_accuracy]

Each recording is played as a body tracker would see it: sampled at 30 Hz with +-5 ms jitter and
5 % of the frames dropped, or at 10 Hz with joints removed (at random, 10 % / 30 % per frame; in
1 s occlusion blocks of a random limb over 30 % of the time; one arm or both legs throughout).
Each stream goes through `stpotr.Tracker` and the bundled model predicts at every frame once
ready (every third at 30 Hz), scored against the recording interpolated at the predicted times.
The reference is the same model given the exact 10 Hz history ending at the same instants (the
recording interpolated on the grid: what a perfect front end would deliver): the table gives each
condition's 2 s hip error (FDE) and pose ADE (48-norm) and their change against that reference,
with the recording's own 10 Hz windows for scale. Nothing here chooses a model or a default.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import stpotr
from stpotr import metrics
from stpotr.data import at_frames, load_recording
from stpotr.predictor import default_predictor
from stpotr.skeleton import DT
from stpotr.train.dataset import PERMISSIVE_TEST

LIMBS = {"left arm": [11, 12, 13], "right arm": [14, 15, 16], "left leg": [4, 5, 6], "right leg": [1, 2, 3]}
CONDITIONS = (
    "30 Hz, jitter, 5 % dropped",
    "10 % joints missing at random",
    "30 % joints missing at random",
    "1 s limb occlusions, 30 % of the time",
    "one arm missing",
    "both legs missing",
)


def sampler(joints: np.ndarray, fps: float):
    """The recording (T, 17, 3) at any times (s), linearly interpolated."""

    def at(times: np.ndarray) -> np.ndarray:
        return at_frames(joints, np.asarray(times) * fps, snap=0.0)

    return at


def masks(condition: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 17) True where a joint is removed (the hip, joint 0, never: the tracker needs it)."""
    m = np.zeros((n, 17), dtype=bool)
    if condition.startswith("10 %") or condition.startswith("30 %"):
        m[:, 1:] = rng.random((n, 16)) < (0.1 if condition.startswith("10") else 0.3)
    elif condition.startswith("1 s limb"):
        block = round(1.0 / DT)
        for s in range(0, n, block):
            if rng.random() < 0.3:
                m[s : s + block, LIMBS[list(LIMBS)[rng.integers(len(LIMBS))]]] = True
    elif condition == "one arm missing":
        m[:, LIMBS["left arm"]] = True
    elif condition == "both legs missing":
        m[:, [1, 2, 3, 4, 5, 6]] = True
    return m


def stream(condition: str, duration: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, int]:
    """Times of the frames a tracker delivers, which are kept, and the predict stride."""
    if condition.startswith("30 Hz"):
        t = np.arange(0.0, duration, 1 / 30)
        t = np.clip(t + rng.uniform(-0.005, 0.005, len(t)), 0.0, None)  # +-5 ms keeps the order
        return t, rng.random(len(t)) >= 0.05, 3
    t = np.arange(0.0, duration, DT)
    return t, np.ones(len(t), dtype=bool), 1


def errors(pred: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    s = metrics.summarise(pred, truth)
    return {"trajectory_fde": s["trajectory_fde"], "pose_ade": s["pose_ade"], "windows": len(pred)}


def run(name: str, rng: np.random.Generator) -> dict[str, dict[str, float]]:
    rec = load_recording(name)
    at = sampler(rec.joints, rec.fps)
    model = default_predictor()  # the one `stpotr.predict` and `stpotr.Tracker` use
    n_in, n_out = model.history_frames, model.n_out
    horizon = n_out * DT
    grid = at(np.arange(0.0, rec.duration, DT))
    idx = np.arange(n_in - 1, len(grid) - n_out)
    x = np.stack([grid[i - n_in + 1 : i + 1] for i in idx])
    y = np.stack([grid[i + 1 : i + 1 + n_out] for i in idx])
    out = {"the recording's 10 Hz windows": errors(stpotr.predict(x).joints, y)}
    for condition in CONDITIONS:
        times, keep, stride = stream(condition, rec.duration - horizon, rng)
        frames = at(times)
        gone = masks(condition, len(times), rng)
        tracker = stpotr.Tracker()
        preds, truths, clean, refused = [], [], [], 0
        for k in np.flatnonzero(keep):
            f = frames[k].copy()
            f[gone[k]] = np.nan
            try:
                tracker.push(float(times[k]), f)
            except ValueError:
                refused += 1  # a documented refusal (the hip lost, or too many joints)
                continue
            if tracker.ready and k % stride == 0:
                preds.append(tracker.predict().joints)
                truths.append(at(times[k] + DT * np.arange(1, n_out + 1)))
                clean.append(at(times[k] - DT * np.arange(n_in - 1, -1, -1)))
        truth = np.stack(truths)
        r = errors(np.stack(preds), truth)
        # The same instants from the exact 10 Hz history (what a perfect front end would give).
        paired = errors(stpotr.predict(np.stack(clean)).joints, truth)
        r["paired_trajectory_fde"], r["paired_pose_ade"] = paired["trajectory_fde"], paired["pose_ade"]
        r["refused_frames"] = refused
        out[condition] = r
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("docs/results/tracker_accuracy"))
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    results = {name: run(name, rng) for name in PERMISSIVE_TEST}
    lines = [
        "# The streaming front end's cost in accuracy (held-out permissive recordings)",
        "",
        "Made by `python -m training.tracker_accuracy` (the bundled model).",
        "Change: against the same model given the exact 10 Hz history at the same instants.",
        "",
        "| recording | condition | predictions | refused | hip FDE 2 s (m) | change | pose ADE | change |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, res in results.items():
        for cond, r in res.items():
            ref_t = r.get("paired_trajectory_fde", r["trajectory_fde"])
            ref_p = r.get("paired_pose_ade", r["pose_ade"])
            dt = 100 * (r["trajectory_fde"] / ref_t - 1)
            dp = 100 * (r["pose_ade"] / ref_p - 1)
            lines.append(
                f"| {name} | {cond} | {r['windows']} | {r.get('refused_frames', '-')} | "
                f"{r['trajectory_fde']:.3f} | {dt:+.1f} % | "
                f"{r['pose_ade']:.3f} | {dp:+.1f} % |"
            )
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    args.out.with_suffix(".json").write_text(json.dumps(results, indent=1) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
