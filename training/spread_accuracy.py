"""How well the prediction's spread is calibrated on the held-out recordings (computed once, after
the choice on validation; a benchmark of honesty, not a selection).

    python -m training.spread_accuracy [--weights FILE] --out docs/results

For each test set (LAFAN1 `test` and `test2`, the held-out permissive takes): the coverage of the
hip's 50 / 90 / 95 % ellipses, the joints' spheres and the facing's intervals, overall, at 0.5 / 1
/ 2 s and per tercile of the observed speed and turn rate; the hip's negative log-likelihood and
the mean area of its 90 % ellipse. The spread is the Rust core's (`Predictor.predict`); beside it,
constant velocity with the per-frame Gaussian `stpotr.train.spread` fitted for it on the same
validation people (the new bodies of the selection protocol), as the weights' record holds it.
Writes `spread.md`, `spread.json` and `spread_reliability.png` (nominal against observed
coverage) into `--out`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from stpotr import Predictor, metrics
from stpotr.atomic import FileSet
from stpotr.scoring import SPREAD_LEVELS, spreads_of, training_record
from stpotr.train import dataset
from stpotr.train import spread as sp

LEVELS = SPREAD_LEVELS  # the regions reported
AT = {"0.5 s": 4, "1 s": 9, "2 s": 19}


def scores(
    spread: dict[str, np.ndarray],
    radius: dict[str, np.ndarray],
    x: np.ndarray,
    pred: np.ndarray,
    y: np.ndarray,
) -> dict[str, Any]:
    """`metrics.spread_scores`, and the coverage per tercile of the observed speed and turn rate."""
    res = metrics.spread_scores(pred, y, spread, radius, LEVELS)
    f = sp.features(x)
    res["terciles"] = {}
    for name, col in (("speed", 1), ("turn", 2)):
        tercile = np.digitize(f[:, col], np.quantile(f[:, col], [1 / 3, 2 / 3]))
        parts = [
            metrics.spread_scores(
                pred[tercile == t],
                y[tercile == t],
                {k: v[tercile == t] for k, v in spread.items()},
                radius,
                LEVELS,
            )
            for t in range(3)
        ]
        res["terciles"][name] = {region: [p[region]["all"] for p in parts] for region in sp.REGION}
    # The facing's own slices: windows whose true facing turns by more than 30 degrees, and the rest.
    turning = metrics.turning(x, y)
    res["turning"] = {}
    for label, keep in (("turning", turning), ("not turning", ~turning)):
        if keep.any():
            part = metrics.spread_scores(
                pred[keep], y[keep], {k: v[keep] for k, v in spread.items()}, radius, LEVELS
            )
            res["turning"][label] = {region: part[region]["all"] for region in sp.REGION}
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", default=None, help="default: the bundled model")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    model = Predictor.load(args.weights)
    if not model.has_spread or "constant_velocity" not in training_record(model).get("spread", {}):
        raise SystemExit(f"{model.path} carries no spread and baseline (python -m stpotr.train.spread)")
    n_in, n_out = model.history_frames, model.n_out
    sets = dataset.test_sets("cross_dataset") + dataset.test_sets("permissive")
    results: dict[str, Any] = {}
    for name, recs in sets:
        x, y = dataset.windows_of_recordings(recs, n_in)
        mine = model.predict(x)
        # The model's spread, and constant velocity's as fitted beside it (its file's record).
        spreads = spreads_of(model, mine, x)
        preds = {"stpotr": mine.joints, "constant velocity": metrics.constant_velocity(x, n_out)}
        results[name] = {"windows": len(x)} | {m: scores(*spreads[m], x, preds[m], y) for m in preds}
    args.out.mkdir(parents=True, exist_ok=True)
    with FileSet() as files:
        files.add_text(args.out / "spread.md", report(results, model))
        files.add_text(args.out / "spread.json", json.dumps(results, indent=1, default=_plain) + "\n")
        files.add_drawn(args.out / "spread_reliability.png", lambda p: reliability(results, p))
        files.commit()
    print(report(results, model))
    return 0


def _plain(v: Any) -> Any:
    return v.tolist() if isinstance(v, np.ndarray) else float(v)


def report(results: dict[str, Any], model: Predictor) -> str:
    lines = [
        "# How sure the prediction is: the spread's calibration on the held-out recordings",
        "",
        "Made by `python -m training.spread_accuracy --out docs/results` (once, after the spread's",
        f"design was chosen on validation people). Model: `{Path(str(model.path)).name}`. Coverage:",
        "the fraction of windows (joints: of windows x joints) inside the 50 / 90 / 95 % region;",
        "NLL: the hip's mean Gaussian negative log-likelihood (nats, lower is better); area: the",
        "mean area of the hip's 90 % ellipse (m^2). Constant velocity carries the per-frame",
        "Gaussian fitted for it on the same validation people.",
        "",
    ]
    for name, r in results.items():
        lines += [f"## {name} ({r['windows']} windows)", ""]
        lines += ["| method | region | all: 50 / 90 / 95 % | " + " | ".join(f"90 % @{t}" for t in AT) + " |"]
        lines += ["|---" * (3 + len(AT)) + "|"]
        for method in ("stpotr", "constant velocity"):
            for region in ("hip", "joints", "facing"):
                c = r[method][region]
                overall = " / ".join(f"{v:.2f}" for v in c["all"])
                at = " | ".join(f"{c['per_frame'][1][k]:.2f}" for k in AT.values())
                lines.append(f"| {method} | {region} | {overall} | {at} |")
        lines += ["", "| method | " + " | ".join(f"hip NLL / 90 % area @{t}" for t in AT) + " |"]
        lines += ["|---" * (1 + len(AT)) + "|"]
        for method in ("stpotr", "constant velocity"):
            m = r[method]
            cells = " | ".join(f"{m['nll'][k]:.2f} / {m['area'][k]:.3f}" for k in AT.values())
            lines.append(f"| {method} | {cells} |")
        lines += [
            "",
            "90 % coverage in the turning windows (the true facing turns by over 30 degrees) and the rest:",
            "",
        ]
        lines += ["| method | slice | hip | joints | facing |", "|---|---|---|---|---|"]
        for method in ("stpotr", "constant velocity"):
            for label, c in r[method]["turning"].items():
                cells = " | ".join(f"{c[g][1]:.2f}" for g in ("hip", "joints", "facing"))
                lines.append(f"| {method} | {label} | {cells} |")
        lines += [
            "",
            "Hip coverage of the 90 % ellipse by tercile (slow, middle, fast; turning least ... most):",
            "",
        ]
        lines += ["| method | speed terciles | turn-rate terciles |", "|---|---|---|"]
        for method in ("stpotr", "constant velocity"):
            t = r[method]["terciles"]
            sp_ = " / ".join(f"{v[1]:.2f}" for v in t["speed"]["hip"])
            tr = " / ".join(f"{v[1]:.2f}" for v in t["turn"]["hip"])
            lines.append(f"| {method} | {sp_} | {tr} |")
        lines.append("")
    lines += ["![reliability](spread_reliability.png)", ""]
    return "\n".join(lines)


def reliability(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot([0, 1], [0, 1], color="grey", lw=1, label="calibrated")
    for name, r in results.items():
        c = r["stpotr"]["hip"]["all"]
        ax.plot(LEVELS, c, marker="o", label=f"stpotr, {name}")
        c = r["constant velocity"]["hip"]["all"]
        ax.plot(LEVELS, c, marker="x", ls="--", label=f"constant velocity, {name}")
    ax.set_xlabel("nominal coverage of the hip's ellipse")
    ax.set_ylabel("observed coverage")
    ax.set_xlim(0.4, 1.0)
    ax.set_ylim(0.4, 1.0)
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
