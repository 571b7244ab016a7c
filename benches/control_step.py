"""Latency of one full control step from Python: predict + goal + control (a benchmark, not a test).

    python benches/control_step.py [--weights PATH] [--steps 2000]

Feeds a real walk (the demo's straight scenario when the recordings are fetched, else the synthetic
walker of python/stpotr/train/dataset.py) one window of the model's frames at a time, as the robot would at
10 Hz, through a `stpotr.Tracker`, and prints p50 / p99 / max of the whole step (the history,
predict + goal + the receding-horizon controller, warm-started; `total`) and of each part, with
the machine it ran on. On the same steps, in the same run: the same step in one call into the
core (`follow.step`, `one call`: the same bits), not part of the total.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from stpotr import Predictor, Tracker, demo, follow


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
        from stpotr.train.dataset import synthetic_walk

        j = synthetic_walk(np.random.default_rng(0), 30.0)
        return demo.synthetic_scenario(j).joints, "synthetic walker"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", default=None, help="default: the bundled model")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--warmup", type=int, default=50)
    args = ap.parse_args()
    predictor = Predictor.load(args.weights)
    goal_config, controller = follow.GoalConfig(), follow.Controller()
    joints, source = walk()
    n = predictor.history_frames
    steps = demo.control_steps(len(joints), demo.window_of(predictor))
    tracker = Tracker(predictor)
    start = follow.RobotState(float(joints[n - 1, 0, 0]) + 1.5, float(joints[n - 1, 0, 1]), 0.0)
    state, cmd = start, follow.Command()
    names = ("predict", "goal", "control", "total", "one call")
    parts: dict[str, list[float]] = {k: [] for k in names}
    warm: follow.Solution | None = None
    for i in range(args.warmup + args.steps):
        t = steps[i % len(steps)]
        if t == steps[0]:  # the walk (re)starts: its first frames, the robot put back
            tracker.reset()
            for f in range(t):
                tracker.push(f * follow.DT, joints[f])
            state, cmd, warm = start, follow.Command(), None
        tracker.push(t * follow.DT, joints[t])
        t0 = time.perf_counter_ns()
        history = tracker.history()
        pred = predictor.predict(history).joints
        t1 = time.perf_counter_ns()
        goal_config.goal(pred)
        t2 = time.perf_counter_ns()
        solution = controller.control(state, pred, cmd, now=follow.now_of(history)[None], warm=warm)
        t3 = time.perf_counter_ns()
        follow.step(tracker, goal_config, controller, state, cmd, warm=warm)  # the same, one call
        t4 = time.perf_counter_ns()
        warm = solution
        state, cmd = controller.drive.step(state, cmd, solution.command)
        if i >= args.warmup:
            for k, v in zip(names, (t1 - t0, t2 - t1, t3 - t2, t3 - t0, t4 - t3), strict=True):
                parts[k].append(v / 1e6)
    cfg = predictor.config
    print(f"machine: {machine()}")
    print(f"model: {predictor.path} ({cfg.get('name', '?')}), threads={predictor.threads}; input: {source}")
    print(f"controller: {controller.config}")
    print(f"{args.steps} control steps after {args.warmup} warm-up, milliseconds:")
    print(f"{'part':>8} {'p50':>8} {'p99':>8} {'max':>8}")
    for k, v in parts.items():
        a = np.asarray(v)
        print(f"{k:>8} {np.percentile(a, 50):8.3f} {np.percentile(a, 99):8.3f} {a.max():8.3f}")


if __name__ == "__main__":
    main()
