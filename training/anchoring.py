"""How well a candidate starts where the person is, on validation data only: the hip and pose errors
0.1 s and 0.5 s ahead on each scored validation group of a protocol, and the facing (the hip
line's heading, degrees) 0.5 s and 1 s ahead, beside zero, constant and fitted velocity (zero
velocity's facing is holding the last observed one).

    python -m training.anchoring runs/sel1/R4_no_pose_prior_cal.safetensors [--data selection]
"""

from __future__ import annotations

import argparse
import sys

from stpotr import metrics
from stpotr.skeleton import frame_ahead
from stpotr.train import validation
from training import reference

FACING_S = (0.5, 1.0)  # s ahead the facing is reported at


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights")
    ap.add_argument("--data", default="selection", help="the protocol whose validation groups are scored")
    args = ap.parse_args(argv)
    groups = reference.scored_validation_predictions(args.weights, args.data)
    # The start the anchored score weighs (validation.ANCHOR_S).
    hips = " | ".join(f"hip {t:g} s (cm)" for t in validation.ANCHOR_S)
    poses = " | ".join(f"pose {t:g} s" for t in validation.ANCHOR_S)
    facings = " | ".join(f"facing {t:g} s (deg)" for t in FACING_S)
    print(f"| group | method | {hips} | {poses} | {facings} |")
    print("|---" * (2 + 2 * len(validation.ANCHOR_S) + len(FACING_S)) + "|")
    fs = [frame_ahead(s) for s in FACING_S]
    for name, g, candidate in groups:
        n = g.y.shape[1]
        ks = validation.anchor_frames(n)
        preds = {
            "candidate": candidate,
            "zero velocity": metrics.zero_velocity(g.x, n),
            "constant velocity": metrics.constant_velocity(g.x, n),
            "fitted velocity": metrics.fitted_velocity(g.x, n),
        }
        for method, r in metrics.score(preds, g.y).items():
            t, p, f = (r["per_frame"][q] for q in ("trajectory", "pose", "facing"))
            cells = " | ".join(
                [f"{100 * t[k]:.1f}" for k in ks] + [f"{p[k]:.3f}" for k in ks] + [f"{f[k]:.2f}" for k in fs]
            )
            print(f"| {name} ({len(g.x)}) | {method} | {cells} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
