"""Calibrate a trained model's pose residual on validation data (never on a test set).

    python -m training.calibrate runs/sel/x.safetensors --out runs/sel/x_cal.safetensors
    python -m training.calibrate runs/bundled/small.safetensors --scale 0.4 --out ...

A network trained on a few bodies is over-confident about a new one: the pose motion it predicts
(its residual and the prior, what is added to the held last pose, training/frame.py) is worth
only part of its word. The config field `pose_residual_scale` s shrinks it towards the held pose
at inference (s = 0: zero velocity's pose); training never sees it. Without `--scale`, s is
the value in `GRID` that minimises the validation score the model was trained with
(`train.combine` over the validation groups of `--data`, default `selection`). The chosen value,
the curve and the uncalibrated score are stored in the file's `training` metadata, whose
`val_score` / `val_parts` become the calibrated model's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from training import dataset, export, reference, train

GRID = tuple(i / 20 for i in range(21))


def curve(path: Path, data: str = "selection", score: str = "fde") -> tuple[list[float], list[dict]]:
    """For each s of GRID: the validation score of protocol `data` (`train.combine`, the score the
    model was trained with) and its parts."""
    model, stats, _ = export.load(path)
    groups = train.val_groups(dataset.load(data))
    ends = {}
    for name, g in groups.items():
        pair = []
        for s in (0.0, 1.0):
            m = type(model)(model.cfg.replace(pose_residual_scale=s))
            m.load_state_dict(model.state_dict())
            pair.append(reference.predict_world(m, stats, g.x))
        ends[name] = pair
    scores, parts = [], []
    for s in GRID:
        # The pose part is affine in s (the hip does not depend on it): blend the two ends.
        p = {n: train.group_ratios(a + s * (b - a), groups[n]) for n, (a, b) in ends.items()}
        scores.append(train.combine(p, score))
        parts.append(p)
    return scores, parts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--scale", type=float, default=None, help="set s instead of fitting it")
    ap.add_argument("--data", default="selection", help="the protocol whose validation s is fitted on")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    model, stats, meta = export.load(args.weights)
    info = json.loads(meta.get("training", "{}"))
    if args.scale is None:
        scores, parts = curve(args.weights, args.data, info.get("score", "fde"))
        i = int(np.argmin(scores))
        scale = GRID[i]
        info["calibration"] = {
            "pose_residual_scale": scale,
            "validation": args.data,
            "grid": GRID,
            "scores": scores,
            "uncalibrated": {"val_score": info.get("val_score"), "val_parts": info.get("val_parts")},
        }
        info["val_score"], info["val_parts"] = scores[i], parts[i]
        print(f"pose_residual_scale {scale} (score {scores[i]:.4f}; 1.0: {scores[-1]:.4f})", file=sys.stderr)
    else:
        scale = args.scale
        info["calibration"] = {"pose_residual_scale": scale, "set_by": "--scale"}
    calibrated = type(model)(model.cfg.replace(pose_residual_scale=scale))
    calibrated.load_state_dict(model.state_dict())
    export.save(calibrated.eval(), stats, args.out, info)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
