"""The issue's targets, read from the accuracy harness's JSON files: met or missed, by how much.

    python -m training.targets docs/results/accuracy_cross_dataset.json docs/results/accuracy_permissive.json

For each test set and slice (all windows, walking ones) of each file, and the method named by
`--method`: the 2 s hip error against the best of zero, constant and fitted velocity, the pose ADE
against zero velocity's, and the anchoring at 0.1 s and 0.5 s (hip and pose no worse than the
better of zero and constant velocity). Prints a Markdown table (negative margin: better).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HIP_BASELINES = ("zero velocity", "constant velocity", "fitted velocity")
ANCHOR_BASELINES = ("zero velocity", "constant velocity")


def cell(value: float, target: float) -> str:
    margin = value / target - 1.0
    return f"{value:.3f} vs {target:.3f} ({margin:+.1%}) {'met' if value < target else 'MISSED'}"


def rows(path: Path, method: str) -> list[str]:
    payload = json.loads(path.read_text())
    out = []
    for set_name, res in payload["sets"].items():
        for slice_name in ("main", "walking"):
            methods = res.get(slice_name) or {}
            if method not in methods:
                continue
            m = methods[method]
            s, f = m["summary"], m["per_frame"]
            hip = min(methods[b]["summary"]["trajectory_fde"] for b in HIP_BASELINES)
            zero_pose = methods["zero velocity"]["summary"]["pose_ade"]
            anchors = []
            for k, label in ((0, "0.1 s"), (4, "0.5 s")):
                for q in ("trajectory", "pose"):
                    best = min(methods[b]["per_frame"][q][k] for b in ANCHOR_BASELINES)
                    ok = f[q][k] <= best
                    anchors.append(f"{q[:4]} {label}: {f[q][k]:.3f}/{best:.3f} {'ok' if ok else 'NO'}")
            label = "all" if slice_name == "main" else "walking"
            windows = res["windows"] if slice_name == "main" else res["walking_windows"]
            out.append(
                f"| {set_name} | {label} ({windows}) | {cell(s['trajectory_fde'], hip)} | "
                f"{cell(s['pose_ade'], zero_pose)} | {'; '.join(anchors)} |"
            )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", nargs="+", type=Path)
    ap.add_argument("--method", default="stpotr")
    args = ap.parse_args(argv)
    print(
        "| test set | slice | hip FDE 2 s vs best of zero / constant / fitted velocity | "
        "pose ADE vs zero velocity | anchoring (model / better of zero and constant velocity) |"
    )
    print("|---|---|---|---|---|")
    for path in args.results:
        print("\n".join(rows(path, args.method)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
