"""The follow-ahead study on validation people: `stpotr demo`'s straight, S and U paths walked by
the selection protocol's held-out people (their clean gait cycles, looped) instead of the demo's
walker, which is a test recording. Validation only; it chooses nothing by itself.

    python -m training.follow_validation runs/sel11/L1_vertical.safetensors \\
        runs/sel13/N1_hip_history10.safetensors

Every model acts on the same control steps: the windows are as long as the longest history of
the models given, and each reads its own last frames of them (`Aligned`).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

import numpy as np

import stpotr
from stpotr import data as sd
from stpotr import sim
from training import dataset, frame, walks

PLAYBACK = 0.6  # the demo's (`stpotr demo`): its walker played at LBGP's human speed
SECONDS = 18.0
NOISES = (0.0, 0.01)  # the demo's noise-free table and its main one
METHODS = ("stpotr", "constant-velocity")


class Aligned:
    """A predictor shown `frames` observed frames that reads its own last `n_in` of them."""

    def __init__(self, predictor: stpotr.Predictor, frames: int) -> None:
        if frames < predictor.n_in:
            raise ValueError(f"{frames} frames is fewer than the model's {predictor.n_in}")
        self.inner, self.n_in, self.n_out = predictor, frames, predictor.n_out

    def predict(self, history: np.ndarray) -> stpotr.Prediction:
        """Histories (B, frames, 17, 3), as `stpotr.sim` batches them."""
        return self.inner.predict(np.ascontiguousarray(frame.observed(history, self.inner.n_in)))


def scenarios(recordings: list[sd.Recording]) -> list[sim.Scenario]:
    """The demo's paths for every walker of `recordings` with a clean gait cycle."""
    out = []
    for src in walks.sources_of(recordings):
        fps = src.fps * PLAYBACK
        need = math.ceil(SECONDS * fps) + 1
        joints = sd.tile_loop(src.joints, need) if src.loop else src.joints
        if len(joints) < need:
            continue
        for shape in sim.SHAPES:
            sc = sim.scenario_from_walk(joints[:need], fps, shape, src.name)
            out.append(sim.Scenario(f"{src.name}:{shape}", sc.joints, sc.source))
    return out


def study(predictors: dict[str, Any], scenes: list[sim.Scenario]) -> dict[str, dict[str, dict]]:
    """noise -> model -> method -> totals (`sim.Study.totals`), every model on the same steps."""
    frames = max(p.n_in for p in predictors.values())
    out: dict[str, dict[str, dict]] = {}
    for noise in NOISES:
        cfg = sim.SimConfig(noise=noise)
        out[f"{noise:g}"] = {
            name: sim.run_study(
                scenes, methods=METHODS, cfg=cfg, predictor=Aligned(p, frames), show_progress=False
            ).totals()
            for name, p in predictors.items()
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights", nargs="+")
    args = ap.parse_args(argv)
    scenes = scenarios([sd.load_recording(n) for n in dataset.NEW_BODIES])
    print(f"{len(scenes)} scenarios: {sorted({s.name.rsplit(':', 1)[0] for s in scenes})}", file=sys.stderr)
    predictors = {w: stpotr.Predictor.load(w) for w in args.weights}
    print("| noise (m) | weights | stpotr | constant velocity | collisions (stpotr) |")
    print("|---|---|---:|---:|---:|")
    for noise, by_model in study(predictors, scenes).items():
        for name, t in by_model.items():
            s, cv = t["stpotr"], t["constant-velocity"]
            print(f"| {noise} | `{name}` | {s['reward']:.1f} | {cv['reward']:.1f} | {s['collisions']:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
