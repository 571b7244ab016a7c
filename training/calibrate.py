"""Calibrate a trained model's pose residual on validation data (never on a test set).

    python -m training.calibrate runs/sel/x.safetensors --out runs/sel/x_cal.safetensors
    python -m training.calibrate runs/bundled/small.safetensors --scale 0.4 --out ...

A network trained on a few bodies is over-confident about a new one: the pose motion it predicts
(its residual and the prior, what is added to the held last pose, training/frame.py) is worth
only part of its word. The config field `pose_residual_scale` s shrinks it towards the held pose
at inference (s = 0: zero velocity's pose); training never sees it. Without `--scale`, s is
the value in `GRID` that minimises the mean, over the scored validation groups of a protocol
(`--data`, default `selection`), of the pose ADE over zero velocity's. The chosen value and the
curve are stored in the file's `training` metadata.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from stpotr import metrics
from training import dataset, export, reference, train

GRID = tuple(i / 20 for i in range(21))


def curve(path: Path, data: str = "selection") -> dict[str, list[float]]:
    """Per scored validation group of protocol `data`: the pose ADE ratio to zero velocity for
    each s of GRID."""
    model, stats, _ = export.load(path)
    groups = train.val_groups(dataset.load(data))
    out = {}
    for name, g in groups.items():
        if len(g.x) < train.MIN_SCORED_WINDOWS:
            continue
        ends = []
        for s in (0.0, 1.0):
            m = type(model)(model.cfg.replace(pose_residual_scale=s))
            m.load_state_dict(model.state_dict())
            ends.append(reference.predict_world(m, stats, g.x))
        # The pose part is affine in s (the hip does not depend on it): blend the two ends.
        out[name] = [
            metrics.summarise(ends[0] + s * (ends[1] - ends[0]), g.y)["pose_ade"] / g.zero_pose_ade
            for s in GRID
        ]
    return out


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
        c = curve(args.weights, args.data)
        mean = np.mean([v for v in c.values()], axis=0)
        scale = GRID[int(np.argmin(mean))]
        info["calibration"] = {
            "pose_residual_scale": scale,
            "validation": args.data,
            "grid": GRID,
            "pose_ade_ratios": c,
        }
        print(
            f"pose_residual_scale {scale} (mean ratio {mean.min():.4f}; 1.0: {mean[-1]:.4f})", file=sys.stderr
        )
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
