"""Latency of one full control step from Python: predict + goal + control (a benchmark, not a test).

    python benches/control_step.py [--weights PATH] [--steps 2000]

Feeds a real walk (the demo's straight scenario when the recordings are fetched, else the synthetic
walker of training/dataset.py) one window of the model's frames at a time, as the robot would at
10 Hz, and prints p50 / p99 / max of the whole step (predict + goal + the receding-horizon
controller, warm-started) and of each part, with the machine it ran on. The earlier planner is
timed on the same steps, in the same run, beside it (`plan`; not part of the total).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from stpotr import Predictor, demo, follow


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    system = f"{platform.system()} {platform.release()}"
    return f"{cpu}, {os.cpu_count()} logical CPUs, {system}, Python {platform.python_version()}"


def walk() -> tuple[np.ndarray, str]:
    try:
        return demo.real_scenarios()[0].joints, "deepmimic/0walk_forward steered straight (0.6x)"
    except Exception:  # no fetched data: the synthetic walker
        from training.dataset import synthetic_walk

        j = synthetic_walk(np.random.default_rng(0), 30.0)
        return demo.synthetic_scenario(j).joints, "synthetic walker"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", default=None, help="default: the bundled model")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--warmup", type=int, default=50)
    args = ap.parse_args()
    predictor = Predictor.load(args.weights)
    planner = follow.Planner()
    controller = follow.Controller()
    joints, source = walk()
    n = predictor.history_frames
    windows = [joints[t - n + 1 : t + 1] for t in demo.control_steps(len(joints), demo.window_of(predictor))]
    start = follow.RobotState(float(joints[n - 1, 0, 0]) + 1.5, float(joints[n - 1, 0, 1]), 0.0)
    state, cmd = start, follow.Command()
    parts: dict[str, list[float]] = {"predict": [], "goal": [], "control": [], "total": [], "plan": []}
    prev_heading: float | None = None
    warm: follow.Solution | None = None
    for i in range(args.warmup + args.steps):
        hist = windows[i % len(windows)]
        t0 = time.perf_counter_ns()
        pred = predictor.predict(hist).joints
        t1 = time.perf_counter_ns()
        goal = follow.goal_pose(pred, previous_heading=prev_heading)
        t2 = time.perf_counter_ns()
        warm = controller.control(state, pred, cmd, previous_heading=prev_heading, warm=warm)
        t3 = time.perf_counter_ns()
        planner.plan(state, pred, goal, previous=cmd)
        t4 = time.perf_counter_ns()
        prev_heading = goal.theta
        state, cmd = controller.drive.step(state, cmd, warm.command)
        if i % len(windows) == len(windows) - 1:  # the walk restarts: put the robot back
            state, cmd, warm = start, follow.Command(), None
        if i >= args.warmup:
            for k, v in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t3 - t0, t4 - t3), strict=True):
                parts[k].append(v / 1e6)
    cfg = predictor.config
    print(f"machine: {machine()}")
    print(f"model: {predictor.path} ({cfg.get('name', '?')}), threads={predictor.threads}; input: {source}")
    print(f"controller: {controller.config}")
    print(f"planner (timed beside it, not in the total): {planner.config}")
    print(f"{args.steps} control steps after {args.warmup} warm-up, milliseconds:")
    print(f"{'part':>8} {'p50':>8} {'p99':>8} {'max':>8}")
    for k, v in parts.items():
        a = np.asarray(v)
        print(f"{k:>8} {np.percentile(a, 50):8.3f} {np.percentile(a, 99):8.3f} {a.max():8.3f}")


if __name__ == "__main__":
    main()
