"""What the validation people say about turns: how much of the facing ahead the observed second
announces, and how much more a model's predicted facing could give, on validation data only.

    python -m training.facing_probe runs/sel15/FA_hip_line10_Z1.safetensors [--data selection]

For each scored validation group, at 0.5 / 1 / 2 s ahead:

- **cues**: the correlation of three observed cues with the true facing change (the hip line's
  heading over the 5 frames around that time against its mean over the last 5 observed): the
  hip line's turn over the observed second, the shoulders' heading against the hips' (mean of
  the last 5 frames: an upper body that turns first), and that lead's change over the second;
- **gain**: the facing error (degrees) of the candidate's predicted facing change scaled by a
  factor (0 is holding the last observed facing, 1 the prediction as it is), and with the factor
  fitted by least squares on one half of the windows and scored on the other (cross-fitted);
- **travel**: the facing read from the predicted hip path (its direction over +-0.2 s where it
  moves faster than 0.3 m/s) instead of the predicted hip line.
"""

from __future__ import annotations

import argparse

import numpy as np

from stpotr import metrics
from stpotr.skeleton import DT, frame_ahead
from training import reference

AHEAD_S = (0.5, 1.0, 2.0)
FACTORS = (0.0, 1.0, 1.5, 2.0)
RSHOULDER, LSHOULDER = 14, 11  # the upper body's heading, read as the hips' is
AVERAGE = 5  # frames the headings are averaged over (half a stride at a walk)
TRAVEL_SPEED = 0.3  # m/s: slower, the path's direction says nothing of the facing


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.remainder(a + np.pi, 2 * np.pi) - np.pi


def _mean_angle(a: np.ndarray, axis: int) -> np.ndarray:
    return np.arctan2(np.sin(a).mean(axis), np.cos(a).mean(axis))


def _shoulders(joints: np.ndarray) -> np.ndarray:
    """The shoulder line's heading, as `metrics.facing` reads the hip line's."""
    across = joints[..., LSHOULDER, :2] - joints[..., RSHOULDER, :2]
    return np.arctan2(-across[..., 0], across[..., 1])


def _err(pred: np.ndarray, true: np.ndarray) -> float:
    return float(metrics.angle_error(pred, true).mean())


def group_rows(x: np.ndarray, y: np.ndarray, pred: np.ndarray) -> list[list[str]]:
    """One row per horizon: cue correlations, the scaled facing's errors, the cross-fitted
    factor's error and the travel direction's error."""
    hips = metrics.facing(x)
    lead = _wrap(_shoulders(x) - hips)
    now = _mean_angle(hips[:, -AVERAGE:], 1)
    cues = [
        _wrap(now - _mean_angle(hips[:, :AVERAGE], 1)),
        _mean_angle(lead[:, -AVERAGE:], 1),
        _wrap(_mean_angle(lead[:, -AVERAGE:], 1) - _mean_angle(lead[:, :AVERAGE], 1)),
    ]
    true_f = metrics.facing(y)
    last = hips[:, -1]
    change = _wrap(metrics.facing(pred) - last[:, None])  # the predicted facing change
    truth = _wrap(true_f - last[:, None])
    path = np.concatenate([x[:, -3:, 0, :2], pred[:, :, 0, :2]], 1)  # 3 observed hips first
    half = np.arange(len(x)) % 2 == 0
    rows = []
    for s in AHEAD_S:
        k = frame_ahead(s)
        lo, hi = max(0, k - 2), min(y.shape[1], k + 3)
        ahead = _wrap(_mean_angle(true_f[:, lo:hi], 1) - now)
        corr = [float(np.corrcoef(c, ahead)[0, 1]) for c in cues]
        d, t = change[:, k], truth[:, k]
        scaled = [_err(f * d, t) for f in FACTORS]
        fitted = np.empty(len(d))
        for part in (half, ~half):
            rest = ~part
            g = float((d[rest] * t[rest]).sum() / max((d[rest] ** 2).sum(), 1e-12))
            fitted[part] = g * d[part]
        i, j = k + 3 - 2, min(path.shape[1] - 1, k + 3 + 2)  # +-0.2 s, cut at the horizon's end
        step = path[:, j] - path[:, i]
        fast = np.linalg.norm(step, axis=-1) / ((j - i) * DT) > TRAVEL_SPEED
        travel = np.where(fast, np.arctan2(step[:, 1], step[:, 0]), d + last)
        rows.append(
            [f"{s:g} s", *(f"{c:+.2f}" for c in corr), *(f"{e:.2f}" for e in scaled)]
            + [f"{_err(fitted, t):.2f}", f"{_err(travel - last, t):.2f}"]
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights")
    ap.add_argument("--data", default="selection", help="the protocol whose validation groups are probed")
    args = ap.parse_args(argv)
    groups = reference.scored_validation_predictions(args.weights, args.data)
    scaled = " | ".join(f"facing x{f:g} (deg)" for f in FACTORS)
    print(
        "| group | ahead | corr: hip turn over the second | corr: shoulders against hips | "
        f"corr: that lead's change | {scaled} | factor fitted, cross (deg) | from the path (deg) |"
    )
    print("|---" * (8 + len(FACTORS)) + "|")
    for name, g, pred in groups:
        for row in group_rows(g.x, g.y, pred):
            print(f"| {name} ({len(g.x)}) | " + " | ".join(row) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
