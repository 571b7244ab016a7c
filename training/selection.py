"""The selection log: every candidate recipe and its validation numbers, from the weights' metadata.

    python -m training.selection runs/sel/*.safetensors [--out docs/results/selection.md]

Each weights file written by `training/train.py` carries its command, the validation score it was
chosen by (`val_score`: the mean over the validation groups of the 2 s hip error over the best of
zero, constant and fitted velocity and the pose ADE over zero velocity's) and that score's parts.
No test recording enters these numbers: the candidates are trained on the `selection` protocol,
whose validation is the last part of each training recording and people held out whole
(`training/dataset.py::NEW_BODIES`).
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


def rows(paths: list[Path]) -> list[str]:
    groups = ["in-body", "in-body, walking", "new bodies", "new bodies, walking", "new bodies, steady walks"]
    lines = [
        "| candidate | score | best step | "
        + " | ".join(f"{g}: hip / pose" for g in groups)
        + " | command |",
        "|---" * (len(groups) + 4) + "|",
    ]
    for p in paths:
        info = read(p)["training"]
        parts = info.get("val_parts", {})
        cells = []
        for g in groups:
            q = parts.get(g)
            cells.append(f"{q['trajectory_fde_ratio']:.3f} / {q['pose_ade_ratio']:.3f}" if q else "-")
        command = info.get("command", "?").replace("python -m training.train ", "")
        lines.append(
            f"| `{p.stem}` | {info.get('val_score', float('nan')):.4f} | {info.get('best_step')} | "
            + " | ".join(cells)
            + f" | `{command}` |"
        )
    return lines


def rescore(paths: list[Path]) -> dict[str, dict]:
    """Each file's exported model scored on today's `selection` validation (PyTorch reference)."""
    import torch

    from training import dataset, export, train

    torch.set_num_threads(1)
    groups = train.val_groups(dataset.load("selection"))
    out = {}
    for p in paths:
        model, stats, _ = export.load(p)
        score, parts = train.validate(model, stats, groups, "cpu")
        out[p.stem] = {"val_score": score, "val_parts": parts}
        print(f"{p.stem}: {score:.4f}", file=sys.stderr)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights", nargs="+", type=Path)
    ap.add_argument("--rescore", type=Path, help="score the files on today's validation, write JSON here")
    args = ap.parse_args(argv)
    if args.rescore:
        args.rescore.write_text(json.dumps(rescore(args.weights), indent=1) + "\n")
    print("\n".join(rows(args.weights)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
