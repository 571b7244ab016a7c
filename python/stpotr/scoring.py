"""A model scored on a folder of recordings (`stpotr eval --data`, and the table `stpotr
finetune` ends with): beside the bundled default, constant velocity and the velocity blend the
weights carry, the hip and pose errors at 2 s and at the start, the facing beside holding the
heading, and where the weights carry a spread how well it covers the truth."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

import numpy as np

from . import metrics
from .predictor import SPREAD_FIELDS, Prediction, Predictor, predict_all

FACING_S = (0.5, 1, 2)  # s: `stpotr eval --data`'s facing columns (degrees)
# `stpotr eval --data`'s spread columns: the coverage of this level's region, and the hip's NLL.
SPREAD_LEVEL = 0.9
SPREAD_LEVELS = (0.5, SPREAD_LEVEL, 0.95)  # the regions scored; SPREAD_LEVEL's is shown


Spread = tuple[dict[str, np.ndarray], dict[str, np.ndarray]]  # the spread of every window, its radii


def radius_of(predictor: Predictor, levels: tuple[float, ...]) -> dict[str, np.ndarray]:
    """region -> (n_out, len(levels)): the model's calibrated radii (`Predictor.spread_radius`)."""
    regions: tuple[Literal["hip", "joints", "facing"], ...] = ("hip", "joints", "facing")
    return {w: np.stack([predictor.spread_radius(w, lv) for lv in levels], axis=1) for w in regions}


def spreads_of(predictor: Predictor, mine: Prediction, x: np.ndarray) -> dict[str, Spread]:
    """How sure: the model's own spread (of its predictions `mine`) and constant velocity's
    Gaussian as fitted beside it (for the windows `x`), where the weights carry them."""
    out: dict[str, Spread] = {}
    if predictor.has_spread:
        radius = radius_of(predictor, SPREAD_LEVELS)
        out["stpotr"] = ({n: getattr(mine, n) for n in SPREAD_FIELDS}, radius)
    baseline = training_record(predictor).get("spread", {}).get("constant_velocity")
    if baseline:
        from .train.spread import Spread as Fitted

        cv = Fitted.from_dict(baseline)
        out["constant velocity"] = (cv.predict(x), cv.radius_at(SPREAD_LEVELS))
    return out


def spread_cells(
    spread: Spread, p: np.ndarray, y: np.ndarray, keep: np.ndarray | None = None
) -> dict[str, float]:
    """The hip's coverage of its SPREAD_LEVEL ellipse and its mean NLL, over the windows `keep`
    selects (all without it)."""
    values, radius = spread
    if keep is not None:
        values, p, y = {k: v[keep] for k, v in values.items()}, p[keep], y[keep]
    s = metrics.spread_scores(p, y, values, radius, SPREAD_LEVELS)
    return {
        "hip_in_90": float(s["hip"]["all"][SPREAD_LEVELS.index(SPREAD_LEVEL)]),
        "hip_nll": float(s["nll"].mean()),
    }


def training_record(predictor: Predictor) -> dict[str, Any]:
    """What the weights say of their training: the baselines' fitted parameters among it."""
    return dict(json.loads(predictor.metadata.get("training", "{}")))


# `stpotr eval --data`: what the table compares, and the start of the prediction it shows.
ANCHOR_S = (0.1, 0.5)
BUNDLED = "bundled default"


def folder_windows(folder: str, n_in: int, n_out: int) -> tuple[np.ndarray, np.ndarray, list[str], list[str]]:
    """Every whole window without a missing joint of the recordings in `folder`
    (`stpotr.data.folder.usable`), the files used, and for each file refused one line why."""
    from .data import folder as user
    from .data import recording_windows

    recs, used, refused = user.usable(folder, n_in, n_out)
    x, y = recording_windows(recs, n_in, n_out)
    whole = np.isfinite(x).all(axis=(1, 2, 3)) & np.isfinite(y).all(axis=(1, 2, 3))
    return x[whole], y[whole], [f.name for f in used], refused


def evaluate_folder(predictor: Predictor, folder: str, batch: int = 256) -> dict[str, Any]:
    """`stpotr eval --data`: the model on a folder of recordings beside the bundled default (when
    it is another file), constant velocity and the velocity blend the weights carry, over every
    window of every usable recording."""
    from .predictor import default_predictor, default_weights_path

    n_in, n_out = predictor.history_frames, predictor.n_out
    bundled = default_predictor()
    frames = max(n_in, bundled.history_frames)
    x, y, used, refused = folder_windows(folder, frames, n_out)

    def seen(frames_read: int) -> np.ndarray:
        return np.ascontiguousarray(x[:, frames - frames_read :])

    mine = predict_all(predictor, seen(n_in), batch)
    methods = {"this model": mine.joints}
    same = predictor.path is not None and Path(predictor.path).resolve() == default_weights_path().resolve()
    if not same:
        methods[BUNDLED] = predict_all(bundled, seen(bundled.history_frames), batch).joints
    methods["constant velocity"] = metrics.constant_velocity(seen(n_in), n_out)
    blend = training_record(predictor).get("velocity_blend", {}).get("gains")
    if blend:
        methods[metrics.BLEND] = metrics.velocity_blend(seen(n_in), n_out, **blend)
    scored = metrics.score(methods, y)
    # How sure: the model's own spread, and constant velocity's as fitted beside it.
    spreads = spreads_of(predictor, mine, x)
    names = {"stpotr": "this model", "constant velocity": "constant velocity"}
    cells = {names[m]: spread_cells(s, methods[names[m]], y) for m, s in spreads.items()}
    rows = {}
    for name, r in scored.items():
        hip, pose = r["per_frame"]["trajectory"], r["per_frame"]["pose"]
        rows[name] = {
            "hip_at_2s": r["summary"]["trajectory_fde"],
            "pose": r["summary"]["pose_ade"],
            **{f"hip_at_{t:g}s": hip[round(t * 10) - 1] for t in ANCHOR_S},
            **{f"pose_at_{t:g}s": pose[round(t * 10) - 1] for t in ANCHOR_S},
            **{f"facing_at_{t:g}s": r["summary"][f"facing_at_{t:g}s"] for t in FACING_S},
            **cells.get(name, {}),
        }
    # Where the person will face: beside the models, holding the last observed facing.
    hold = metrics.hold_heading(seen(n_in), y)["summary"]
    rows[metrics.HOLD] = {f"facing_at_{t:g}s": hold[f"facing_at_{t:g}s"] for t in FACING_S}
    return {"folder": str(folder), "windows": len(x), "used": used, "refused": refused, "methods": rows}


def format_folder(result: dict[str, Any]) -> str:
    """`evaluate_folder`'s table, and whether the model beats the bundled default."""
    cols = [
        "hip_at_2s",
        "pose",
        *(f"hip_at_{t:g}s" for t in ANCHOR_S),
        *(f"pose_at_{t:g}s" for t in ANCHOR_S),
    ]
    heads = [
        "hip at 2 s",
        "pose (mean)",
        *(f"hip at {t:g} s" for t in ANCHOR_S),
        *(f"pose at {t:g} s" for t in ANCHOR_S),
    ]
    cols += [f"facing_at_{t:g}s" for t in FACING_S]
    heads += [f"facing at {t:g} s (deg)" for t in FACING_S]
    if any("hip_nll" in m for m in result["methods"].values()):
        cols += ["hip_in_90", "hip_nll"]
        heads += [f"hip in its {SPREAD_LEVEL:.0%} ellipse", "hip NLL"]
    lines = [
        f"### {result['folder']}: {result['windows']} windows of {len(result['used'])} recording(s), metres",
        "",
        "| method | " + " | ".join(heads) + " |",
        "|---" * (len(cols) + 1) + "|",
    ]
    for name, m in result["methods"].items():
        shown = [
            ("-" if c not in m else f"{m[c]:.1f}" if c.startswith("facing") else f"{m[c]:.3f}") for c in cols
        ]
        lines.append(f"| {name} | " + " | ".join(shown) + " |")
    lines.append("")
    if result["refused"]:
        lines += ["Refused: " + "; ".join(result["refused"]), ""]
    mine, base = result["methods"]["this model"], result["methods"].get(BUNDLED)
    if base is not None:
        better = [k for k in ("hip_at_2s", "pose") if mine[k] < base[k]]
        if len(better) == 2:
            verdict = "better than the bundled default on both the 2 s hip error and the pose error"
        elif better:
            which = "the 2 s hip error" if better == ["hip_at_2s"] else "the pose error"
            verdict = f"better than the bundled default only on {which}"
        else:
            verdict = "not better than the bundled default"
        lines.append(
            f"This model is {verdict} (hip {mine['hip_at_2s']:.3f} against {base['hip_at_2s']:.3f} m, "
            f"pose {mine['pose']:.3f} against {base['pose']:.3f} m)."
        )
    return "\n".join(lines)
