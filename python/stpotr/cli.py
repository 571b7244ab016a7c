"""The `stpotr` command: `stpotr fetch` downloads the real recordings, `stpotr eval` scores a model."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from . import metrics
from .predictor import Predictor

N_IN, N_OUT = 5, 20


def evaluate_recording(predictor: Predictor, name: str, batch: int = 256) -> dict[str, dict[str, float]]:
    """Every 10 Hz phase, every window (stride 1): the model against zero and constant velocity."""
    from . import data

    rec = data.load_recording(name)
    seqs = [s for s in data.resample_phases(rec.joints, rec.fps, 10.0) if len(s) >= N_IN + N_OUT]
    if not seqs:
        raise ValueError(f"{name} is shorter than one {N_IN + N_OUT}-frame window at 10 Hz")
    x, y = data.make_windows(seqs, N_IN, N_OUT, stride=1)
    pred = np.concatenate([predictor.predict(x[i : i + batch]).joints for i in range(0, len(x), batch)])
    return {
        "stpotr": metrics.summarise(pred, y),
        "zero velocity": metrics.summarise(metrics.zero_velocity(x, N_OUT), y),
        "constant velocity": metrics.summarise(metrics.constant_velocity(x, N_OUT), y),
        "_windows": {"count": float(len(x))},
    }


def format_table(name: str, results: dict[str, dict[str, float]]) -> str:
    cols = ["trajectory_ade", "trajectory_fde", "pose_ade", "pose_fde", "pose_mpjpe_ade"]
    lines = [
        f"### {name} ({int(results['_windows']['count'])} windows, metres)",
        "",
        "| method | " + " | ".join(cols) + " |",
        "|---" * (len(cols) + 1) + "|",
    ]
    for method, m in results.items():
        if not method.startswith("_"):
            lines.append(f"| {method} | " + " | ".join(f"{m[c]:.3f}" for c in cols) + " |")
    return "\n".join(lines)


def cmd_eval(args: argparse.Namespace) -> int:
    predictor = Predictor.load(args.weights, threads=args.threads)
    names = args.recording
    if not names:
        training = json.loads(predictor.metadata.get("training", "{}"))
        names = list(training.get("test_recordings", []))
        if args.lafan:
            names += ["lafan1/test", "lafan1/test2"]
    if not names:
        print("no recording given and the weights name no test recording: pass --recording", file=sys.stderr)
        return 2
    out = {}
    for name in names:
        results = evaluate_recording(predictor, name)
        out[name] = results
        print(format_table(name, results))
        print()
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


def cmd_fetch(args: argparse.Namespace) -> int:
    from .data import fetch

    fetch.fetch(args.cache_dir)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="stpotr", description="Human trajectory and pose prediction.")
    sub = ap.add_subparsers(dest="command", required=True)
    f = sub.add_parser("fetch", help="download the real motion recordings into the cache folder")
    f.add_argument("--cache-dir", default=None, help="default: $STPOTR_DATA or ~/.cache/stpotr")
    f.set_defaults(func=cmd_fetch)
    e = sub.add_parser("eval", help="predict real recordings and print the error against the truth")
    e.add_argument("--weights", default=None, help="a .safetensors file (default: the bundled model)")
    e.add_argument("--recording", action="append", default=[], help="a recording name (repeatable)")
    e.add_argument("--lafan", action="store_true", help="also evaluate on both LAFAN1 takes")
    e.add_argument("--threads", type=int, default=1)
    e.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    e.set_defaults(func=cmd_eval)
    args = ap.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
