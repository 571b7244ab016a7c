"""What reduced-precision weights cost in accuracy: the bundled model at every precision, on every
held-out window.

    python -m training.precision [--weights PATH] [--out docs/results/precision]

For each held-out set of the cross-dataset and permissive protocols (LAFAN1 `test` and `test2`, the
climb and the walk; LAFAN1 when fetched), every window is predicted with the bundled model loaded at
f32, bf16, f16 and int8 (`Predictor.load(precision=...)`). Reported per reduced precision: the deviation of
every predicted joint from the f32 prediction (Euclidean, metres: max over every joint, frame and
window; mean; the worst window's mean), and the change of every accuracy number of the tables
(hip FDE 2 s, pose ADE, and the errors 0.1 s and 0.5 s ahead, on all windows and the walking ones)
against f32's. Nothing here chooses a model; the README's advice on which precision to use rests
on these numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, get_args

import numpy as np

import stpotr
from stpotr import metrics
from stpotr.predictor import Precision
from stpotr.train import dataset
from training import evaluate

PRECISIONS = get_args(Precision)  # f32 first: the reference
SETS = ("cross_dataset", "permissive")


def held_out(frames: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, histories of `frames` frames, futures) of every held-out set on this machine."""
    out = []
    for protocol in SETS:
        try:
            sets = dataset.test_sets(protocol)
        except (FileNotFoundError, KeyError) as e:
            print(f"skipping {protocol}: {e}", file=sys.stderr)
            continue
        for name, recs in sets:
            x, y = evaluate.windows(recs, frames)
            out.append((name, x, y))
    return out


def numbers(pred: np.ndarray, x: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """Every accuracy number of a table row, per slice: `slice/quantity`."""
    out = {}
    for slice_name, keep in metrics.slices(x).items():
        s = metrics.score({"m": pred}, y, keep)["m"]["summary"]
        out.update({f"{slice_name}/{k}": float(v) for k, v in s.items()})
    return out


def study(weights: str | None = None) -> dict[str, Any]:
    models = {p: stpotr.Predictor.load(weights, precision=p) for p in PRECISIONS}  # type: ignore[arg-type]
    result: dict[str, Any] = {}
    for name, x, y in held_out(models["f32"].history_frames):
        preds = {
            p: evaluate.predict_all(evaluate.Method(p, lambda h, m=m: m.predict(h).joints, ""), x)
            for p, m in models.items()
        }
        ref = numbers(preds["f32"], x, y)
        entry: dict[str, Any] = {"windows": len(x), "f32": ref}
        for p in PRECISIONS[1:]:
            dev = np.linalg.norm(preds[p] - preds["f32"], axis=-1)  # (B, 20, 17)
            got = numbers(preds[p], x, y)
            change = {k: 100.0 * (got[k] / ref[k] - 1.0) for k in ref if ref[k] > 0}
            entry[p] = {
                "max_deviation_m": float(dev.max()),
                "mean_deviation_m": float(dev.mean()),
                "worst_window_mean_m": float(dev.reshape(len(x), -1).mean(axis=1).max()),
                "numbers": got,
                "change_percent": change,
                "max_abs_change_percent": max(abs(v) for v in change.values()),
            }
        result[name] = entry
        print(name, {p: entry[p]["max_deviation_m"] for p in PRECISIONS[1:]}, flush=True)
    return result


def markdown(result: dict[str, Any], command: str, model: str, note: str = "") -> str:
    lines = [
        f"# Reduced-precision weights: the accuracy cost ({model})",
        "",
        f"Made by `{command}`{f' ({note})' if note else ''}. Deviation: every predicted joint's "
        "distance from the f32 prediction, metres. Change: the largest relative change of any "
        "accuracy number (hip FDE 2 s, pose ADE, hip and pose 0.1 s and 0.5 s ahead; all and "
        "walking windows) against f32.",
        "",
        "| held-out set | windows | precision | max deviation (m) | mean deviation (m) "
        "| worst window, mean (m) | largest change of an accuracy number | that number |",
        "|---|---:|---|---:|---:|---:|---:|---|",
    ]
    for name, e in result.items():
        for p in PRECISIONS[1:]:
            r = e[p]
            worst = max(r["change_percent"], key=lambda k: abs(r["change_percent"][k]))
            lines.append(
                f"| {name} | {e['windows']} | {p} | {r['max_deviation_m']:.2e} | "
                f"{r['mean_deviation_m']:.2e} | {r['worst_window_mean_m']:.2e} | "
                f"{r['max_abs_change_percent']:.3f} % | {worst} "
                f"({e['f32'][worst]:.4f} -> {r['numbers'][worst]:.4f}) |"
            )
    return "\n".join(lines) + "\n"


def fixture_note(weights: str | None) -> str:
    """What a random-weight file of `benches/make_weights.py` is (its metadata names the fixture)."""
    if weights is None:
        return ""
    from safetensors import safe_open

    with safe_open(weights, "np") as f:
        fixture = json.loads((f.metadata() or {}).get("training", "{}")).get("fixture")
    if fixture is None:
        return ""
    return (
        f"`benches/make_weights.py`'s random-weight `{fixture}`: the deviation is the numerics', "
        "the accuracy numbers are a random model's"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", default=None, help="a .safetensors file (default: the bundled model)")
    ap.add_argument("--out", type=Path, default=Path("docs/results/precision"))
    args = ap.parse_args(argv)
    result = study(args.weights)
    command = "python -m training.precision " + " ".join(sys.argv[1:] if argv is None else argv)
    model = f"`{Path(args.weights).name}`" if args.weights else "the bundled model"
    text = markdown(result, command.strip(), model, fixture_note(args.weights))
    args.out.with_suffix(".json").write_text(json.dumps(result, indent=1) + "\n")
    args.out.with_suffix(".md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
