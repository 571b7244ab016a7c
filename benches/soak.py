"""Soak: a million predictions and control steps, with memory, threads and latency over time (a
benchmark, not a test).

    python benches/soak.py [--calls 1000000] [--every 50000] [--out docs/results/soak.json]

Each call is one control step as a robot's loop makes it: `stpotr.predict` on a fresh window of
the model's frames (a walk with pose-estimator noise, occasionally a batch of 8 through a threads=2
Predictor), the goal pose and one step of the receding-horizon controller, warm-started. Every
`--every` calls it records the process's resident memory (RSS, /proc/self/status), its OS thread
count (/proc/self/task) and the p50 / p99 / max of the interval's step latencies; flat RSS and
thread counts are the pass criterion.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parent.parent))  # training/ (the synthetic walker)
from control_step import machine  # noqa: E402

from stpotr import Predictor, follow  # noqa: E402


def rss_kb() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return -1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=1_000_000)
    ap.add_argument("--every", type=int, default=50_000)
    ap.add_argument("--out", type=Path, default=Path("docs/results/soak.json"))
    args = ap.parse_args()
    from stpotr.train.dataset import synthetic_walk

    walk = synthetic_walk(np.random.default_rng(0), 60.0, 10.0)
    rng = np.random.default_rng(1)
    single = Predictor.load()
    pair = Predictor.load(threads=2)
    controller = follow.Controller()
    warm: follow.Solution | None = None
    n = single.history_frames
    state, cmd = (
        follow.RobotState(float(walk[n - 1, 0, 0]) + 1.5, float(walk[n - 1, 0, 1]), 0.0),
        follow.Command(),
    )
    samples: list[dict[str, float]] = []
    lat: list[float] = []
    t0 = time.time()
    for i in range(args.calls):
        t = n - 1 + i % (len(walk) - n - 20)
        hist = walk[t - n + 1 : t + 1] + rng.normal(0.0, 0.01, (n, 17, 3))
        start = time.perf_counter()
        if i % 97 == 0:  # a batch on the shared 2-thread pool now and then
            pair.predict(np.repeat(hist[None], 8, axis=0))
        pred = single.predict(hist).joints
        follow.goal_pose(pred)  # the goal a robot with its own local planner would take
        warm = controller.control(state, pred, cmd, warm=warm)
        state, cmd = controller.drive.step(state, cmd, warm.command)
        if t == n - 1:  # a new lap: the robot starts again beside the human
            state, cmd, warm = (
                follow.RobotState(float(walk[t, 0, 0]) + 1.5, float(walk[t, 0, 1]), 0.0),
                follow.Command(),
                None,
            )
        lat.append(time.perf_counter() - start)
        if (i + 1) % args.every == 0 or i + 1 == args.calls:
            ms = np.asarray(lat) * 1e3
            samples.append(
                {
                    "calls": i + 1,
                    "seconds": round(time.time() - t0, 1),
                    "rss_kb": rss_kb(),
                    "threads": len(os.listdir("/proc/self/task")),
                    "p50_ms": round(float(np.percentile(ms, 50)), 4),
                    "p99_ms": round(float(np.percentile(ms, 99)), 4),
                    "max_ms": round(float(ms.max()), 3),
                }
            )
            lat.clear()
            print(samples[-1], flush=True)
    rss = [s["rss_kb"] for s in samples]
    threads = [s["threads"] for s in samples]
    payload = {
        "command": "python benches/soak.py " + " ".join(sys.argv[1:]),
        "machine": machine(),
        "calls": args.calls,
        "step": f"stpotr.predict ({n}, 17, 3) + follow.goal_pose + Controller.control"
        " (+ a threads=2 batch of 8 every 97th)",
        "rss_kb_first_last_max": [rss[0], rss[-1], max(rss)],
        "threads_first_last_max": [threads[0], threads[-1], max(threads)],
        "samples": samples,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(payload, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
