"""The accuracy harness: score weights files and baselines on a named protocol, write the results.

    python -m training.evaluate --protocol cross_dataset --model stpotr=bundled
    python -m training.evaluate --protocol lafan1_in_domain --model stpotr=runs/lafan1/small.safetensors \\
        --model mlp=runs/lafan1/mlp.safetensors --noise-study --bone-study

Writes `<out>/<name>.md` and `.json`, `<name>_horizon.png` (error against horizon) and
`<name>_skeletons.png` (predicted skeletons against the truth, like the paper's Figure 3); `<name>`
is `accuracy_<protocol>` unless `--name` says otherwise. The baselines of `stpotr.metrics` (zero,
constant and fitted velocity; the damped velocity, fitted on the training data) are always scored,
on all windows, the walking ones and the turning ones, with the facing-only hold-heading
reference. STPOTR weights run through the installed Rust core (`stpotr.Predictor`, the product
path); the learned baselines through PyTorch.

Every window of every 10 Hz phase (stride 1) of each held-out recording is scored. Metrics
(`stpotr.metrics`), in metres: trajectory = 3D hip position; pose = hip-relative joints, as the
norm of the 48-value error vector (the paper's number) and as the per-joint mean (MPJPE); in
degrees: facing = the angle between predicted and true hip-line heading, the goal's heading.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from safetensors import safe_open

import stpotr
from stpotr import data as sd
from stpotr import metrics
from stpotr.skeleton import N_IN, N_OUT, frame_ahead
from stpotr.train import baselines, dataset, export, frame
from training import reference

NOISE_LEVELS_M = (0.0, 0.01, 0.02, 0.05)
BONE_VARIANTS: tuple[tuple[str, str, float], ...] = (
    ("all x0.85", "all", 0.85),
    ("as recorded", "all", 1.0),
    ("all x1.15", "all", 1.15),
    ("legs x0.85", "legs", 0.85),
    ("legs x1.15", "legs", 1.15),
    ("torso x0.85", "torso", 0.85),
    ("torso x1.15", "torso", 1.15),
)
Predict = Callable[[np.ndarray], np.ndarray]


@dataclass
class Method:
    name: str
    predict: Predict  # world history (B, frames, 17, 3) -> world future (B, 20, 17, 3)
    source: str
    pose: bool = True  # False: the method predicts no pose (its pose is the held last frame)
    # The observed frames it reads, the last of each window's (None: the simple baselines, which
    # read every frame the windows hold; the windows are as long as the longest of these).
    history_frames: int | None = None

    def seen(self, x: np.ndarray) -> np.ndarray:
        return x if self.history_frames is None else frame.observed(x, self.history_frames)


def calibrated(training: dict, config: dict) -> str:
    """How `python/stpotr/train/calibrate.py` changed the trained network, as a clause of its source."""
    cal = training.get("calibration") or {}
    if not cal and training.get("init") and config.get("gains"):
        return f"; the per-frame gains of its `--init {training['init']}` kept"
    if "gains_from" in cal:
        return f"; per-frame gains of `{Path(cal['gains_from']).name}`"
    data = str(cal.get("validation", ""))
    data = f"user:{Path(data.removeprefix('user:')).name}" if data.startswith("user:") else data
    if "gains" in cal:
        return f"; per-frame gains fitted on the `{data}` validation"
    if "pose_residual_scale" in cal:
        return f"; pose residual scale {cal['pose_residual_scale']}"
    return ""


def load_method(name: str, spec: str) -> Method:
    """`spec`: `bundled`, or a .safetensors file of STPOTR (Rust core) or of a baseline (PyTorch)."""
    if spec == "bundled":
        predictor = stpotr.Predictor.load()
        return Method(
            name,
            lambda x: predictor.predict(x).joints,
            f"bundled `{predictor.path.name}`",
            history_frames=predictor.history_frames,
        )
    with safe_open(spec, framework="np") as f:
        meta = f.metadata() or {}
    training = json.loads(meta.get("training", "{}"))
    config = json.loads(meta.get("config", "{}"))
    command = training.get("command", "command unknown")
    source = f"`{Path(spec).name}` ({command}{calibrated(training, config)})"
    if meta.get("format") == export.BASELINE_FORMAT:
        model, stats, _ = export.load(spec)
        return Method(
            name,
            lambda x: reference.predict_world(model, stats, x),  # type: ignore[arg-type]
            source,
            pose=config.get("kind") != "hip_gru",
            history_frames=frame.frames_read(model.cfg),
        )
    predictor = stpotr.Predictor.load(spec)
    return Method(
        name, lambda x: predictor.predict(x).joints, source, history_frames=predictor.history_frames
    )


def builtin_methods(
    damped: dict[str, Any] | None = None,
    damped_source: str = "",
    blend: dict[str, Any] | None = None,
    blend_source: str = "",
) -> list[Method]:
    """The simple baselines of every table (`stpotr.metrics.baselines`); the damped velocity and
    the velocity blend when their fitted parameters are given."""
    out = []
    gains = blend["gains"] if blend else None
    notes = {metrics.DAMPED: f" ({damped_source}: {damped})", metrics.BLEND: f" ({blend_source})"}
    for name in metrics.baselines(np.zeros((1, N_IN, 17, 3)), N_OUT, damped, gains):
        source = metrics.BASELINE_SOURCES[name] + notes.get(name, "")
        out.append(
            Method(name, lambda x, name=name: metrics.baselines(x, N_OUT, damped, gains)[name], source)  # type: ignore[misc]
        )
    return out


def training_info(spec: str) -> tuple[dict[str, Any], Path]:
    """The `training` metadata of a weights file (`bundled`: the default) and its path."""
    path = stpotr.Predictor.load().path if spec == "bundled" else Path(spec)
    with safe_open(str(path), framework="np") as f:
        return json.loads((f.metadata() or {}).get("training", "{}")), path


def damped_params(methods_specs: list[str], protocol: str) -> tuple[dict[str, Any], str]:
    """The damped baseline's parameters: fitted on the training windows of the first weights file
    that stores them (train.py does), else fitted here on the protocol's training data."""
    for spec in methods_specs:
        training, path = training_info(spec)
        if training.get("damped_baseline"):
            return training["damped_baseline"], f"fitted on the training windows of `{path.name}`"
    train = {"cross_dataset": "permissive", "lafan1_in_domain_val": "lafan1_in_domain"}.get(
        protocol, protocol
    )
    data = dataset.load(train)
    return baselines.fit_damped(data.train_x, data.train_y), f"fitted on the `{train}` training windows"


def blend_params(methods_specs: list[str]) -> tuple[dict[str, Any] | None, str]:
    """The velocity blend's gains from the first weights file that stores them (calibrate.py
    `--gains` fits them beside the model's, on the same validation windows), else none."""
    for spec in methods_specs:
        training, path = training_info(spec)
        if training.get("velocity_blend"):
            blend = training["velocity_blend"]
            return blend, f"fitted on the `{blend['validation']}` validation windows, stored in `{path.name}`"
    return None, ""


def history_of(methods: list[Method]) -> int:
    """Observed frames per window: the most any method reads (N_IN if none says)."""
    return max([m.history_frames for m in methods if m.history_frames is not None], default=N_IN)


def windows(recordings: list[sd.Recording], history: int = N_IN) -> tuple[np.ndarray, np.ndarray]:
    return sd.recording_windows(recordings, history, N_OUT)


def predict_all(method: Method, x: np.ndarray, batch: int = 512) -> np.ndarray:
    x = method.seen(x)
    return np.concatenate([method.predict(x[i : i + batch]) for i in range(0, len(x), batch)])


def score(
    methods: list[Method],
    x: np.ndarray,
    y: np.ndarray,
    x_seen: np.ndarray | None = None,
    keep: np.ndarray | None = None,
) -> dict:
    """Each method's summary and per-frame errors; `x_seen` (noisy history) is what the methods see;
    `keep`: a mask of the windows to score."""
    seen = x if x_seen is None else x_seen
    if keep is not None:
        seen, y = seen[keep], y[keep]
    return metrics.score({m.name: predict_all(m, seen) for m in methods}, y)


FACING_AT = ("0.5s", "1s", "2s")


def targets_table(
    by_slice: dict[str, tuple[int, dict]], pose_ok: dict[str, bool], hold: dict[str, dict] | None = None
) -> list[str]:
    """The issue's numbers per slice: 2 s hip error, pose ADE, and both at 0.1 s and 0.5 s; the
    facing error at 0.5, 1 and 2 s, with the hold-heading reference's row (`hold`, per slice)."""
    facing_head = " | ".join(f"facing @{h}" for h in FACING_AT)
    lines = [
        "| slice | method | hip FDE 2 s | pose ADE | hip @0.1s | hip @0.5s | pose @0.1s | pose @0.5s | "
        f"{facing_head} |",
        "|---" * (8 + len(FACING_AT)) + "|",
    ]
    for slice_name, (count, res) in by_slice.items():
        for name, r in res.items():
            s, f = r["summary"], r["per_frame"]
            pose = [f"{s['pose_ade']:.3f}", f"{f['pose'][0]:.3f}", f"{f['pose'][4]:.3f}"]
            facing = [f"{s[f'facing_at_{h}']:.1f}" for h in FACING_AT]
            if not pose_ok[name]:  # a held pose holds the facing: the hold-heading row's numbers
                pose, facing = ["(held)"] * 3, ["(held)"] * len(FACING_AT)
            lines.append(
                f"| {slice_name} ({count}) | {name} | {s['trajectory_fde']:.3f} | {pose[0]} | "
                f"{f['trajectory'][0]:.3f} | {f['trajectory'][4]:.3f} | {pose[1]} | {pose[2]} | "
                + " | ".join(facing)
                + " |"
            )
        if hold and slice_name in hold:
            s = hold[slice_name]["summary"]
            facing = [f"{s[f'facing_at_{h}']:.1f}" for h in FACING_AT]
            cells = ["-"] * 6 + facing  # a facing-only reference
            lines.append(f"| {slice_name} ({count}) | {metrics.HOLD} | " + " | ".join(cells) + " |")
    return lines + [""]


def noise_study(methods: list[Method], x: np.ndarray, y: np.ndarray, seed: int = 0) -> dict:
    """Gaussian noise (per coordinate) on the observed frames; the same draw for every method."""
    rng = np.random.default_rng(seed)
    unit = rng.normal(0.0, 1.0, x.shape)
    return {f"{s:g}": score(methods, x, y, x + s * unit) for s in NOISE_LEVELS_M}


def bone_study(methods: list[Method], x: np.ndarray, y: np.ndarray) -> dict:
    """Test skeletons with bone lengths scaled (whole body, legs only, torso only), past and future."""
    out = {}
    for label, group, factor in BONE_VARIANTS:
        scale = sd.group_scale(group, factor)
        out[label] = score(methods, sd.scale_bones(x, scale), sd.scale_bones(y, scale))
    return out


# ---- Markdown -----------------------------------------------------------------------------------

HORIZONS = [f"{h:g}s" for h in metrics.HORIZONS_S]


def main_tables(results: dict, pose_ok: dict[str, bool]) -> list[str]:
    def row(name: str, s: dict[str, float], q: str) -> str:
        if q != "trajectory" and not pose_ok[name]:
            return f"| {name} | " + " | ".join(["(held pose)"] * 6) + " |"
        cells = [s[f"{q}_ade"], *[s[f"{q}_at_{h}"] for h in HORIZONS], s[f"{q}_fde"]]
        return f"| {name} | " + " | ".join(f"{c:.3f}" for c in cells) + " |"

    lines = []
    for q, title in (
        ("trajectory", "hip trajectory (3D)"),
        ("pose", "pose, norm of the 48-value error (the paper's metric)"),
        ("pose_mpjpe", "pose, mean per-joint error"),
    ):
        lines += [
            f"**{title}**, metres",
            "",
            "| method | ADE | " + " | ".join(f"@{h}" for h in HORIZONS) + " | FDE |",
            "|---" * 7 + "|",
        ]
        for name, r in results.items():
            lines.append(row(name, r["summary"], q))
        lines.append("")
    return lines


def study_table(study: dict, pose_ok: dict[str, bool], what: str) -> list[str]:
    methods = list(next(iter(study.values())))
    lines = [
        f"| {what} | " + " | ".join(f"{m}: traj FDE / pose ADE" for m in methods) + " |",
        "|---" * (len(methods) + 1) + "|",
    ]
    for level, res in study.items():
        cells = []
        for m in methods:
            s = res[m]["summary"]
            pose = f"{s['pose_ade']:.3f}" if pose_ok[m] else "-"
            cells.append(f"{s['trajectory_fde']:.3f} / {pose}")
        lines.append(f"| {level} | " + " | ".join(cells) + " |")
    return lines + [""]


# ---- plots --------------------------------------------------------------------------------------


def plot_horizon(results_by_set: dict[str, dict], path: Path, pose_ok: dict[str, bool]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = list(results_by_set)
    fig, axes = plt.subplots(len(sets), 3, figsize=(13, 3.4 * len(sets)), squeeze=False)
    t = (np.arange(N_OUT) + 1) / metrics.FRAME_RATE
    for i, set_name in enumerate(sets):
        for j, (q, label, error) in enumerate(
            (
                ("trajectory", "hip trajectory", "hip position error (m)"),
                ("pose", "pose (48-norm)", "pose error: norm of the 48 hip-relative values (m)"),
                ("pose_mpjpe", "pose (per joint)", "mean per-joint position error (m)"),
            )
        ):
            ax = axes[i, j]
            curves = {
                name: r["per_frame"][q]
                for name, r in results_by_set[set_name].items()
                if q == "trajectory" or pose_ok[name]
            }
            for name, curve in curves.items():
                ax.plot(t, curve, label=name, lw=2 if name.startswith("stpotr") else 1.2)
            # Constant velocity's pose error runs away; keep the others readable.
            top = 1.3 * max(max(c) for n, c in curves.items() if n != "constant velocity")
            if max(curves.get("constant velocity", [0.0])) > top:
                ax.set_ylim(0, top)
                label += ", constant velocity off the scale"
            ax.set_title(f"{set_name}: {label}", fontsize=9)
            ax.set_xlabel("prediction horizon (s ahead of the last observed frame)")
            ax.set_ylabel(error, fontsize=8)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, title="method", title_fontsize=7)
    fig.suptitle("Prediction error against how far ahead (mean over the windows)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_skeletons(method: Method, x: np.ndarray, y: np.ndarray, path: Path, count: int = 3) -> Path:
    """Side views in each window's own frame (x forward, z up): observed, truth and prediction at
    0.5, 1.0, 1.5 and 2.0 s, for the windows whose hip travels the farthest (the hard ones)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stpotr.train import frame

    travel = np.linalg.norm(y[:, -1, 0, :2] - x[:, -1, 0, :2], axis=-1)
    picks = np.argsort(travel)[::-1][: count * 40 : 40]  # far-travelling but not all one stretch
    pred = method.predict(method.seen(x[picks]))
    fig, axes = plt.subplots(len(picks), 1, figsize=(11, 2.6 * len(picks)), squeeze=False)
    frames = [frame_ahead(h) for h in metrics.HORIZONS_S]
    for ax, k, p in zip(axes[:, 0], picks, pred, strict=True):
        origin, cs = frame.transform(x[k : k + 1], True)
        shown = np.concatenate([x[k, -1:], y[k, frames], p[frames]])[None]  # (1, 9, 17, 3)
        pose, traj = frame.to_model(shown, origin, cs)
        local = traj[0, :, None, :] + np.concatenate([np.zeros((9, 1, 3)), pose[0].reshape(9, 16, 3)], 1)
        for i, q in enumerate(local):
            colour, alpha = ("0.5", 1.0) if i == 0 else ("k", 1.0) if i <= len(frames) else ("tab:red", 0.8)
            for child, parent in enumerate(sd.PARENTS):
                if parent >= 0:
                    ax.plot(q[[parent, child], 0], q[[parent, child], 2], c=colour, lw=1.4, alpha=alpha)
        ax.set_aspect("equal")
        ax.set_title(
            f"window {k}: grey observed, black truth, red {method.name} at 0.5/1/1.5/2 s", fontsize=8
        )
        ax.set_xlabel("forward (m, in the window's own frame)")
        ax.set_ylabel("up (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---- the command --------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--protocol",
        required=True,
        choices=["cross_dataset", "lafan1_in_domain", "lafan1_in_domain_val", "permissive", "h36m"],
    )
    ap.add_argument(
        "--model", action="append", default=[], metavar="NAME=SPEC", help="SPEC: bundled or a weights file"
    )
    ap.add_argument("--h36m", default=None, help="data_3d_h36m.npz for the h36m protocol")
    ap.add_argument("--noise-study", action="store_true", help="also score noisy observations (0-5 cm)")
    ap.add_argument("--bone-study", action="store_true", help="also score rescaled test skeletons")
    ap.add_argument("--skeletons", default=None, help="method whose predictions the skeleton plot shows")
    ap.add_argument(
        "--draw-any-licence",
        action="store_true",
        help="draw skeletons of non-permissive data too (local use)",
    )
    ap.add_argument("--out", type=Path, default=Path("docs/results"))
    ap.add_argument("--name", default=None, help="file stem (default accuracy_<protocol>)")
    ap.add_argument("--note", default="", help="a sentence for the top of the Markdown file")
    args = ap.parse_args(argv)

    specs = []
    for item in args.model:
        name, sep, spec = item.partition("=")
        if not sep:
            ap.error(f"--model {item!r}: expected NAME=SPEC")
        specs.append((name, spec))
    damped, damped_source = damped_params([spec for _, spec in specs], args.protocol)
    methods = builtin_methods(damped, damped_source, *blend_params([spec for _, spec in specs]))
    methods += [load_method(name, spec) for name, spec in specs]
    pose_ok = {m.name: m.pose for m in methods}
    sets = dataset.test_sets(args.protocol, args.h36m)
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.name or f"accuracy_{args.protocol}"
    payload: dict[str, Any] = {
        "protocol": args.protocol,
        "command": "python -m training.evaluate " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:])),
        "methods": {m.name: m.source for m in methods},
        "sets": {},
    }
    md = [
        f"# Accuracy: `{args.protocol}` protocol" + (f" ({args.name})" if args.name else ""),
        "",
        f"Made by `{payload['command']}`.",
        "",
        *([args.note, ""] if args.note else []),
        f"Every window ({history_of(methods)} observed, {N_OUT} predicted frames at 10 Hz, stride 1, "
        "every phase of the source rate) of each held-out recording; a model reads its own last "
        "`n_in` of them, the simple baselines all. Methods:",
        "",
        *[f"- **{m.name}**: {m.source}" for m in methods],
        "",
    ]
    main_results = {}
    history = history_of(methods)
    for set_name, recordings in sets:
        x, y = windows(recordings, history)
        print(f"{set_name}: {len(x)} windows", file=sys.stderr)
        walk, turn = metrics.walking(x), metrics.turning(x, y)
        res: dict[str, Any] = {"windows": len(x), "main": score(methods, x, y)}
        res["walking_windows"] = int(walk.sum())
        res["walking"] = score(methods, x, y, keep=walk) if walk.any() else {}
        res["turning_windows"] = int(turn.sum())
        res["turning"] = score(methods, x, y, keep=turn) if turn.any() else {}
        main_results[set_name] = res["main"]
        slices = {"all": (len(x), res["main"])}
        if walk.any():
            slices["walking"] = (int(walk.sum()), res["walking"])
        if turn.any():
            slices["turning"] = (int(turn.sum()), res["turning"])
        # Keyed like the methods' scores ("main": all windows).
        keeps = {"main": None, "walking": walk, "turning": turn}
        hold = {
            k: metrics.hold_heading(x, y, keep) for k, keep in keeps.items() if keep is None or keep.any()
        }
        res["hold_heading"] = hold
        md += [
            f"## {set_name} ({len(x)} windows, {int(walk.sum())} walking, {int(turn.sum())} turning)",
            "",
            "**the targets**: all windows, the walking ones "
            f"(observed hip >= {metrics.WALKING_SPEED} m/s) and the turning ones (the true facing "
            f"leaves the last observed one by more than {metrics.TURNING_DEG:g} degrees within the "
            f"horizon), metres; facing in degrees ({metrics.HOLD}: {metrics.HOLD_SOURCE})",
            "",
            *targets_table(slices, pose_ok, {"all" if k == "main" else k: v for k, v in hold.items()}),
            *main_tables(res["main"], pose_ok),
        ]
        if args.noise_study:
            res["noise"] = noise_study(methods, x, y)
            md += [
                "**noise robustness**: Gaussian noise of the given std (m, per coordinate) on the observed "
                "frames; the truth is clean. Trajectory FDE (2 s) / pose ADE (48-norm), metres.",
                "",
                *study_table(res["noise"], pose_ok, "noise, m"),
            ]
        if args.bone_study:
            res["bones"] = bone_study(methods, x, y)
            md += [
                "**body proportions**: every test skeleton's bones scaled (legs = thighs and shins, torso = "
                "hip to head), past and future alike. Trajectory FDE (2 s) / pose ADE (48-norm), metres.",
                "",
                *study_table(res["bones"], pose_ok, "skeleton"),
            ]
        payload["sets"][set_name] = res
    png = plot_horizon(main_results, args.out / f"{stem}_horizon.png", pose_ok)
    md += [f"![error against horizon]({png.name})", ""]
    shown = next((m for m in methods if m.name == args.skeletons), methods[-1])
    # x, y: the last set's windows, from the loop above.
    if all(r.permissive for r in sets[-1][1]) or args.draw_any_licence:
        png = plot_skeletons(shown, x, y, args.out / f"{stem}_skeletons.png")
        md += [f"![predicted skeletons]({png.name})", ""]
    else:  # a drawing of the poses would be a derivative of data whose licence forbids that
        md += [
            "No skeleton figure: the test data's licence does not allow derivatives "
            "(`--draw-any-licence` draws one for local use).",
            "",
        ]
    (args.out / f"{stem}.md").write_text("\n".join(md))
    (args.out / f"{stem}.json").write_text(json.dumps(payload, indent=1) + "\n")
    print("\n".join(md))
    print(f"wrote {args.out / stem}.md, .json and PNGs", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
