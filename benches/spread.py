"""What the spread costs a prediction (a benchmark, not a test).

    python benches/spread.py [--weights PATH] [--calls 3000]

Loads the weights (default: the bundled model, which carries a spread) twice: as they are and
without their `spread` entry, and times `Predictor.predict` on one real-sized window, the two
alternated call by call in one run, with the machine it ran on. Prints p50 / p99 of both and
their ratio.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

import stpotr
from stpotr.train import export


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", default=None)
    ap.add_argument("--calls", type=int, default=3000)
    args = ap.parse_args()
    with_spread = stpotr.Predictor.load(args.weights)
    if not with_spread.has_spread:
        raise SystemExit(f"{with_spread.path} carries no spread")
    net, stats, meta = export.load(with_spread.path)  # type: ignore[arg-type]
    with tempfile.TemporaryDirectory() as tmp:
        plain_path = export.save(net, stats, Path(tmp) / "plain.safetensors", json.loads(meta["training"]))
        plain = stpotr.Predictor.load(plain_path)
        rng = np.random.default_rng(0)
        walk = np.cumsum(rng.normal(scale=0.01, size=(with_spread.history_frames, 17, 3)), axis=0)
        walk[:, 4, 1] += 0.2
        times: dict[str, list[float]] = {"without spread": [], "with spread": []}
        for i in range(args.calls + 200):
            for name, model in (("without spread", plain), ("with spread", with_spread)):
                t = time.perf_counter_ns()
                model.predict(walk)
                if i >= 200:
                    times[name].append((time.perf_counter_ns() - t) / 1e3)
    from control_step import machine  # the same machine line as the other benches

    print(f"machine: {machine()}")
    print(f"{args.calls} alternated calls of Predictor.predict on one window, microseconds:")
    for name, v in times.items():
        a = np.asarray(v)
        print(f"{name:>15}: p50 {np.percentile(a, 50):8.1f}  p99 {np.percentile(a, 99):8.1f}")
    ratio = np.percentile(times["with spread"], 50) / np.percentile(times["without spread"], 50)
    print(f"p50 ratio with / without: {ratio:.3f}")


if __name__ == "__main__":
    main()
