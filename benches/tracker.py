"""Latency of the streaming front end at 30 Hz input (a benchmark, not a test).

    python benches/tracker.py [--frames 1500] [--rate 30] [--out docs/results/tracker_latency.json]

A 30 Hz stream (the synthetic walker of python/stpotr/train/dataset.py, with +-5 ms jitter) is pushed into
`stpotr.Tracker` at its own pace (the loop sleeps until each frame's time, so caches cool as they
would on a robot), and every frame once the tracker is ready asks for a prediction. Prints and
writes p50 / p99 / max of `push`, of `predict` and of both, with the machine it ran on.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parent.parent))  # training/ (the synthetic walker)
from control_step import machine  # noqa: E402

import stpotr  # noqa: E402
from stpotr.train.dataset import synthetic_walk  # noqa: E402


def stats(us: list[float]) -> dict[str, float]:
    a = np.asarray(us)
    p50, p99 = np.percentile(a, [50, 99])
    return {"p50_us": float(p50), "p99_us": float(p99), "max_us": float(a.max())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1500)
    ap.add_argument("--rate", type=float, default=30.0, help="input frames per second")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    joints = synthetic_walk(rng, args.frames / args.rate + 1.0, args.rate)[: args.frames]
    times = np.arange(len(joints)) / args.rate + rng.uniform(-0.005, 0.005, len(joints))
    tracker = stpotr.Tracker()
    push, predict, both = [], [], []
    t0 = time.perf_counter()
    for t, frame in zip(times, joints, strict=True):
        while time.perf_counter() - t0 < t:  # the stream's pace
            time.sleep(max(0.0, t - (time.perf_counter() - t0) - 0.0005))
        a = time.perf_counter()
        tracker.push(float(t), frame)
        b = time.perf_counter()
        if tracker.ready:
            tracker.predict()
            c = time.perf_counter()
            push.append((b - a) * 1e6)
            predict.append((c - b) * 1e6)
            both.append((c - a) * 1e6)
    out = {
        "command": "python benches/tracker.py " + " ".join(sys.argv[1:]),
        "machine": machine(),
        "rate_hz": args.rate,
        "calls": len(both),
        "push": stats(push),
        "predict": stats(predict),
        "push_and_predict": stats(both),
    }
    for k in ("push", "predict", "push_and_predict"):
        s = out[k]
        print(f"{k:18s} p50 {s['p50_us']:8.1f} us  p99 {s['p99_us']:8.1f} us  max {s['max_us']:8.1f} us")
    print(out["machine"])
    if args.out:
        args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
