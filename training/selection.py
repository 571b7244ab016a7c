"""The selection log: every candidate recipe and its validation numbers, from the weights' metadata.

    python -m training.selection runs/sel/*.safetensors [--out docs/results/selection.md]

Each weights file written by `python/stpotr/train/train.py` carries its command, the validation score it was
chosen by (`val_score`: the mean over the validation groups of the 2 s hip error over the best of
zero, constant and fitted velocity and the pose ADE over zero velocity's; with `--score anchored`
also the "start" ratio, the 0.1 s and 0.5 s errors over the best baseline's) and that score's parts.
No test recording enters these numbers: the candidates are trained on the `selection` protocol,
whose validation is the last part of each training recording and people held out whole
(`python/stpotr/train/dataset.py::NEW_BODIES`). A file calibrated with per-frame gains carries their
cross-fitted score (`python/stpotr/train/calibrate.py`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from safetensors import safe_open


def read(path: Path) -> dict:
    with safe_open(str(path), framework="np") as f:
        meta = f.metadata() or {}
    return {
        "training": json.loads(meta.get("training", "{}")),
        "config": json.loads(meta.get("config", "{}")),
    }


GROUPS = ["in-body", "in-body, walking", "new bodies", "new bodies, walking", "new bodies, steady walks"]


def parts_of(info: dict, rescored: dict | None) -> tuple[float, dict]:
    """A candidate's score and parts: as trained (or calibrated: `python/stpotr/train/calibrate.py` stores
    the calibrated model's), or as rescored on today's validation."""
    if rescored:
        return rescored["val_score"], rescored["val_parts"]
    return info.get("val_score", float("nan")), info.get("val_parts", {})


def rows(paths: list[Path], rescored: dict[str, dict] | None = None) -> list[str]:
    lines = [
        "| candidate | score | best step | "
        + " | ".join(f"{g}: hip / pose / start" for g in GROUPS)
        + " | command |",
        "|---" * (len(GROUPS) + 4) + "|",
    ]
    for p in paths:
        info = read(p)["training"]
        score, parts = parts_of(info, (rescored or {}).get(p.stem))
        cells = []
        for g in GROUPS:
            q = parts.get(g)
            start = f"{q['anchor_ratio']:.3f}" if q and "anchor_ratio" in q else "-"
            hip_pose = f"{q['trajectory_fde_ratio']:.3f} / {q['pose_ade_ratio']:.3f}" if q else ""
            cells.append(f"{hip_pose} / {start}" if q else "-")
        command = info.get("command", "?").replace("python -m training.train ", "")
        cal = info.get("calibration")
        if cal and "gains" in cal:
            command = (
                f"{command}; then per-frame gains (stpotr.train.calibrate --gains, smooth {cal['smooth']})"
            )
        elif cal:
            command = (
                f"{command}; then pose_residual_scale {cal['pose_residual_scale']} (stpotr.train.calibrate)"
            )
        lines.append(
            f"| `{p.stem}` | {score:.4f} ({info.get('score', 'fde')}) | {info.get('best_step')} | "
            + " | ".join(cells)
            + f" | `{command}` |"
        )
    return lines


def rescore(paths: list[Path]) -> dict[str, dict]:
    """Each file's exported model scored on today's `selection` validation (PyTorch reference)."""
    import torch

    from stpotr.train import export, frame, validation

    torch.set_num_threads(1)
    models = {p: export.load(p)[:2] for p in paths}
    # The windows as long as the longest history the models read; each reads its own last frames.
    frames = max(frame.frames_read(m.cfg) for m, _ in models.values())
    groups = validation.load_groups("selection", frames)
    out = {}
    for p, (model, stats) in models.items():
        score, parts = validation.validate(model, stats, groups, "cpu")
        out[p.stem] = {"val_score": score, "val_parts": parts}
        print(f"{p.stem}: {score:.4f}", file=sys.stderr)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights", nargs="+", type=Path)
    ap.add_argument(
        "--rescore",
        type=Path,
        help="JSON of scores on today's validation (read if there; made for the --stale files)",
    )
    ap.add_argument(
        "--stale", nargs="*", default=[], help="file stems scored by an older validation: rescore"
    )
    args = ap.parse_args(argv)
    rescored: dict[str, dict] = {}
    if args.rescore:
        if args.rescore.exists():
            rescored = json.loads(args.rescore.read_text())
        missing = [p for p in args.weights if p.stem in args.stale and p.stem not in rescored]
        if missing:
            rescored.update(rescore(missing))
            args.rescore.write_text(json.dumps(rescored, indent=1) + "\n")
    print("\n".join(rows(args.weights, rescored)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
