"""How sure a prediction is: per predicted frame, a ground-plane covariance of the hip, an
isotropic spread of each joint and a spread of the facing, conditional on what was observed,
calibrated on people the model never saw.

The model (the Python reference; the Rust core computes the same from a file's `spread`):
- **Features** of the observed history (`features`): the hip's ground speed over the last 0.4 s,
  the hip line's turn rate over the same 0.4 s (rad/s), and how much the speed changed from the
  0.4 s before (m/s), with a constant 1.
- **Variances**: for each frame k and quantity q, log v = beta_qk . features: the hip's error along
  and across the last observed facing (m^2), each joint's 3-D error (m^2 per axis) and the facing's
  (rad^2). `fit` finds beta by Newton's method on the Gaussian negative log-likelihood of
  residuals (a small model fitted on residuals).
- **Calibration** (`calibrate`): on other windows (people the model never saw), the empirical
  quantiles of each frame's normalised error (the hip's Mahalanobis distance, a joint's distance
  over its sigma, the facing's angle over its sigma) at `LEVELS`. The covariance and the sigmas
  are scaled so that the Gaussian 90 % region covers 90 % there; `radius` gives the region of
  any level in `LEVELS` as a multiple of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from stpotr import metrics
from stpotr.skeleton import RATE

FEATURES = ("bias", "speed", "turn", "speed_change")
OBSERVED = 4  # frames (0.4 s at 10 Hz) the speed and the turn rate are measured over
MIN_FRAMES = 2 * OBSERVED + 1  # the speed change compares two such spans
LEVELS = (0.5, 0.8, 0.9, 0.95, 0.99)
REFERENCE = 0.9  # the level the covariance and the sigmas are calibrated at
QUANTITIES = ("along", "across", "facing", "joints")
NEWTON_STEPS = 30
LOG_VARIANCE = 50.0  # log-variances are clamped to +-this, as the core does
RIDGE = 1e-3  # on the non-constant coefficients: a feature that never varies stays at 0


def features(history: np.ndarray) -> np.ndarray:
    """(B, len(FEATURES)) of world-frame histories (B, T, 17, 3), T >= MIN_FRAMES."""
    if history.shape[1] < MIN_FRAMES:
        raise ValueError(f"the spread reads {MIN_FRAMES} observed frames, got {history.shape[1]}")
    hip = history[:, :, 0, :2]
    span = OBSERVED / RATE
    now = np.linalg.norm(hip[:, -1] - hip[:, -1 - OBSERVED], axis=-1) / span
    before = np.linalg.norm(hip[:, -1 - OBSERVED] - hip[:, -1 - 2 * OBSERVED], axis=-1) / span
    face = metrics.facing(history[:, [-1 - OBSERVED, -1]])
    turn = np.radians(metrics.angle_error(face[:, 1], face[:, 0])) / span
    return np.stack([np.ones(len(hip)), now, turn, np.abs(now - before)], axis=-1)


def residuals(history: np.ndarray, pred: np.ndarray, true: np.ndarray) -> dict[str, np.ndarray]:
    """Squared errors per quantity: along, across, facing (B, N) and joints (B, N, 17)."""
    theta = metrics.facing(history[:, -1])
    u = np.stack([np.cos(theta), np.sin(theta)], axis=-1)[:, None]  # (B, 1, 2)
    r = true[:, :, 0, :2] - pred[:, :, 0, :2]
    along = (r * u).sum(-1)
    across = r[..., 1] * u[..., 0] - r[..., 0] * u[..., 1]
    facing = np.radians(metrics.facing_error(pred, true))
    joints = ((true - pred) ** 2).sum(-1)
    return {"along": along**2, "across": across**2, "facing": facing**2, "joints": joints}


def fit_log_variance(x: np.ndarray, r2: np.ndarray, dims: int) -> np.ndarray:
    """beta minimising the Gaussian NLL of errors whose squared norm is `r2` (B,), `dims` axes
    each of variance exp(x . beta)."""
    beta = np.zeros(x.shape[1])
    beta[0] = math.log(max(float(r2.mean()) / dims, 1e-12))
    ridge = RIDGE * len(x) * np.diag([0.0, *([1.0] * (x.shape[1] - 1))])
    for _ in range(NEWTON_STEPS):
        w = r2 / np.exp(x @ beta)  # r^2 / v
        grad = 0.5 * x.T @ (dims - w) + ridge @ beta
        hess = 0.5 * (x * w[:, None]).T @ x + ridge
        step = np.linalg.solve(hess + 1e-9 * np.eye(len(beta)), grad)
        beta -= step
        if np.abs(step).max() < 1e-8:
            break
    return beta


def chi2_quantile(level: float, dims: int) -> float:
    """The chi-squared quantile with 1, 2 or 3 degrees of freedom (bisection on the CDF)."""

    def cdf(v: float) -> float:
        if dims == 1:
            return math.erf(math.sqrt(v / 2))
        if dims == 2:
            return 1 - math.exp(-v / 2)
        return math.erf(math.sqrt(v / 2)) - math.sqrt(2 * v / math.pi) * math.exp(-v / 2)

    lo, hi = 0.0, 100.0
    for _ in range(200):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if cdf(mid) < level else (lo, mid)
    return (lo + hi) / 2


DIMS = {"along": 1, "across": 1, "facing": 1, "joints": 3}
REGION = {"hip": 2, "facing": 1, "joints": 3}  # the dimensions of each calibrated region


@dataclass
class Spread:
    """beta: quantity -> (N, F) or, for joints, (N, 17, F); scale: region -> (N,) multipliers
    making the Gaussian REFERENCE region cover REFERENCE; radius: region -> (N, len(LEVELS))."""

    beta: dict[str, np.ndarray]
    scale: dict[str, np.ndarray]
    radius: dict[str, np.ndarray]

    def variances(self, history: np.ndarray) -> dict[str, np.ndarray]:
        """Uncalibrated variances per quantity (B, N) (joints (B, N, 17))."""
        f = features(history)
        z = {q: np.einsum("bf,...f->b...", f, b) for q, b in self.beta.items()}
        return {q: np.exp(np.clip(v, -LOG_VARIANCE, LOG_VARIANCE)) for q, v in z.items()}

    def predict(self, history: np.ndarray) -> dict[str, np.ndarray]:
        """hip_cov (B, N, 2, 2) m^2, joint_spread (B, N, 17) m, facing_spread (B, N) rad."""
        v = self.variances(history)
        theta = metrics.facing(history[:, -1])
        c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
        k2 = self.scale["hip"] ** 2
        va, vc = v["along"] * k2, v["across"] * k2
        cov = np.empty((*va.shape, 2, 2))
        cov[..., 0, 0] = c * c * va + s * s * vc
        cov[..., 1, 1] = s * s * va + c * c * vc
        cov[..., 0, 1] = cov[..., 1, 0] = c * s * (va - vc)
        return {
            "hip_cov": cov,
            "joint_spread": np.sqrt(v["joints"]) * self.scale["joints"][:, None],
            "facing_spread": np.sqrt(v["facing"]) * self.scale["facing"],
        }

    def radius_at(self, levels: tuple[float, ...]) -> dict[str, np.ndarray]:
        """region -> (N, len(levels)): the calibrated radii of these levels (each one of LEVELS)."""
        cols = [LEVELS.index(lv) for lv in levels]
        return {region: r[:, cols] for region, r in self.radius.items()}

    def to_dict(self) -> dict[str, Any]:
        return {
            "features": list(FEATURES),
            "levels": list(LEVELS),
            "reference": REFERENCE,
            "beta": {q: b.tolist() for q, b in self.beta.items()},
            "scale": {k: v.tolist() for k, v in self.scale.items()},
            "radius": {k: v.tolist() for k, v in self.radius.items()},
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Spread:
        return cls(
            {q: np.asarray(b, dtype=np.float64) for q, b in d["beta"].items()},
            {k: np.asarray(v, dtype=np.float64) for k, v in d["scale"].items()},
            {k: np.asarray(v, dtype=np.float64) for k, v in d["radius"].items()},
        )


def fit(history: np.ndarray, pred: np.ndarray, true: np.ndarray, conditional: bool = True) -> Spread:
    """The variance model on these windows (uncalibrated: scale 1). `conditional=False`: the
    horizon-only design, a constant per frame."""
    x = features(history)
    if not conditional:
        x = x * np.array([1.0] + [0.0] * (x.shape[1] - 1))
    r2 = residuals(history, pred, true)
    beta: dict[str, np.ndarray] = {}
    n = pred.shape[1]
    for q in ("along", "across", "facing"):
        beta[q] = np.stack([fit_log_variance(x, r2[q][:, k], 1) for k in range(n)])
    joints = r2["joints"]
    beta["joints"] = np.stack(
        [
            np.stack([fit_log_variance(x, joints[:, k, j], 3) for j in range(joints.shape[2])])
            for k in range(n)
        ]
    )
    ones = np.ones(n)
    return Spread(beta, {k: ones for k in REGION}, {k: np.ones((n, len(LEVELS))) for k in REGION})


def normalised(
    spread: Spread, history: np.ndarray, pred: np.ndarray, true: np.ndarray
) -> dict[str, np.ndarray]:
    """Each region's error over the uncalibrated spread: hip (B, N), facing (B, N), joints (B, N, 17)."""
    v = spread.variances(history)
    r2 = residuals(history, pred, true)
    return {
        "hip": np.sqrt(r2["along"] / v["along"] + r2["across"] / v["across"]),
        "facing": np.sqrt(r2["facing"] / v["facing"]),
        "joints": np.sqrt(r2["joints"] / v["joints"]),
    }


def calibrate(spread: Spread, history: np.ndarray, pred: np.ndarray, true: np.ndarray) -> Spread:
    """`spread` with its scales and radii from these windows' empirical quantiles."""
    d = normalised(spread, history, pred, true)
    scale, radius = {}, {}
    for region, dims in REGION.items():
        e = d[region].reshape(len(history), pred.shape[1], -1).transpose(1, 0, 2).reshape(pred.shape[1], -1)
        q = np.quantile(e, LEVELS, axis=1).T  # (N, L)
        ref = q[:, LEVELS.index(REFERENCE)]
        scale[region] = ref / math.sqrt(chi2_quantile(REFERENCE, dims))
        radius[region] = q / scale[region][:, None]
    return Spread(spread.beta, scale, radius)


def scores(
    spread: Spread,
    history: np.ndarray,
    pred: np.ndarray,
    true: np.ndarray,
    levels: tuple[float, ...] = (0.5, 0.9, 0.95),
) -> dict[str, Any]:
    """`metrics.spread_scores` of this spread on these windows: the product's own scoring."""
    return metrics.spread_scores(pred, true, spread.predict(history), spread.radius_at(levels), levels)


def _halves(frames: int) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The new bodies' windows (people the selection protocol never trains on), in two halves
    of whole recordings, each with one take of each source."""
    from stpotr import data as sd
    from stpotr.train import dataset

    names = dataset.NEW_BODIES
    halves = (names[0::2], names[1::2])
    return tuple(  # type: ignore[return-value]
        dataset.windows_of_recordings([sd.load_recording(n) for n in half], frames) for half in halves
    )


def _table(name: str, rows: dict[str, dict[str, Any]]) -> str:
    """Markdown: each design's hip NLL, 90 % area and coverage at 0.5 / 1 / 2 s."""
    ks = {"0.5 s": 4, "1 s": 9, "2 s": 19}
    head = " | ".join(f"NLL / 90 % area / cover 50-90-95 @{t}" for t in ks)
    lines = [f"### {name}", "", f"| design | {head} |", "|---" * (len(ks) + 1) + "|"]
    for design, r in rows.items():
        cells = []
        for k in ks.values():
            c = r["coverage"]["hip"][:, k]
            cells.append(f"{r['nll'][k]:.2f} / {r['area'][k]:.3f} / {c[0]:.2f}-{c[1]:.2f}-{c[2]:.2f}")
        lines.append(f"| {design} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """`python -m stpotr.train.spread SOURCE --out FILE [--into WEIGHTS]`: the spread designs on
    SOURCE's predictions (a model trained without the selection protocol's new bodies) for those
    people, cross-fitted over two halves of them; each design's numbers beside constant
    velocity's; the chosen one (the lowest mean hip NLL of stpotr's), fitted and calibrated on
    every new body, written into a copy of WEIGHTS (default SOURCE)."""
    import argparse
    import json
    import sys

    from stpotr.predictor import Predictor, predict_all
    from stpotr.train import dataset, export

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("source", help="the weights whose validation residuals the spread is fitted on")
    ap.add_argument(
        "--into", default=None, help="the weights file the spread is written into (default: source)"
    )
    ap.add_argument("--out", required=True)
    ap.add_argument("--report", default=None, help="also write the Markdown table here")
    args = ap.parse_args(argv)
    model = Predictor.load(args.source)
    frames = max(model.history_frames, MIN_FRAMES)
    n_in, n_out = model.history_frames, model.n_out

    def preds(kind: str, x: np.ndarray) -> np.ndarray:
        seen = np.ascontiguousarray(x[:, -n_in:])
        if kind == "stpotr":
            return predict_all(model, seen, 1024).joints
        return metrics.constant_velocity(seen, n_out)

    rows: dict[str, dict[str, Any]] = {}
    chosen: dict[str, Spread] = {}
    halves = _halves(frames)
    for kind in ("stpotr", "constant velocity"):
        data = [(x, preds(kind, x), y) for x, y in halves]
        for conditional in (False, True):
            design = f"{kind}, {'conditional' if conditional else 'horizon only'}"
            # Two folds: fitted and calibrated on one half's people, scored on the other's.
            sums: dict[str, Any] = {}
            for (fx, fp, fy), (sx, spr, sy) in ((data[0], data[1]), (data[1], data[0])):
                m = calibrate(fit(fx, fp, fy, conditional), fx, fp, fy)
                w = len(sx) / sum(len(d[0]) for d in data)  # each fold weighed by its windows
                fold = scores(m, sx, spr, sy)
                for k in ("nll", "area"):
                    sums[k] = sums.get(k, 0.0) + w * fold[k]
                for g in REGION:
                    cover = sums.setdefault("coverage", {})
                    cover[g] = cover.get(g, 0.0) + w * fold[g]["per_frame"]
            rows[design] = sums
            ex, ep, ey = (np.concatenate([d[i] for d in data]) for i in range(3))
            chosen[design] = calibrate(fit(ex, ep, ey, conditional), ex, ep, ey)
            print(f"{design}: hip NLL {rows[design]['nll'].mean():.4f}", file=sys.stderr)
    ours = [d for d in rows if d.startswith("stpotr")]
    best = min(ours, key=lambda d: float(rows[d]["nll"].mean()))
    table = _table(
        "fitted and calibrated on half of the new bodies, scored on the other half (both ways)", rows
    )
    print(table + f"\n\nChosen (the lowest mean hip NLL of stpotr's designs): {best}")
    if args.report:
        from stpotr.atomic import write_file

        write_file(args.report, table + f"\n\nChosen: {best}\n")
    net, stats, meta = export.load(args.into or args.source)
    info = json.loads(meta.get("training", "{}"))
    cv = min((d for d in rows if d not in ours), key=lambda d: float(rows[d]["nll"].mean()))
    info["spread"] = {
        "design": best,
        "fitted_on": args.source,
        "people": list(dataset.NEW_BODIES),
        "validation": {d: {"hip_nll": float(r["nll"].mean())} for d, r in rows.items()},
        # The strongest simple baseline's spread, fitted the same way: `stpotr eval` shows it.
        "constant_velocity": chosen[cv].to_dict() | {"design": cv},
    }
    export.save(net, stats, args.out, info, spread=json.dumps(chosen[best].to_dict()))
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
