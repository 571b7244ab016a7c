"""Calibrate a trained model's output terms on validation data (never on a test set).

    python -m training.calibrate runs/sel/x.safetensors --gains --out runs/sel/x_gains.safetensors
    python -m training.calibrate runs/bundled/raw.safetensors --gains-from runs/sel/x_gains.safetensors ...

`--gains` fits per output frame the weight of each term of the prediction (`frame.Gains`: the
network's pose and hip residuals, the pose's and hip's prior velocities, and the hip's velocity over
the last observed interval, constant velocity's) by weighted least squares on the validation
groups: each group's squared errors over the best of zero and constant velocity's at that frame,
so that every group counts alike, as in the score. The score stored is cross-fitted (each half of
every group predicted with gains fitted on the other half), the gains kept are fitted on all of it.
`--noise M` fits them on what a pose tracker reports: every observed frame of the validation
windows with Gaussian noise of M metres per coordinate (one fixed draw), the future they are scored
against clean, for the model and the velocity blend alike (the scores' yardstick, the baselines'
errors, stays the clean windows'). `--gains-from` copies the gains of another file (a model of
the same recipe fitted on validation data that this one trained on).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import operator
import sys
from functools import reduce
from pathlib import Path
from typing import Any

import numpy as np
import torch

from stpotr import metrics
from stpotr.train import export, frame, validation

# The smoothness penalty's grid (`solve`), chosen by the cross-fitted score.
SMOOTH_GRID = (0.0, 0.1, 1.0, 10.0, 100.0, 1000.0)
TERMS = ("pose_residual", "pose_prior", "hip_residual", "hip_prior", "hip_last")
# The optional sixth term (`--vertical`): the hip's vertical velocity over the last interval (the
# velocity blend's optional term has the same name).
VERTICAL = metrics.BLEND_VERTICAL
# The optional seventh term (`--hip-history FRAMES`): the hip's ground velocity fitted over every
# frame a prediction reads (`FRAMES`, the config's `history`).
HISTORY = "hip_history"
# Which terms move the hip-relative pose and which the hip (every joint with it): the model's,
# and the velocity blend baseline's (`stpotr.metrics.velocity_blend`).
Parts = dict[str, tuple[str, ...]]
MODEL_PARTS: Parts = {"pose": TERMS[:2], "hip": TERMS[2:]}
BLEND_PARTS: Parts = {"pose": metrics.BLEND_TERMS[:2], "hip": metrics.BLEND_TERMS[2:]}


def with_vertical(parts: Parts) -> Parts:
    """`parts` with the hip's vertical term (`--vertical`) after its other hip terms."""
    return {"pose": parts["pose"], "hip": (*parts["hip"], VERTICAL)}


def with_history(parts: Parts) -> Parts:
    """The model's `parts` with the hip's long velocity fit (`--hip-history`) last."""
    return {"pose": parts["pose"], "hip": (*parts["hip"], HISTORY)}


def names_of(parts: Parts) -> tuple[str, ...]:
    return (*parts["pose"], *parts["hip"])


Terms = dict[str | None, np.ndarray]  # each term alone (None: the held last frame), (B, N, 17, 3)


def unit_gains(n_out: int, term: str | None, names: tuple[str, ...] = TERMS) -> dict[str, np.ndarray]:
    """Gains that keep only `term` (weight 1 in every frame; None: no term, the held last frame)."""
    return {t: np.full(n_out, 1.0 if t == term else 0.0) for t in names}


@torch.no_grad()
def model_terms(
    model: export.Network, stats: frame.Stats, x: np.ndarray, names: tuple[str, ...] = TERMS
) -> Terms:
    """World predictions (B, N, 17, 3) with each term of `names` alone (`unit_gains`); the
    prediction is affine in the gains, so any gains' prediction is held + sum_t g_t (alone_t - held)."""
    n_out = model.cfg.n_out
    fc = dataclasses.replace(frame.FrameConfig.of(model.cfg), gains=frame.Gains(**unit_gains(n_out, None)))
    out: dict[str | None, list[np.ndarray]] = {t: [] for t in (None, *names)}
    x = frame.observed(x, frame.frames_read(model.cfg))
    for i in range(0, len(x), 2048):
        prep, px, tx = frame.prepare(x[i : i + 2048], fc, stats, n_out)
        pose_out, traj_out = model(torch.from_numpy(px).float(), torch.from_numpy(tx).float())
        po, to = pose_out[-1].double().numpy(), traj_out[-1].double().numpy()
        for t in out:
            prep.gains = frame.Gains(**unit_gains(n_out, t, names))
            out[t].append(frame.finish(po, to, prep, stats))
    return {t: np.concatenate(v) for t, v in out.items()}


def blend_terms(x: np.ndarray, n_out: int, names: tuple[str, ...] = metrics.BLEND_TERMS) -> Terms:
    """The velocity blend's terms alone, as `model_terms`."""
    out: Terms = {None: metrics.zero_velocity(x, n_out)}
    out.update({t: metrics.velocity_blend(x, n_out, **unit_gains(n_out, t, names)) for t in names})
    return out


def split(world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World joints (B, N, 17, 3) -> hip (B, N, 3) and hip-relative pose (B, N, 48)."""
    return world[:, :, 0], (world[:, :, 1:] - world[:, :, :1]).reshape(*world.shape[:2], -1)


Equations = dict[str, tuple[np.ndarray, np.ndarray]]


def normal_equations(
    terms: Terms,
    y: np.ndarray,
    rows: np.ndarray,
    parts: Parts = MODEL_PARTS,
) -> Equations:
    """Per part (hip, pose) and output frame, the weighted normal equations (A, b) of the gains
    over the windows `rows`; each window weighed by 1 / (its group's windows x the best of zero
    and constant velocity's mean squared error there). `terms` holds a "hip_last" term."""
    n = y.shape[1]
    (h0, p0), (hy, py) = split(terms[None][rows]), split(y[rows])
    cv_hip = h0 + (np.arange(n) + 1.0)[None, :, None] * (split(terms["hip_last"][rows])[0] - h0)
    out = {}
    for part, base, target in (("pose", p0, py), ("hip", h0, hy)):
        which = 0 if part == "hip" else 1
        basis = np.stack([split(terms[t][rows])[which] - base for t in parts[part]], -1)  # (B, N, D, T)
        r = target - base
        mse = (r**2).sum(-1).mean(0)  # the held frame (zero velocity)
        if part == "hip":
            mse = np.minimum(mse, ((hy - cv_hip) ** 2).sum(-1).mean(0))
        w = 1.0 / (len(r) * np.maximum(mse, 1e-12))  # (N,)
        wb = basis
        a = np.einsum("bndt,bnds->nts", wb, basis) * w[:, None, None]
        b = np.einsum("bndt,bnd->nt", wb, r) * w[:, None]
        out[part] = (a, b)
    return out


def solve(
    eqs: list[Equations], n_out: int, smooth: float, parts: Parts = MODEL_PARTS
) -> dict[str, np.ndarray]:
    """The gains that minimise the summed weighted squared errors of `eqs` (one per group) plus
    `smooth` x (the mean diagonal of the equations) x the squared second differences of every
    term's gains over the frames: a prediction whose terms' weights jump from frame to frame
    jerks, and neighbouring frames carry nearly the same information."""
    g: dict[str, np.ndarray] = {}
    d2 = np.diff(np.eye(n_out), 2, axis=0)  # (N - 2, N)
    for part, names in parts.items():
        a = reduce(operator.add, (e[part][0] for e in eqs))  # (N, T, T)
        b = reduce(operator.add, (e[part][1] for e in eqs))  # (N, T)
        t = len(names)
        big = np.zeros((n_out * t, n_out * t))  # unknowns ordered (term, frame)
        for k in range(n_out):
            big[k::n_out, k::n_out] = a[k]
        diag = float(np.mean(np.diagonal(big)))
        big += 1e-9 * diag * np.eye(len(big))  # terms that coincide (2-frame priors) split alike
        for i in range(t):
            big[i * n_out : (i + 1) * n_out, i * n_out : (i + 1) * n_out] += smooth * diag * d2.T @ d2
        x = np.linalg.solve(big, b.T.reshape(-1)).reshape(t, n_out)
        g.update({name: x[i] for i, name in enumerate(names)})
    return g


def combine_terms(
    terms: Terms, gains: dict[str, np.ndarray], rows: np.ndarray | slice = slice(None)
) -> np.ndarray:
    """The prediction of `gains` from the terms alone (affine: held + sum_t g_t (alone_t - held))."""
    held = terms[None][rows]
    pred = held.copy()
    for t, g in gains.items():
        pred += np.asarray(g)[None, :, None, None] * (terms[t][rows] - held)
    return pred


def fit_rows(
    terms: dict[str, Terms],
    groups: dict[str, validation.ValGroup],
    rows: list[tuple[str, np.ndarray]],
    smooth: float,
    parts: Parts,
) -> dict[str, np.ndarray]:
    """The gains fitted by least squares on the windows of `rows` (group name, row mask; each pair
    one set of normal equations, weighed on its own)."""
    n_out = next(iter(groups.values())).y.shape[1]
    eqs = [normal_equations(terms[n], groups[n].y, r, parts) for n, r in rows]
    return solve(eqs, n_out, smooth, parts)


def fit(
    terms: dict[str, Terms],
    groups: dict[str, validation.ValGroup],
    parts: Parts,
    score: str,
) -> tuple[dict[str, np.ndarray], dict]:
    """Gains by `fit_rows` on the validation groups (those the score counts), the smoothness
    chosen on the cross-fitted score: each half of every group predicted with gains fitted on the
    other half. Returns the gains fitted on all of it and the report."""
    scored = [n for n, g in groups.items() if len(g.x) >= validation.MIN_SCORED_WINDOWS] or list(groups)
    halves = {n: np.arange(len(g.x)) < len(g.x) // 2 for n, g in groups.items()}
    curve = []
    for smooth in SMOOTH_GRID:
        fold = {
            h: fit_rows(terms, groups, [(n, halves[n] == h) for n in scored], smooth, parts)
            for h in (True, False)
        }
        cross = {}
        for n, g in groups.items():
            pred = np.empty_like(terms[n][None])
            for h in (True, False):  # each half predicted by the other half's gains
                rows = halves[n] == h
                pred[rows] = combine_terms(terms[n], fold[not h], rows)
            cross[n] = validation.group_ratios(pred, g)
        curve.append((validation.combine(cross, score), smooth, cross))
        print(f"smooth {smooth}: cross-fitted score {curve[-1][0]:.4f}", file=sys.stderr)
    best, smooth, cross = min(curve, key=lambda c: c[0])
    # Both halves' equations, each weighed on its own, as the folds were.
    both = [(n, halves[n] == h) for h in (True, False) for n in scored]
    full = fit_rows(terms, groups, both, smooth, parts)
    fitted = {n: validation.group_ratios(combine_terms(terms[n], full), g) for n, g in groups.items()}
    report = {
        "val_score": best,
        "val_parts": cross,
        "smooth": smooth,
        "smooth_scores": {str(c[1]): c[0] for c in curve},
        "loss": "squared",  # what the fit minimises (files from when the norm was an option say which)
        "fitted_score": validation.combine(fitted, score),
    }
    return full, report


def replaced(model: export.Network, **changes: object) -> export.Network:
    """The same network (its weights) with these config fields changed, in eval mode."""
    out = export.network(model.cfg.replace(**changes))
    out.load_state_dict(model.state_dict())
    return out.eval()


NOISE_SEED = 0


def noisy(groups: dict[str, validation.ValGroup], noise: float) -> dict[str, validation.ValGroup]:
    """The groups with Gaussian noise of `noise` m per coordinate on every observed frame (one
    draw from NOISE_SEED, in the groups' order), the futures and the baselines' numbers as they were."""
    if noise < 0 or not np.isfinite(noise):
        raise ValueError(f"noise must be a finite number >= 0, got {noise}")
    if noise == 0:
        return groups
    rng = np.random.default_rng(NOISE_SEED)
    return {n: dataclasses.replace(g, x=g.x + rng.normal(0.0, noise, g.x.shape)) for n, g in groups.items()}


def fit_gains(
    path: Path,
    data: str,
    score: str,
    vertical: bool = False,
    history: int | None = None,
    hip_history: int | None = None,
    noise: float = 0.0,
) -> tuple[frame.Gains, dict, dict]:
    """The model's gains (`fit`; with `vertical`, the sixth term too; with `hip_history`, the hip's
    velocity over that many frames, which the model then reads) on the validation groups of `data`
    (windows of `history` observed frames, the frames the model reads by default) and their
    report; and the velocity blend baseline's, fitted the same way on the same windows (with
    `noise`, both on the same noisy observations: `noisy`)."""
    model, stats, _ = export.load(path)
    if hip_history:
        model = replaced(model, history=hip_history)
    groups = noisy(validation.load_groups(data, history or frame.frames_read(model.cfg)), noise)
    # The strongest simple baseline gets the same terms as the model's gains (its velocity fit
    # spans every frame of the windows, as the model's `hip_history` does).
    parts, blend_parts = (with_vertical(p) if vertical else p for p in (MODEL_PARTS, BLEND_PARTS))
    if hip_history:
        parts = with_history(parts)
    terms = {n: model_terms(model, stats, g.x, names_of(parts)) for n, g in groups.items()}
    gains, report = fit(terms, groups, parts, score)
    n_out = model.cfg.n_out
    blend_terms_of = {n: blend_terms(g.x, n_out, names_of(blend_parts)) for n, g in groups.items()}
    blend, blend_report = fit(blend_terms_of, groups, blend_parts, score)
    baseline = {"gains": {k: [float(v) for v in g] for k, g in blend.items()}, "validation": data}
    baseline.update({k: blend_report[k] for k in ("val_score", "smooth", "fitted_score", "loss")})
    return frame.Gains(**gains), report, baseline


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument(
        "--data", default="selection", help="the protocol whose validation the gains are fitted on"
    )
    ap.add_argument("--gains", action="store_true", help="fit per-frame gains")
    ap.add_argument("--gains-from", type=Path, default=None, help="copy the gains of this file")
    ap.add_argument(
        "--vertical", action="store_true", help="--gains: also weigh the hip's last vertical velocity"
    )
    ap.add_argument(
        "--history",
        type=int,
        default=None,
        help="observed frames per validation window (default: the frames the model reads; more, to "
        "score models of different n_in on the same windows)",
    )
    ap.add_argument(
        "--hip-history",
        type=int,
        default=None,
        metavar="FRAMES",
        help="--gains: also weigh the hip's velocity fitted over FRAMES observed frames (the model "
        "then reads FRAMES, its network the last n_in)",
    )
    ap.add_argument(
        "--noise",
        type=float,
        default=0.0,
        metavar="M",
        help="--gains: fit on observed frames with Gaussian noise of M metres per coordinate",
    )
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    model, stats, meta = export.load(args.weights)
    info = json.loads(meta.get("training", "{}"))
    if not (args.gains or args.gains_from):
        raise SystemExit("say --gains to fit per-frame gains, or --gains-from FILE to copy them")
    cal: dict[str, Any]
    if args.gains_from:
        source_model, _, source_meta = export.load(args.gains_from)
        if source_model.cfg.gains is None:
            raise SystemExit(f"{args.gains_from} has no gains")
        gains, cal = source_model.cfg.gains, {"gains_from": str(args.gains_from)}
        frames = source_model.cfg.history
        source_info = json.loads(source_meta.get("training", "{}"))
        if "velocity_blend" in source_info:
            info["velocity_blend"] = source_info["velocity_blend"]
    else:
        gains, report, info["velocity_blend"] = fit_gains(
            args.weights,
            args.data,
            info.get("score", "fde"),
            args.vertical,
            args.history,
            args.hip_history,
            args.noise,
        )
        frames = args.hip_history
        cal = {"gains": "least squares per output frame", "validation": args.data}
        if args.history:
            cal["history"] = args.history
        if args.noise:
            cal["noise_m"] = args.noise
        cal.update({k: report[k] for k in ("fitted_score", "smooth", "smooth_scores", "loss")})
        cal["uncalibrated"] = {"val_score": info.get("val_score"), "val_parts": info.get("val_parts")}
        info["val_score"], info["val_parts"] = report["val_score"], report["val_parts"]
        print(
            f"gains: cross-fitted score {report['val_score']:.4f}, fitted {report['fitted_score']:.4f}",
            file=sys.stderr,
        )
    info["calibration"] = {**cal, **gains.as_dict()}
    # A `hip_history` row reads more frames than the network (None: n_in).
    calibrated = replaced(model, gains=gains, history=frames)
    export.save(calibrated, stats, args.out, info)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
