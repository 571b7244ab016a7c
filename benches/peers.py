"""Peer benchmark: stpotr (from Python) against torch eager, torch.compile, onnxruntime and tract
on the same weights and inputs, at 1 and 2 threads, batch 1 and 32.

    pip install ".[bench]"              # onnxruntime, onnx, onnxscript, tract (pinned), torch
    python benches/peers.py [--models small,paper] [--seconds 4] [--out docs/results]

What it does, in one run:

1. Weights: the random-weight `small` and `paper` files of `benches/make_weights.py`
   ($STPOTR_BENCH_DIR, default /tmp/stpotr-paper; written if missing).
2. Agreement. stpotr's *world* output is compared with `training.reference.predict_world` (the
   PyTorch reference pipeline, frame and normalisation included). The peers run the *network*
   in the normalised model frame (what the ONNX export holds: the frame transform is a few
   dozen flops of numpy around it) and are compared with torch eager's network output.
   Every engine runs the inference path only: the last decoder layer's End Attention and head
   (`STPOTR.forward` also evaluates them for every earlier decoder layer, for deep supervision;
   the Rust core and `InferenceNet` below skip that, which is the same output).
3. Timing: every engine's calls are interleaved round-robin for `--seconds` per case, so that
   the noise of a shared machine hits all of them alike, each after `--gap` of idle (so no
   engine's still-spinning worker threads take the next one's cores: with 2 threads,
   onnxruntime's keep a core busy for ~30 ms after each call, hence `--gap-threads`, 40 ms, and
   twice the time per case there); p50, p99 and throughput
   (batch / p50). For the latency target, `stpotr.predict` at batch 1 is also timed alone: calls
   back to back, and one every 100 ms as a 10 Hz control loop makes them (caches cool between).
   stpotr is timed through `stpotr.Predictor.predict` (the public API: world frame in and out,
   input checks included) and through the raw `_core.Model.predict`; the Rust-only time comes
   from `cargo bench --bench latency` in the same run, for the Python-side overhead.
4. The machine: single-thread SGEMM rate (torch and numpy matmul, best of several sizes) and
   read bandwidth (numpy and torch reductions over a buffer the size of the weights), then the
   roofline max(FLOPs / SGEMM, weight bytes / bandwidth) per case, FLOPs counted by
   `torch.utils.flop_counter` on the inference path.
5. The Python-side overhead of `stpotr.predict` (`benches/python_overhead.py`, around a stand-in
   model), then the table of the speed targets, all from this run.
6. Writes `speed.md` and `speed.json` into `--out`.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, get_args

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benches"))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from make_weights import bench_dir, ensure  # noqa: E402
from python_overhead import PREDICTOR_F64, overheads  # noqa: E402
from torch import Tensor, nn  # noqa: E402

from stpotr.predictor import Precision  # noqa: E402
from stpotr.train import frame  # noqa: E402
from stpotr.train.export import load  # noqa: E402
from stpotr.train.model import STPOTR  # noqa: E402
from training.reference import predict_world, random_history  # noqa: E402

BATCHES = (1, 32)
THREADS = (1, 2)


class InferenceNet(nn.Module):
    """`STPOTR.infer` as a module's forward, for the exporters."""

    def __init__(self, model: STPOTR) -> None:
        super().__init__()
        self.m = model

    def forward(self, pose: Tensor, traj: Tensor) -> tuple[Tensor, Tensor]:
        return self.m.infer(pose, traj)


def model_inputs(model: STPOTR, stats: frame.Stats, history: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    origin, cs = frame.transform(history, model.cfg.canonical_frame)
    pose, traj = frame.normalise(*frame.to_model(history, origin, cs), stats)
    return np.ascontiguousarray(pose, np.float32), np.ascontiguousarray(traj, np.float32)


# ---------------------------------------------------------------------------------------------
# The machine


def sgemm_rate() -> dict[str, float]:
    """Best single-thread f32 matmul rate (GFLOP/s) of torch and numpy over a few sizes."""
    torch.set_num_threads(1)
    best: dict[str, float] = {}
    for n in (512, 1024, 2048):
        a32 = np.random.default_rng(0).standard_normal((n, n), dtype=np.float32)
        b32 = np.random.default_rng(1).standard_normal((n, n), dtype=np.float32)
        ta, tb = torch.from_numpy(a32), torch.from_numpy(b32)
        for name, fn in (("torch", lambda ta=ta, tb=tb: ta @ tb), ("numpy", lambda a=a32, b=b32: a @ b)):
            fn()
            reps = max(2, int(2e9 / (2 * n**3)))
            times = []
            for _ in range(3):
                t = time.perf_counter()
                for _ in range(reps):
                    fn()
                times.append((time.perf_counter() - t) / reps)
            best[name] = max(best.get(name, 0.0), 2 * n**3 / min(times) / 1e9)
    return best


def bandwidth(nbytes: int) -> dict[str, float]:
    """Single-thread read bandwidth (GB/s) over a buffer of `nbytes` (numpy and torch sums)."""
    torch.set_num_threads(1)
    x = np.ones(nbytes // 4, np.float32)
    tx = torch.from_numpy(x)
    best: dict[str, float] = {}
    for name, fn in (("numpy_sum", lambda: np.add.reduce(x)), ("torch_sum", lambda: tx.sum())):
        fn()
        t = min(_timeit(fn) for _ in range(5))
        best[name] = nbytes / t / 1e9
    return best


def _timeit(fn: Callable[[], Any]) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def machine() -> dict[str, Any]:
    info: dict[str, Any] = {"python": platform.python_version(), "torch": torch.__version__}
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        for line in lscpu.splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("Model name", "CPU(s)", "L2 cache", "L3 cache"):
                info[key.strip()] = value.strip()
        info["avx512f"] = " avx512f " in lscpu
    except OSError:
        pass
    info["load_average_at_start"] = os.getloadavg()
    return info


# ---------------------------------------------------------------------------------------------
# Engines


def onnx_export(net: InferenceNet, pose: np.ndarray, traj: np.ndarray, path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            net,
            (torch.from_numpy(pose), torch.from_numpy(traj)),
            str(path),
            input_names=["pose", "traj"],
            output_names=["pose_out", "traj_out"],
            opset_version=17,
            dynamo=False,
        )


def make_engines(
    name: str,
    net: InferenceNet,
    weights: Path,
    onnx_dir: Path,
    batch: int,
    threads: int,
    pose: np.ndarray,
    traj: np.ndarray,
    history: np.ndarray,
    compiled: dict[int, Any],
    precisions: list[str],
) -> dict[str, Callable[[], Any]]:
    """name -> a zero-argument call running one batch (world history for stpotr, model frame
    inputs for the others). Outputs are returned for the agreement check. stpotr runs at every
    precision asked for ("stpotr f16", ...); onnxruntime also runs its own reduced-precision
    model (weights quantised to int8 per channel, `quantize_dynamic`)."""
    import onnxruntime as ort
    import tract

    import stpotr

    torch.set_num_threads(threads)
    engines: dict[str, Callable[[], Any]] = {}
    predictor = stpotr.Predictor.load(weights, threads=threads)
    core = predictor._model  # noqa: SLF001  (the raw binding, for the Python overhead)
    engines["stpotr"] = lambda: predictor.predict(history).joints
    engines["stpotr._core"] = lambda: core.predict(history.reshape(batch, *history.shape[-3:]))
    for precision in precisions:
        if precision != "f32":
            reduced = stpotr.Predictor.load(weights, threads=threads, precision=precision)  # type: ignore[arg-type]
            engines[f"stpotr {precision}"] = lambda p=reduced: p.predict(history).joints
    tp, tt = torch.from_numpy(pose), torch.from_numpy(traj)

    def eager() -> Any:
        with torch.inference_mode():
            return net(tp, tt)

    engines["torch eager"] = eager
    key = batch  # inductor's code reads the thread count at run time
    if key not in compiled:
        try:
            fn = torch.compile(net, dynamic=False)
            with torch.inference_mode():
                fn(tp, tt)
            compiled[key] = fn
        except Exception as e:  # noqa: BLE001  (reported, not fatal)
            compiled[key] = e
    if not isinstance(compiled[key], Exception):
        fn = compiled[key]

        def comp() -> Any:
            with torch.inference_mode():
                return fn(tp, tt)

        engines["torch.compile"] = comp
    onnx_path = onnx_dir / f"{name}-b{batch}.onnx"
    if not onnx_path.exists():
        onnx_export(net, pose, traj, onnx_path)
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    sess = ort.InferenceSession(str(onnx_path), so, providers=["CPUExecutionProvider"])
    feeds = {"pose": pose, "traj": traj}
    engines["onnxruntime"] = lambda: sess.run(None, feeds)
    int8_path = onnx_dir / f"{name}-b{batch}-int8.onnx"
    if not int8_path.exists():
        from onnxruntime.quantization import QuantType, quantize_dynamic

        quantize_dynamic(str(onnx_path), str(int8_path), per_channel=True, weight_type=QuantType.QInt8)
    sess8 = ort.InferenceSession(str(int8_path), so, providers=["CPUExecutionProvider"])
    engines["onnxruntime int8"] = lambda: sess8.run(None, feeds)
    if threads == 1:  # tract's Python wheel runs on one thread
        model = tract.onnx().load(str(onnx_path))
        model.set_input_fact(0, f"{batch},{pose.shape[1]},{pose.shape[2]},f32")
        model.set_input_fact(1, f"{batch},{traj.shape[1]},{traj.shape[2]},f32")
        runnable = model.into_model().into_runnable()  # typed, optimised, runnable
        engines["tract"] = lambda: [t.to_numpy() for t in runnable.run([pose, traj])]
    return engines


def as_network_output(out: Any) -> np.ndarray:
    if isinstance(out, (tuple, list)):
        return np.concatenate([np.asarray(o).reshape(-1) for o in out])
    return np.asarray(out).reshape(-1)


# ---------------------------------------------------------------------------------------------


def rust_latency(models: list[str], precisions: list[str], gap: float = 0.0) -> dict[str, dict[str, Any]]:
    """Batch-1, 1-thread Rust latency from the criterion-free harness (same run, same machine),
    keyed `model` (f32) and `model precision`; `gap` ms of idle before each call."""
    cmd = ["cargo", "bench", "-q", "--bench", "latency", "--", *models, "--batch1", "--json"]
    cmd += ["--precision", ",".join(precisions), "--gap", str(gap)]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env={**os.environ})
    rows = {}
    for line in out.stdout.splitlines():
        if line.startswith("JSON "):
            row = json.loads(line[5:])
            prec = row.get("precision", "f32")
            rows[row["model"] if prec == "f32" else f"{row['model']} {prec}"] = row
    return rows


def interleaved(engines: dict[str, Callable[[], Any]], seconds: float, gap: float) -> dict[str, list[float]]:
    """Round-robin calls; `gap` seconds of idle before each, so that an engine's worker threads
    still spinning after its call (onnxruntime's and OpenMP's do) do not take the next engine's
    cores. Each round starts one engine later, so every engine follows every other equally often
    (in a fixed order the first engine always ran after onnxruntime, whose threads can outlast the
    gap: that made `stpotr` at 2 threads look slower than `stpotr._core`)."""
    for fn in engines.values():  # warm-up
        for _ in range(3):
            fn()
    times: dict[str, list[float]] = {k: [] for k in engines}
    items = list(engines.items())
    start, rounds = time.perf_counter(), 0
    while time.perf_counter() - start < seconds or min(len(v) for v in times.values()) < 8:
        order = items[rounds % len(items) :] + items[: rounds % len(items)]
        rounds += 1
        for k, fn in order:
            time.sleep(gap)
            t = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t)
    return times


def alone(fn: Callable[[], Any], seconds: float, period: float = 0.0) -> list[float]:
    """Calls of one engine alone: back to back, or one every `period` seconds as a control loop
    makes them (the caches cool down in between)."""
    for _ in range(20):
        fn()
    times = []
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
        if period:
            time.sleep(max(0.0, period - (time.perf_counter() - t)))
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default="small,paper")
    parser.add_argument("--precisions", default=",".join(get_args(Precision)), help="stpotr's precisions")
    parser.add_argument("--seconds", type=float, default=4.0, help="per (model, batch, threads) case")
    parser.add_argument("--gap", type=float, default=0.002, help="idle seconds before each timed call")
    parser.add_argument(
        "--gap-threads",
        type=float,
        default=0.04,
        help="the same with 2 threads: onnxruntime's workers spin on a core for ~30 ms after a call",
    )
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results")
    parser.add_argument("--dir", type=Path, default=None, help="weights directory")
    args = parser.parse_args()
    models = args.models.split(",")
    directory = ensure(args.dir or bench_dir())
    info = machine()
    print("machine:", info, flush=True)
    precisions = args.precisions.split(",")
    rust = rust_latency(models, precisions)
    print("rust latency harness:", rust, flush=True)
    # The bundled model's size at 10 Hz: each call finds the weights cold.
    rust_10hz = rust_latency(["small"], precisions, gap=100.0) if "small" in models else {}
    print("rust latency harness at 10 Hz:", rust_10hz, flush=True)
    results: dict[str, Any] = {
        "machine": info,
        "rust_latency": rust,
        "rust_latency_10hz": rust_10hz,
        "models": {},
    }
    onnx_dir = Path(tempfile.mkdtemp(prefix="stpotr-onnx-"))
    for name in models:
        weights = directory / f"{name}.safetensors"
        model, stats, _ = load(weights)
        model.eval()
        net = InferenceNet(model).eval()
        weight_bytes = sum(p.numel() * 4 for p in model.state_dict().values() if p.is_floating_point())
        entry: dict[str, Any] = {"weight_bytes": weight_bytes, "cases": []}
        results["models"][name] = entry
        compiled: dict[int, Any] = {}
        for batch in BATCHES:
            history = random_history(batch, 1000 + batch)
            pose, traj = model_inputs(model, stats, history)
            from torch.utils.flop_counter import FlopCounterMode

            with torch.inference_mode(), FlopCounterMode(display=False) as fc:
                net(torch.from_numpy(pose), torch.from_numpy(traj))
            flops = fc.get_total_flops()
            # Agreement: world output vs the reference pipeline; networks vs torch eager.
            with torch.inference_mode():
                ref_net = as_network_output(net(torch.from_numpy(pose), torch.from_numpy(traj)))
            ref_world = predict_world(model, stats, history)
            for threads in THREADS:
                engines = make_engines(
                    name,
                    net,
                    weights,
                    onnx_dir,
                    batch,
                    threads,
                    pose,
                    traj,
                    history[0] if batch == 1 else history,
                    compiled,
                    precisions,
                )
                errors = {}
                for k, fn in engines.items():
                    out = fn()
                    if k.startswith("stpotr"):
                        world = np.asarray(out).reshape(ref_world.shape)
                        errors[k] = float(np.abs(world - ref_world).max())
                    else:
                        errors[k] = float(np.abs(as_network_output(out) - ref_net).max())
                if threads == 1:
                    times = interleaved(engines, args.seconds, args.gap)
                else:
                    times = interleaved(engines, 2 * args.seconds, args.gap_threads)
                if batch == 1 and threads == 1:
                    for key, period in (("stpotr_alone_b1", 0.0), ("stpotr_10hz_b1", 0.1)):
                        solo = np.asarray(alone(engines["stpotr"], max(args.seconds, 6.0), period))
                        entry[key] = {
                            "calls": len(solo),
                            "p50_ms": float(np.percentile(solo, 50)) * 1e3,
                            "p99_ms": float(np.percentile(solo, 99)) * 1e3,
                            "max_ms": float(solo.max()) * 1e3,
                        }
                p50s = {k: float(np.percentile(v, 50)) for k, v in times.items()}
                for k, v in times.items():
                    row = {
                        "engine": k,
                        "batch": batch,
                        "threads": threads,
                        "calls": len(v),
                        "p50_ms": p50s[k] * 1e3,
                        "p99_ms": float(np.percentile(v, 99)) * 1e3,
                        "samples_per_s": batch / p50s[k],
                        "ratio_to_stpotr": p50s[k] / p50s["stpotr"],
                        "max_abs_err": errors[k],
                        "err_vs": "reference world output (m)"
                        if k.startswith("stpotr")
                        else "torch eager network output",
                        "flops": flops,
                    }
                    entry["cases"].append(row)
                    print(
                        f"{name:5} b{batch:<2} t{threads} {k:14} p50 {row['p50_ms']:9.3f} ms  p99 "
                        f"{row['p99_ms']:9.3f} ms  x{row['ratio_to_stpotr']:6.2f}  err {errors[k]:.1e}",
                        flush=True,
                    )
                if isinstance(compiled.get(batch), Exception):
                    entry.setdefault("errors", {})[f"torch.compile b{batch}"] = repr(compiled[batch])[:300]
    # The machine's rates last, after the engines (same run).
    sgemm = sgemm_rate()
    largest = max(e["weight_bytes"] for e in results["models"].values())
    bw = bandwidth(largest)
    results["sgemm_gflops_1thread"] = sgemm
    results["read_bandwidth_gbs_1thread"] = bw
    results["python_overhead_us"] = overheads()
    results["load_average_at_end"] = os.getloadavg()
    best_sgemm, best_bw = max(sgemm.values()), max(bw.values())
    for entry in results["models"].values():
        for row in entry["cases"]:
            compute = row["flops"] / (best_sgemm * 1e9)
            memory = entry["weight_bytes"] / (best_bw * 1e9)
            roof = max(compute, memory)
            row["roofline_ms"] = roof * 1e3
            row["roofline_fraction"] = roof / (row["p50_ms"] * 1e-3)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "speed.json").write_text(json.dumps(results, indent=1))
    (args.out / "speed.md").write_text(markdown(results))
    print((args.out / "speed.md").read_text())


def case(r: dict[str, Any], model: str, engine: str, batch: int, threads: int) -> dict[str, Any] | None:
    rows = r["models"].get(model, {}).get("cases", [])
    return next(
        (c for c in rows if (c["engine"], c["batch"], c["threads"]) == (engine, batch, threads)), None
    )


def targets(r: dict[str, Any]) -> list[str]:
    """The speed targets, measured in this run: (target, measured, met) rows."""
    out = ["## Targets, this run", "", "| target | measured | met |", "|---|---|---|"]

    def row(target: str, measured: str, met: bool) -> None:
        out.append(f"| {target} | {measured} | {'yes' if met else 'no'} |")

    # f32, then every reduced precision, against the f32 peers.
    engines = {c["engine"] for c in r["models"].get("paper", {}).get("cases", [])}
    for engine in ["stpotr", *sorted(e for e in engines if e.startswith("stpotr "))]:
        s, note = case(r, "paper", engine, 1, 1), "" if engine == "stpotr" else " (f32)"
        for peer, bound in (("onnxruntime", 0.5), ("torch eager", 0.25)):
            p = case(r, "paper", peer, 1, 1)
            if s and p:
                ratio = s["p50_ms"] / p["p50_ms"]
                row(
                    f"paper b1 1 thread: {engine} p50 <= {bound}x {peer}{note}",
                    f"{ratio:.2f}x ({s['p50_ms']:.1f} / {p['p50_ms']:.1f} ms)",
                    ratio <= bound,
                )
    st = case(r, "paper", "stpotr", 1, 1)
    if st:
        f = st["roofline_fraction"]
        row(
            "paper b1 1 thread: within 2x of the roofline",
            f"{1 / f:.2f}x the roofline ({st['roofline_ms']:.1f} ms)",
            f >= 0.5,
        )
    for key, how in (("stpotr_alone_b1", "back to back"), ("stpotr_10hz_b1", "at 10 Hz")):
        small = r["models"].get("small", {}).get(key)
        if small:
            row(
                f"small b1: `stpotr.predict` p99 <= 100 us ({how})",
                f"p99 {small['p99_ms'] * 1e3:.0f} us (p50 {small['p50_ms'] * 1e3:.0f} us)",
                small["p99_ms"] <= 0.1,
            )
    # Keyed with the window's shape, which models change.
    rows = r.get("python_overhead_us", {})
    over = next((v for k, v in rows.items() if k.startswith(PREDICTOR_F64)), None)
    if over is not None:
        row("small b1: Python-side overhead <= 10 us", f"{over:.1f} us", over <= 10)
    for model in r["models"]:
        for threads in THREADS:
            s, o = case(r, model, "stpotr", 32, threads), case(r, model, "onnxruntime", 32, threads)
            if s and o:
                ratio = s["samples_per_s"] / o["samples_per_s"]
                row(
                    f"{model} b32 {threads} thread{'s' if threads > 1 else ''}: throughput >= onnxruntime",
                    f"{ratio:.2f}x ({s['samples_per_s']:.0f} / {o['samples_per_s']:.0f} samples/s)",
                    ratio >= 1.0,
                )
    return out + [""]


def markdown(r: dict[str, Any]) -> str:
    m = r["machine"]
    lines = [
        "# Peer benchmark (benches/peers.py)",
        "",
        f"Machine: {m.get('Model name', '?')}, {m.get('CPU(s)', '?')} CPUs, L2 {m.get('L2 cache', '?')}, "
        f"L3 {m.get('L3 cache', '?')}; load average at start {m['load_average_at_start'][0]:.2f}, "
        f"at end {r['load_average_at_end'][0]:.2f} (shared machine: compare ratios, not absolute times). "
        f"torch {m['torch']}, Python {m['python']}.",
        "",
        "Single-thread SGEMM: "
        f"{', '.join(f'{k} {v:.0f}' for k, v in r['sgemm_gflops_1thread'].items())} GFLOP/s; "
        f"single-thread read bandwidth: "
        f"{', '.join(f'{k} {v:.1f}' for k, v in r['read_bandwidth_gbs_1thread'].items())} GB/s "
        "(best of each is the roofline's rate).",
        "",
        "stpotr rows time `stpotr.Predictor.predict` (world frame in and out, checks included) and the raw "
        "binding `_core.Model.predict`; peers run the network alone in the model frame. Errors: stpotr "
        "against the PyTorch reference pipeline's world output (metres), peers against torch eager's network "
        "output. Ratio: p50 / stpotr's p50 (above 1: slower than stpotr). Roofline: max(FLOPs / SGEMM rate, "
        "weight bytes / bandwidth) over p50.",
        "",
    ]
    for name, e in r["models"].items():
        lines += [
            f"## {name} ({e['weight_bytes'] / 1e6:.1f} MB of f32 weights, "
            f"{e['cases'][0]['flops'] / 1e6:.0f} MFLOP per sample)",
            "",
            "| batch | threads | engine | p50 ms | p99 ms | samples/s | ratio to stpotr "
            "| roofline fraction | max abs err |",
            "|---:|---:|---|---:|---:|---:|---:|---:|---:|",
        ]
        for c in e["cases"]:
            lines.append(
                f"| {c['batch']} | {c['threads']} | {c['engine']} | {c['p50_ms']:.3f} | {c['p99_ms']:.3f} | "
                f"{c['samples_per_s']:.0f} | {c['ratio_to_stpotr']:.2f} | {c['roofline_fraction']:.2f} | "
                f"{c['max_abs_err']:.1e} |"
            )
        for key, how in (("stpotr_alone_b1", "back to back"), ("stpotr_10hz_b1", "one every 100 ms")):
            solo = e.get(key)
            if solo:
                lines.append(
                    f"\n`stpotr.predict` alone, batch 1, 1 thread, {solo['calls']} calls {how}: "
                    f"p50 {solo['p50_ms']:.3f} ms, p99 {solo['p99_ms']:.3f} ms, max {solo['max_ms']:.3f} ms."
                )
        for k, v in e.get("errors", {}).items():
            lines.append(f"\n{k} failed: `{v}`")
        lines.append("")
    rust = r.get("rust_latency", {})
    if rust:
        lines += [
            "## Rust-only latency (cargo bench --bench latency, batch 1, 1 thread, same run, "
            "before the engines: not interleaved, so the difference below is only indicative)",
            "",
        ]
        for name, row in rust.items():
            py = next(
                (
                    c
                    for c in r["models"].get(name, {}).get("cases", [])
                    if c["engine"] == "stpotr" and c["batch"] == 1 and c["threads"] == 1
                ),
                None,
            )
            extra = (
                f"; stpotr.Predictor.predict p50 - Rust p50 = {py['p50_ms'] - row['p50_ms']:.3f} ms"
                if py
                else ""
            )
            lines.append(
                f"- {name}: p50 {row['p50_ms']:.3f} ms, p99 {row['p99_ms']:.3f} ms, "
                f"max {row['max_ms']:.3f} ms "
                f"({row['iters']} calls, kernels {row['kernels']}){extra}"
            )
        lines.append("")
    if r.get("rust_latency_10hz"):
        lines += ["## The bundled model's size at 10 Hz (latency harness, `--gap 100`: cold caches)", ""]
        lines += [
            f"- {name}: p50 {row['p50_ms']:.3f} ms, p99 {row['p99_ms']:.3f} ms, max {row['max_ms']:.3f} ms "
            f"({row['iters']} calls)"
            for name, row in r["rust_latency_10hz"].items()
        ]
        lines.append("")
    over = r.get("python_overhead_us", {})
    if over:
        lines += ["## Python-side overhead (benches/python_overhead.py, same run)", ""]
        lines += [f"- {k}: {v:.2f} us" for k, v in over.items()]
        lines.append("")
    lines += targets(r)
    return "\n".join(lines)


if __name__ == "__main__":
    main()
