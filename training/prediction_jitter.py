"""How far each predictor's hip, at a fixed time ahead, moves between consecutive control steps,
beside its error: on the validation walkers' generated walks only (`follow_validation`'s walks
setting), with 0, 1 and 3 cm of noise on the observed frames (round BB's motivation).

    python -m training.prediction_jitter [--weights PATH]     # default: the bundled model
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import stpotr
from stpotr import data as sd
from stpotr import demo
from stpotr.skeleton import frame_ahead
from stpotr.train import dataset
from training import follow_validation

METHODS = ("stpotr", "fitted-velocity", "constant-velocity")
NOISES = (0.0, 0.01, 0.03)
AHEAD_S = (1.0, 2.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", default=None, help="default: the bundled model")
    args = ap.parse_args(argv)
    predictor = stpotr.Predictor.load(args.weights)
    scenes = follow_validation.walk_scenarios([sd.load_recording(n) for n in dataset.NEW_BODIES])
    window = demo.window_of(predictor)
    ks = [frame_ahead(s) for s in AHEAD_S]
    print("| noise (m) | method | hip error 1 / 2 s (m) | move between control steps 1 / 2 s (m) |")
    print("|---|---|---|---|")
    for noise in NOISES:
        for method in METHODS:
            errors, moves = [], []
            for i, sc in enumerate(scenes):
                seen = demo.observations(sc.joints, noise, 7 + i)
                hips = demo.predictions(method, sc.joints, seen, predictor)[:, :, 0, :2]  # (steps, n_out, 2)
                true = np.stack(
                    [
                        demo.future(sc.joints, t, window[1])[:, 0, :2]
                        for t in demo.control_steps(len(sc.joints), window)
                    ]
                )
                errors.append(np.linalg.norm(hips - true, axis=-1)[:, ks])
                # Frame k + 1 of one step and frame k of the next land at the same time.
                moves.append(np.linalg.norm(hips[1:, :-1] - hips[:-1, 1:], axis=-1)[:, [k - 1 for k in ks]])
            e, m = np.concatenate(errors).mean(axis=0), np.concatenate(moves).mean(axis=0)
            print(f"| {noise:g} | {method} | {e[0]:.3f} / {e[1]:.3f} | {m[0]:.3f} / {m[1]:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
