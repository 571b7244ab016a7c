"""The `stpotr` command: `stpotr fetch` downloads the real recordings, `stpotr eval` scores a model,
`stpotr finetune` fine-tunes one on your recordings, `stpotr demo` runs the closed-loop robot
follow-ahead simulation, `stpotr ros` / `stpotr ros2` the nodes."""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn, get_args

from . import __version__, atomic, metrics
from .data.folder import Units, Up
from .predictor import Precision, Predictor, predict_all
from .scoring import (
    BUNDLED,
    SPREAD_LEVEL,
    evaluate_folder,
    format_folder,
    spread_cells,
    spreads_of,
    training_record,
)


class UsageError(ValueError):
    """An option out of range: `main` prints it as one line, before any long work."""


def _check_threads(threads: int) -> None:
    from . import _core

    if not 1 <= threads <= _core.MAX_THREADS:
        raise UsageError(f"--threads must be an integer from 1 to {_core.MAX_THREADS}, got {threads}")


def _check_names(names: Sequence[str]) -> None:
    """Every name registered: else one line with the known names."""
    from .data import recordings

    for name in names:
        recordings.check_name(name)


def _check_data(names: Sequence[str]) -> None:
    """Every recording's data fetched: else the one line that says what to fetch."""
    from .data import recordings

    for name in names:
        problem = recordings.missing(name)
        if problem is not None:
            raise FileNotFoundError(problem)


def evaluate_recording(predictor: Predictor, name: str, batch: int = 256) -> dict[str, dict[str, Any]]:
    """Every 10 Hz phase, every window (stride 1): the model against the baselines of
    `stpotr.metrics` (the damped one and the velocity blend with the parameters stored in the
    weights, fitted on their training / validation data) and the facing-only hold-heading
    reference (`metrics.HOLD`), on all windows, the walking ones and the turning ones."""
    from . import data

    n_in, n_out = predictor.history_frames, predictor.n_out
    x, y = data.recording_windows([data.load_recording(name)], n_in, n_out)
    if len(x) == 0:
        raise ValueError(f"{name} is shorter than one {n_in + n_out}-frame window at 10 Hz")
    training = training_record(predictor)
    blend = training.get("velocity_blend", {}).get("gains")
    mine = predict_all(predictor, x, batch)
    methods = {"stpotr": mine.joints, **metrics.baselines(x, n_out, training.get("damped_baseline"), blend)}
    spreads = spreads_of(predictor, mine, x)  # how sure, where the weights say
    out: dict[str, dict[str, Any]] = {}
    for slice_name, keep in metrics.slices(x, y).items():
        if keep.any():
            scored = metrics.score(methods, y, keep)
            out[slice_name] = {m: r["summary"] for m, r in scored.items()}
            out[slice_name][metrics.HOLD] = metrics.hold_heading(x, y, keep)["summary"]
            out[slice_name]["_windows"] = {"count": float(keep.sum())}
            if spreads:
                out[slice_name]["_spread"] = {
                    m: spread_cells(s, methods[m], y, keep) for m, s in spreads.items()
                }
    return out


TABLE_COLUMNS = (
    "trajectory_ade",
    "trajectory_fde",
    "pose_ade",
    "pose_fde",
    "pose_mpjpe_ade",
    "facing_at_0.5s",
    "facing_at_1s",
    "facing_at_2s",
)


def _cell(m: dict[str, float], column: str) -> str:
    if column not in m:  # the hold-heading reference has facing numbers only
        return "-"
    return f"{m[column]:.1f}" if column.startswith("facing") else f"{m[column]:.3f}"


def format_table(name: str, results: dict[str, dict[str, Any]]) -> str:
    cols = TABLE_COLUMNS
    lines = []
    for slice_name, res in results.items():
        lines += [
            f"### {name}, {slice_name} windows ({int(res['_windows']['count'])}, metres; facing: degrees)",
            "",
            "| method | " + " | ".join(cols) + " |",
            "|---" * (len(cols) + 1) + "|",
        ]
        for method, m in res.items():
            if not method.startswith("_"):
                lines.append(f"| {method} | " + " | ".join(_cell(m, c) for c in cols) + " |")
        lines.append("")
        for method, c in res.get("_spread", {}).items():
            lines.append(
                f"How sure, {method}: the hip inside its {SPREAD_LEVEL:.0%} ellipse in "
                f"{c['hip_in_90']:.0%} of the windows, NLL {c['hip_nll']:.2f}."
            )
        if "_spread" in res:
            lines.append("")
    lines.append(
        "facing: the angle between predicted and true hip-line heading (the goal's heading); "
        f"{metrics.HOLD}: {metrics.HOLD_SOURCE}; turning windows: the true facing leaves the last "
        f"observed one by more than {metrics.TURNING_DEG:g} degrees within the horizon."
    )
    return "\n".join(lines)


def cmd_eval(args: argparse.Namespace) -> int:
    _check_threads(args.threads)
    if args.json:
        atomic.check_writable(Path(args.json).parent)
    predictor = Predictor.load(args.weights, threads=args.threads, precision=args.precision)
    if args.data is not None:
        if args.recording or args.lafan:
            raise UsageError("--data evaluates a folder of your own: give it without --recording or --lafan")
        result = evaluate_folder(predictor, args.data)
        print(format_folder(result))
        if args.json:
            atomic.write_file(args.json, json.dumps(result, indent=2))
        return 0
    names = args.recording
    if not names:
        training = json.loads(predictor.metadata.get("training", "{}"))
        names = list(training.get("test_recordings", []))
        if args.lafan:
            names += ["lafan1/test", "lafan1/test2"]
    if not names:
        raise UsageError("no --recording given and the weights name no test recording")
    _check_names(names)
    _check_data(names)
    out = {}
    for name in names:
        results = evaluate_recording(predictor, name)
        out[name] = results
        print(format_table(name, results))
        print()
    if args.json:
        # Whole or not at all: a reader never sees a half-written file.
        atomic.write_file(args.json, json.dumps(out, indent=2))
    return 0


def cmd_finetune(args: argparse.Namespace) -> int:
    try:
        from .train import finetune
    except ImportError as err:  # torch is the train extra's
        raise ValueError(f'it needs the train extra: pip install "stpotr[train]" ({err})') from None
    _check_threads(args.threads)
    if args.steps is not None and args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    out = Path(args.out)
    atomic.check_writable(out.parent)
    recipe = finetune.RECIPE if args.steps is None else dataclasses.replace(finetune.RECIPE, steps=args.steps)
    argv = sys.argv[1:] if sys.argv[1:2] == ["finetune"] else None
    try:
        result = finetune.finetune(
            args.data,
            out,
            recipe=recipe,
            threads=args.threads,
            seed=args.seed,
            run_dir=args.run_dir,
            resume=args.resume,
            units=args.units,
            up=args.up,
            command=None if argv is None else "stpotr " + " ".join(shlex.quote(a) for a in argv),
        )
    except SystemExit as stop:  # the training loop's own refusals are one line too
        raise ValueError(str(stop.code)) from None
    except KeyboardInterrupt:
        print(
            f"stpotr finetune: interrupted; {out} is as it was; --resume continues from the last checkpoint",
            file=sys.stderr,
        )
        return 130
    print(format_folder(result))
    print(f"\nHeld out: {result['held_out']}.")
    mine, base = result["methods"]["this model"], result["methods"][BUNDLED]
    if mine["hip_at_2s"] < base["hip_at_2s"] and mine["pose"] < base["pose"]:
        print(f"wrote {out}")
    else:
        print(f"wrote {out} anyway: it did not beat the bundled default on these recordings")
    if args.json:
        atomic.write_file(args.json, json.dumps(result, indent=2) + "\n")
    return 0


def cmd_fetch(args: argparse.Namespace) -> int:
    from .data import fetch

    return fetch.run(args.cache_dir, args.only)


def _demo_studies(args: argparse.Namespace, predictor: Predictor) -> list[tuple[str, Any, str]]:
    """(file stem, study, what it shows) for the main table and the two variants."""
    from . import demo
    from .demo import real_paths

    if args.lafan:
        recording, playback = LAFAN_RECORDING, 1.0
    else:
        recording, playback = args.recording, args.playback
    scenarios = demo.real_scenarios(recording, seconds=args.seconds, playback=playback)
    base = demo.SimConfig(noise=args.noise, seed=args.seed)
    fast = dataclasses.replace(base, limits=real_paths.FAST_BASE)
    runs = [
        (
            "follow",
            base,
            f"follow-ahead, {base.distance:g} m ahead of the predicted human, "
            f"pose-estimator noise {args.noise} m",
        ),
        (
            "follow_noise_free",
            dataclasses.replace(base, noise=0.0),
            "follow-ahead as above, but observing the motion capture without any noise",
        ),
        ("follow_3cm", dataclasses.replace(base, noise=0.03), "follow-ahead as above, 3 cm of noise"),
        (
            "follow_beside",
            dataclasses.replace(base, mode="beside-left"),
            f"follow-beside: {base.distance:g} m to the human's left; bearing scored from +90 degrees",
        ),
        (
            "follow_speed",
            dataclasses.replace(base, distance=0.9, speed_gain=1.0, min_distance=1.0, max_distance=2.5),
            "speed-dependent distance: d = clamp(0.9 m + 1.0 s * predicted speed, 1.0, 2.5)",
        ),
        ("follow_fast", fast, f"follow-ahead on the fast base, noise {args.noise} m"),
        (
            "follow_fast_noise_free",
            dataclasses.replace(fast, noise=0.0),
            "follow-ahead on the fast base, no noise",
        ),
        (
            "follow_fast_3cm",
            dataclasses.replace(fast, noise=0.03),
            "follow-ahead on the fast base, 3 cm of noise",
        ),
    ]
    if args.quick:
        runs = runs[:1]
    out = []
    reuse: dict[tuple[str, ...], demo.Episode] = {}  # the clairvoyant bound, once per setting
    for stem, cfg, what in runs:
        study = demo.run_study(
            scenarios, demo.DEMO_METHODS, cfg=cfg, predictor=predictor, label=f"{stem}: {what}", reuse=reuse
        )
        out.append((stem, study, what))
    return out


# Where `stpotr demo` writes, relative to the current directory: never paths of the repository.
DEMO_OUT = "stpotr-demo"


def _demo_header(args: argparse.Namespace, title: str) -> tuple[Path, str, list[str]]:
    """The output folder (made), the model's name and the Markdown title lines of a demo file."""
    out_dir = Path(args.out)
    model_name = "the bundled default" if args.weights is None else f"`{args.weights}`"
    line = " ".join(sys.argv[1:]) or "demo"
    return out_dir, model_name, [f"# {title}", "", f"Made by `stpotr demo` (command line: `{line}`).", ""]


def cmd_demo_real(args: argparse.Namespace, predictor: Predictor) -> int:
    """`stpotr demo --real`: follow-ahead on people's own paths (`stpotr.demo.real_paths`)."""

    from . import follow
    from .demo import real_paths, viz

    studies = real_paths.run(predictor, seed=args.seed)
    out_dir, model_name, md = _demo_header(args, "Follow-ahead on people's own paths (`stpotr demo --real`)")
    first = studies[0].study
    sources = [sc.source for sc in first.scenarios.values()]
    md += [
        f"Model: {model_name}. {len(sources)} episodes of {real_paths.EPISODE_S:g} s of control, each "
        "a recording's own path at 1x, unbent, where the hip walks (>= 0.5 m/s over 1 s) at least "
        f"half the time (`stpotr.demo.real_paths.episodes_from`): {'; '.join(sources)}. Four robot starts "
        "each. Robots: `fast` (`real_paths.FAST_BASE`, a base that keeps up with a brisk walker: "
        f"{real_paths.FAST_BASE}) and `turtlebot` (`RobotLimits()`: {follow.RobotLimits()}). "
        f"Controller: {first.config.controller_config()} (`stpotr.follow.Controller`, receding "
        "horizon, re-planned every 0.1 s against the person predicted for each step). Observation "
        "noise: Gaussian per coordinate, one draw per episode shared by every method. Methods: "
        "`stpotr`, `no-prediction` (the person as seen now, standing still: LBGP's naive baseline), "
        "`constant-velocity`, `fitted-velocity` (least squares over every observed frame), `oracle` "
        "(the true 2 s future), `clairvoyant` (the bound: the robot's whole path optimised offline "
        "with everyone's whole future known, under the same limits, `demo.clairvoyant_bound`; it "
        "starts from the controller's paths with the true future, and may not collide). "
        "Bystanders: each episode crossed at right angles by the next episodes' people "
        f"(`real_paths.with_bystanders`), at {' and '.join(f'{t:g} s' for t in real_paths.CROSSINGS_S)} "
        f"into the control, where the followed person is {real_paths.CROSS_AHEAD_S:g} s later; each "
        "bystander observed with the same noise and predicted by the same method.",
        "",
        "## Totals",
        "",
        real_paths.totals_table(studies),
        "",
        "## Against the references",
        "",
        "Each method's total reward as a fraction of the clairvoyant bound's (whole episodes), "
        "then of the ideal's (the true future executed perfectly: the robot at every step exactly "
        "where the goal made 1.9 s earlier put it, ignoring the robot's limits; steps from the 20th "
        "of every episode on, the first a perfect robot can reach).",
        "",
        real_paths.reference_table(studies),
        "",
        "## Where the reward is lost (`real_paths.loss_split`)",
        "",
        "The ideal as above. Oracle and STPOTR: the controller's totals over the same steps; "
        "executed literally: STPOTR's goals with a perfect tracker. Sums over episodes and starts.",
        "",
        real_paths.split_table(studies),
        "",
    ]
    for rs in studies:
        md += [f"### per recording, {rs.name}", "", real_paths.by_recording(rs.study), ""]
    payload: dict[str, Any] = {
        "model": "bundled (small.safetensors)" if args.weights is None else str(args.weights),
        "studies": [real_paths.study_json(rs) for rs in studies],
    }
    have = viz.available()
    drawn = real_paths.drawable(first)
    rrd_path = _rrd_path(args, out_dir / "follow_real.rrd")
    with atomic.FileSet() as files:
        if have["png"] and not args.no_png and drawn.episodes:
            png = files.add_drawn(out_dir / "follow_real_topview.png", lambda tmp: viz.plot_study(drawn, tmp))
            md += [
                "Top view of the permissive episodes without noise (LAFAN1's stay undrawn):",
                "",
                f"![real]({png.name})",
                "",
            ]
        if rrd_path and have["rrd"] and drawn.episodes:
            files.add_drawn(rrd_path, lambda tmp: viz.write_rrd(drawn, tmp))
        files.add_text(out_dir / "follow_real.md", "\n".join(md) + "\n")
        files.add_text(out_dir / "follow_real.json", json.dumps(payload, indent=1, default=str) + "\n")
        written = files.commit()
    print("\n".join(md[md.index("## Totals") : md.index("## Totals") + 3]))
    _say_written(written)
    return 0


def _rrd_path(args: argparse.Namespace, default: Path) -> Path | None:
    """Where the rerun recording goes: ``--rrd`` ('' for none), else ``default``."""
    if args.rrd is None:
        return default
    return Path(args.rrd) if args.rrd else None


def _say_written(written: Sequence[Path]) -> None:
    for path in written:
        hint = f" (open with: rerun {path})" if path.suffix == ".rrd" else ""
        print(f"wrote {path}{hint}")


# The longest human path `stpotr demo` takes (s): five minutes of walking. `--quick` then takes
# about 5 minutes of one core and 0.7 GB; the full demo (eight tables) several times as long.
MAX_SECONDS = 300.0
DEMO_RECORDING = "deepmimic/0walk_forward"
LAFAN_RECORDING = "lafan1/test2"  # `--lafan`: played at 1x


def _check_demo(args: argparse.Namespace) -> None:
    """Everything about the options that can be checked before the model is loaded."""
    from . import demo
    from .demo import real_paths

    _check_threads(args.threads)
    if not (math.isfinite(args.noise) and args.noise >= 0):
        raise UsageError(f"--noise must be a finite number >= 0 (m), got {args.noise}")
    low, high = demo.PLAYBACK_RANGE
    if not low <= args.playback <= high:  # NaN fails too
        raise UsageError(f"--playback must be a speed factor from {low:g} to {high:g}, got {args.playback}")
    if not (math.isfinite(args.seconds) and 0 < args.seconds <= MAX_SECONDS):
        raise UsageError(
            f"--seconds must be a number > 0 and at most {MAX_SECONDS:g} (s), got {args.seconds}"
        )
    if args.seed < 0:
        raise UsageError(f"--seed must be an integer >= 0, got {args.seed}")
    if args.real:
        names = list(real_paths.RECORDINGS)
    else:
        names = [LAFAN_RECORDING if args.lafan else args.recording]
    _check_names(names)
    atomic.check_writable(args.out)
    if args.rrd:
        atomic.check_writable(Path(args.rrd).parent)
    _check_data(names)


def cmd_demo(args: argparse.Namespace) -> int:

    from . import demo
    from .demo import viz

    _check_demo(args)
    predictor = Predictor.load(args.weights, threads=args.threads, precision=args.precision)
    if args.real:
        return cmd_demo_real(args, predictor)
    window = demo.window_of(predictor)
    (n_in, n_out), shortest = window, demo.shortest_seconds(window)
    if args.seconds < shortest:
        # No episode without a control step: n_in frames observed and n_out true future frames.
        raise UsageError(
            f"--seconds must be at least {shortest:g} for this model (its {n_in} observed and {n_out} "
            f"predicted frames at 10 Hz) and at most {MAX_SECONDS:g}, got {args.seconds}"
        )
    studies = _demo_studies(args, predictor)
    out_dir, model_name, md = _demo_header(args, "Follow-ahead in closed loop (`stpotr demo`)")
    have = viz.available()
    first = studies[0][1]
    scenario_sources = sorted({s.source for s in first.scenarios.values()})
    md += [
        f"Model: {model_name}. Human: {'; '.join(scenario_sources)}. Pose-estimator noise: "
        f"{args.noise} m (Gaussian, per coordinate, the same draw for every method; other tables "
        f"say theirs). Robot: {first.config.limits} (the tables `follow_fast*`: "
        f"`real_paths.FAST_BASE`). Controller: {first.config.controller_config()}.",
        "Reward: LBGP's per-step reward (Nikdel et al., ICRA 2021); a collision (d < 0.3 m) ends the "
        "episode with a further -0.5. (C) marks a collision.",
        "",
        "How: the human walk is bent along each path shape by re-rotating every frame about its hip "
        "(the body motion stays real; see `stpotr/demo/paths.py`). The robot starts 1.75 m from the human "
        "(left, right, in front, behind), facing the human's way, and acts at 10 Hz on the last "
        f"{first.window[0]} observed frames (the frames the model reads). Methods: `stpotr` (the "
        "model's 2 s prediction), `no-prediction` (the human as seen now, standing still: LBGP's "
        "naive baseline), `constant-velocity` (every joint keeps its last velocity), `oracle` (the "
        "true 2 s future), `clairvoyant` (the bound: the robot's whole path optimised offline with "
        "the whole future known, under the same limits, `demo.clairvoyant_bound`). The others "
        "drive the receding-horizon controller (`stpotr.follow.Controller`): every 0.1 s the "
        "robot's commands over the 2 s horizon are optimised against the follow pose around the "
        "person predicted for each step, "
        f"with a hard clearance of {first.config.control.min_clearance} m from the person predicted "
        "for the same step (growing by "
        f"{first.config.control.clearance_growth} m per second of look-ahead) and from the person as "
        f"observed now over the first {first.config.control.now_steps} steps (carried on at their "
        f"observed velocity, their reach growing as if they sped up at {first.config.control.now_accel} "
        "m/s², and kept out of the soft clearance too).",
        "",
    ]
    model = "bundled (small.safetensors)" if args.weights is None else str(args.weights)
    payload: dict[str, Any] = {"model": model, "noise": args.noise, "studies": {}}
    rrd_path = _rrd_path(args, out_dir / "follow.rrd")
    # The run's files land together or not at all (`stpotr.atomic.FileSet`): an interrupted run
    # leaves the previous run's complete set.
    with atomic.FileSet() as files:
        for stem, study, _ in studies:
            table = demo.markdown_table(study)
            print(table)
            print()
            md += [
                table,
                "",
                "<details><summary>per episode</summary>",
                "",
                demo.episode_details(study),
                "",
                "</details>",
                "",
            ]
            payload["studies"][stem] = demo.study_json(study)
            if have["png"] and not args.no_png:
                png = files.add_drawn(
                    out_dir / f"{stem}_topview.png", functools.partial(viz.plot_study, study)
                )
                md += [f"![{stem}]({png.name})", ""]
        if rrd_path and have["rrd"]:
            files.add_drawn(rrd_path, lambda tmp: viz.write_rrd(first, tmp))
        files.add_text(out_dir / "follow.md", "\n".join(md) + "\n")
        files.add_text(out_dir / "follow.json", json.dumps(payload, indent=1, default=str) + "\n")
        written = files.commit()
    _say_written(written)
    if not have["png"]:
        print(f"no PNGs: matplotlib is not installed ({viz.HINT})")
    if rrd_path and not have["rrd"]:
        print(f"no .rrd: rerun-sdk is not installed ({viz.HINT})")
    return 0


def cmd_ros(args: argparse.Namespace) -> int:
    try:
        from .ros import node

        node.import_ros()
    except ImportError as err:
        raise UsageError(str(err)) from None
    return node.main(["stpotr", *args.ros_args])


def cmd_ros2(args: argparse.Namespace) -> int:
    from .ros2 import node

    return node.main(["stpotr", *args.ros_args])


PRECISIONS = get_args(Precision)  # the weight precisions `Predictor.load` takes


class _Parser(argparse.ArgumentParser):
    """A usage error is one line, `stpotr <cmd>: error: ...`, and exit status 1, like the others."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message} (see `{self.prog} --help`)", file=sys.stderr)
        raise SystemExit(1)


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows the defaults, except where there is none to show (flags, options that default to None)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.default is None or action.default is False or action.default == []:
            return action.help or ""
        return super()._get_help_string(action) or ""


def parser() -> argparse.ArgumentParser:
    from . import demo

    ap = _Parser(prog="stpotr", description="Human trajectory and pose prediction.", formatter_class=_Help)
    ap.add_argument("--version", action="version", version=f"stpotr {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    f = sub.add_parser(
        "fetch", help="download the real motion recordings into the cache folder", formatter_class=_Help
    )
    f.add_argument(
        "--cache-dir", default=None, help="the cache folder (default: $STPOTR_DATA or ~/.cache/stpotr)"
    )
    f.add_argument(
        "--only",
        action="append",
        choices=_sources(),
        metavar="NAME",
        help=f"fetch only this source (repeatable): one of {', '.join(_sources())}; the demo needs pybullet",
    )
    f.set_defaults(func=cmd_fetch)
    e = sub.add_parser(
        "eval", help="predict real recordings and print the error against the truth", formatter_class=_Help
    )
    e.add_argument("--weights", default=None, help="a .safetensors file (default: the bundled model)")
    e.add_argument(
        "--recording",
        action="append",
        default=[],
        help="a recording name (repeatable; default: the test recordings the weights name)",
    )
    e.add_argument("--lafan", action="store_true", help="also evaluate on both LAFAN1 takes")
    e.add_argument(
        "--data",
        default=None,
        metavar="DIR",
        help="a folder of your own BVH, C3D or npz recordings: the model beside the bundled default, "
        "constant velocity and the velocity blend",
    )
    e.add_argument("--threads", type=int, default=1, help="prediction threads (1 to the core's maximum)")
    e.add_argument("--precision", choices=PRECISIONS, default="f32", help="weight precision (README)")
    e.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    e.set_defaults(func=cmd_eval)
    f = sub.add_parser(
        "finetune",
        help="fine-tune the bundled model on a folder of your recordings and say whether it paid "
        '(needs pip install "stpotr[train]")',
        formatter_class=_Help,
    )
    f.add_argument("data", metavar="DIR", help="a folder of BVH, C3D or npz recordings (or one file)")
    f.add_argument("--out", required=True, help="the .safetensors file to write")
    f.add_argument("--steps", type=int, default=None, help="optimisation steps (default: the recipe's 1500)")
    f.add_argument("--threads", type=int, default=1, help="PyTorch threads for training")
    f.add_argument("--seed", type=int, default=0, help="the training seed")
    f.add_argument(
        "--units", choices=get_args(Units), default="auto", help="BVH units (auto: from the thighs)"
    )
    f.add_argument("--up", choices=get_args(Up), default="auto", help="C3D up axis (auto: from the head)")
    f.add_argument("--run-dir", default=None, help="checkpoints (default: runs/finetune-<out stem>)")
    f.add_argument("--resume", action="store_true", help="continue an interrupted run from its checkpoints")
    f.add_argument("--json", default=None, help="also write the held-out table to this JSON file")
    f.set_defaults(func=cmd_finetune)
    d = sub.add_parser(
        "demo",
        help="closed-loop robot follow-ahead simulation on real motion capture",
        formatter_class=_Help,
    )
    d.add_argument("--weights", default=None, help="a .safetensors file (default: the bundled model)")
    d.add_argument("--threads", type=int, default=1, help="prediction threads (1 to the core's maximum)")
    d.add_argument("--precision", choices=PRECISIONS, default="f32", help="weight precision (README)")
    d.add_argument("--recording", default=DEMO_RECORDING, help="the real walk to steer (a registered name)")
    low, high = demo.PLAYBACK_RANGE
    d.add_argument(
        "--playback",
        type=float,
        default=0.6,
        help=f"playback speed factor of the walk, {low:g} to {high:g} (1: as recorded; the default "
        "walk then goes about 1 m/s, so 0.6 gives about 0.6 m/s)",
    )
    d.add_argument("--lafan", action="store_true", help="steer LAFAN1 (test2, 1x) instead (CC BY-NC-ND)")
    d.add_argument(
        "--seconds",
        type=float,
        default=18.0,
        help="length of each human path, s: at least the model's window less one frame (2.9 for the "
        f"bundled model: 10 observed + 20 predicted frames at 10 Hz), at most {MAX_SECONDS:g}",
    )
    d.add_argument(
        "--noise", type=float, default=0.01, help="pose-estimator noise, m (Gaussian per coordinate), >= 0"
    )
    d.add_argument("--seed", type=int, default=0, help="seed of the observation noise (an integer >= 0)")
    d.add_argument(
        "--out",
        default=DEMO_OUT,
        help="folder for follow.md, follow.json, the PNGs and follow.rrd (made if missing)",
    )
    d.add_argument("--rrd", default=None, help="rerun recording path (default: OUT/follow.rrd; '' for none)")
    d.add_argument("--no-png", action="store_true", help="do not draw the PNG top views")
    d.add_argument("--quick", action="store_true", help="only the main follow-ahead table")
    d.add_argument(
        "--real",
        action="store_true",
        help="people's own recorded paths at 1x (both LAFAN1 takes and the held-out permissive walk), "
        "a fast base, 0 / 1 / 3 cm noise: follow_real.md / .json",
    )
    d.set_defaults(func=cmd_demo)
    r = sub.add_parser(
        "ros",
        help="the ROS 1 node: ~skeleton in; ~path, ~skeletons, ~goal out (stpotr.ros.node); "
        "ROS arguments (remaps, _param:=value) pass through",
        formatter_class=_Help,
    )
    r.set_defaults(func=cmd_ros)
    r2 = sub.add_parser(
        "ros2", help="the ROS 2 node (stpotr.ros2.node); --ros-args pass through", formatter_class=_Help
    )
    r2.set_defaults(func=cmd_ros2)
    return ap


def _sources() -> list[str]:
    from .data.fetch import PACKAGES

    return list(PACKAGES)


def main(argv: Sequence[str] | None = None) -> int:
    ap = parser()
    args, rest = ap.parse_known_args(argv)
    if args.command in ("ros", "ros2"):
        args.ros_args = rest
    elif rest:
        print(f"stpotr {args.command}: error: unrecognized arguments: {' '.join(rest)}", file=sys.stderr)
        return 1
    try:
        return int(args.func(args))
    except (OSError, ValueError) as err:
        # What a user can fix (data not fetched, a bad weights file, an option out of range, a
        # folder that cannot be written) gets its message, not a traceback.
        print(f"stpotr {args.command}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"stpotr {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
