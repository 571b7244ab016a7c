"""Memory: peak RSS of loading a weights file (against its size) and RSS over a long run.

    python benches/memory.py [--model paper] [--calls 2000] [--out docs/results]

Each measurement runs in a fresh interpreter that imports only numpy and `stpotr._core`, so the
baseline is small and known: peak = VmHWM after loading - VmRSS before. The long run predicts
batch 1 and batch 8 alternately and samples VmRSS every 10 % of the calls.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benches"))

CHILD = r"""
import json, sys
import numpy as np
from stpotr import _core

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) * 1024
path, calls = sys.argv[1], int(sys.argv[2])
before = status("VmRSS:")
model = _core.Model.load(path)
peak = status("VmHWM:")
after = status("VmRSS:")
rng = np.random.default_rng(0)
# Centimetres of jitter (metres would be refused: a hip faster than any person).
h1 = rng.normal(scale=0.01, size=(1, model.history_frames, 17, 3))
h8 = rng.normal(scale=0.01, size=(8, model.history_frames, 17, 3))
samples = []
for i in range(calls):
    model.predict(h1 if i % 2 == 0 else h8)
    if i % max(1, calls // 10) == 0 or i == calls - 1:
        samples.append((i, status("VmRSS:")))
print(json.dumps({"rss_before": before, "peak_after_load": peak, "rss_after_load": after,
                  "run": samples}))
"""


def main() -> None:
    from make_weights import bench_dir, ensure

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="paper")
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--out", type=Path, default=None, help="write memory.json here")
    args = parser.parse_args()
    path = ensure(bench_dir()) / f"{args.model}.safetensors"
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(path), str(args.calls)], capture_output=True, text=True, check=True
    )
    r = json.loads(out.stdout.strip().splitlines()[-1])
    size = path.stat().st_size
    r["file_bytes"] = size
    r["load_peak_over_file"] = (r["peak_after_load"] - r["rss_before"]) / size
    r["resident_over_file"] = (r["rss_after_load"] - r["rss_before"]) / size
    run = r["run"]
    first_after_warm = run[1][1] if len(run) > 1 else run[0][1]
    r["growth_after_warmup_bytes"] = run[-1][1] - first_after_warm
    mb = 1e6
    print(f"{args.model}: file {size / mb:.1f} MB")
    print(
        f"  load: peak RSS +{(r['peak_after_load'] - r['rss_before']) / mb:.1f} MB "
        f"({r['load_peak_over_file']:.2f}x the file), resident after load "
        f"+{(r['rss_after_load'] - r['rss_before']) / mb:.1f} MB ({r['resident_over_file']:.2f}x)"
    )
    print(
        f"  {args.calls} predictions: RSS "
        + ", ".join(f"{i}: {v / mb:.1f}" for i, v in run)
        + f" MB; growth after warm-up {r['growth_after_warmup_bytes'] / 1e3:.0f} kB"
    )
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"memory-{args.model}.json").write_text(json.dumps(r, indent=1))


if __name__ == "__main__":
    main()
