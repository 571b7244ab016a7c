"""`stpotr finetune DIR --out mine.safetensors`: the bundled model fine-tuned on your recordings,
its per-frame gains refit, and a table on recordings it never saw saying whether it paid.

The recordings (`stpotr.data.read_folder`'s: BVH, C3D, npz) are split once, by name:
- with several usable recordings, the last of them by name (15 %, at least one) are held out
  whole: new takes, perhaps new people;
- with one, its last 15 % is held out: the same person's same take, which flatters the result
  (the table says so).
Training then runs the bundled recipe (`RECIPE`: `stpotr.train.train` from the bundled default,
then `stpotr.train.calibrate`'s gains) on the rest, choosing its checkpoint and its gains on the
last 15 % of each training recording. The held-out table compares the result with the bundled
default, constant velocity and the velocity blend (`stpotr eval --data`'s table); the file is
written whether or not it is better, and the verdict says which. Its metadata adds `finetune`:
the recipe, the data's fingerprint (file names and sizes, not the data) and the table.

The output is written whole or not at all: Ctrl-C leaves the file that was there, and the
checkpoints in the run folder, from which `--resume` continues.
"""

from __future__ import annotations

import hashlib
import json
import shlex
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from stpotr.data import folder as user
from stpotr.data import recording_windows
from stpotr.data.motion import Recording
from stpotr.train.dataset import VAL_FRACTION


@dataclass(frozen=True)
class Recipe:
    """The bundled default's fine-tuning recipe (docs/training.md), one place."""

    steps: int = 1500
    warmup: int = 100
    lr: float = 2e-4
    swap: float = 0.5
    turn: float = 0.5
    walks: float = 0.0  # minutes of synthetic walks: none, your recordings are the data
    eval_every: int = 250
    hip_history: int = 10  # the gains' fitted hip velocity reads this many frames
    vertical: bool = True  # the gains weigh the hip's last vertical velocity
    noise: float = 0.01  # m: the gains are fitted on observed frames with a tracker's noise (round Z)
    hip_line_weight: float = 10.0  # the hip line's coordinates in the pose loss, as the default's (round CC)


RECIPE = Recipe()
HELD_FRACTION = VAL_FRACTION  # of one recording, held out as validation holds its last part


def split(recs: list[Recording]) -> tuple[list[Recording], list[Recording], str]:
    """(training, held out, how): whole recordings held out where there are several, else the
    last `HELD_FRACTION` of the one."""
    if len(recs) >= 2:
        k = max(1, round(HELD_FRACTION * len(recs)))
        held = recs[-k:]
        names = ", ".join(r.name.removeprefix("user/") for r in held)
        return recs[:-k], held, f"held out whole: {names} ({k} of {len(recs)} recordings)"
    (rec,) = recs
    cut = int(round(len(rec.joints) * (1 - HELD_FRACTION)))
    first, last = replace(rec, joints=rec.joints[:cut]), replace(rec, joints=rec.joints[cut:])
    how = (
        f"one recording: its last {HELD_FRACTION:.0%} is held out, the same person's same take "
        "(more recordings give a fairer test)"
    )
    return [first], [last], how


def fingerprint(files: Sequence[Path]) -> dict[str, Any]:
    """What the data was, without the data: each file's name and size, and a hash of that list."""
    listed = [{"file": f.name, "bytes": f.stat().st_size} for f in files]
    text = json.dumps(listed, sort_keys=True).encode()
    return {"files": listed, "sha256": hashlib.sha256(text).hexdigest()}


def _write(recs: list[Recording], folder: Path) -> str:
    """The recordings as npz files for the training code; numbered, so that `walk.bvh` and
    `walk.c3d` stay two recordings."""
    folder.mkdir(parents=True)
    for i, rec in enumerate(recs):
        np.savez(folder / f"{i:04d}_{rec.name.removeprefix('user/')}.npz", joints=rec.joints, fps=rec.fps)
    return str(folder)


def finetune(
    data: str | Path,
    out: str | Path,
    *,
    recipe: Recipe = RECIPE,
    threads: int = 1,
    seed: int = 0,
    run_dir: str | Path | None = None,
    resume: bool = False,
    units: user.Units = "auto",
    up: user.Up = "auto",
    command: str | None = None,
) -> dict[str, Any]:
    """Fine-tune the bundled default on `data`, write `out`, and return the held-out table
    (`stpotr.scoring.evaluate_folder`'s result) with how the data was split. ValueError for a folder
    with nothing usable (each file's reason in one line)."""
    from stpotr.predictor import Predictor, default_predictor
    from stpotr.scoring import evaluate_folder
    from stpotr.train import calibrate, export, train

    out = Path(out)
    bundled = default_predictor()
    recs, files, refused = user.usable(data, bundled.history_frames, bundled.n_out, units, up)
    training, held, how = split(recs)
    if len(recording_windows(held, bundled.history_frames, bundled.n_out)[0]) == 0:
        span = (bundled.history_frames + bundled.n_out - 1) / 10
        raise ValueError(f"{data}: the held-out part is shorter than one {span:g} s window ({how})")
    run = Path(run_dir) if run_dir is not None else Path("runs") / f"finetune-{out.stem}"
    with tempfile.TemporaryDirectory(prefix="stpotr-finetune-") as tmp:
        train_dir, held_dir = _write(training, Path(tmp) / "train"), _write(held, Path(tmp) / "held")
        raw, calibrated = run / "raw.safetensors", run / "calibrated.safetensors"
        argv = [
            "--data", f"user:{train_dir}", "--init", "bundled", "--out", str(raw), "--run-dir", str(run),
            "--steps", str(recipe.steps), "--warmup", str(recipe.warmup), "--lr", str(recipe.lr),
            "--swap", str(recipe.swap), "--turn", str(recipe.turn), "--walks", str(recipe.walks),
            "--hip-line-weight", str(recipe.hip_line_weight),
            "--eval-every", str(recipe.eval_every), "--threads", str(threads), "--seed", str(seed),
            "--gains-refit-after",
        ]  # fmt: skip
        train.main([*argv, "--resume"] if resume else argv)
        if not raw.exists():
            raise RuntimeError(f"training stopped before its last step; continue with --resume ({run})")
        gains = ["--gains", "--hip-history", str(recipe.hip_history), *(["--vertical"] * recipe.vertical)]
        gains += ["--noise", str(recipe.noise)]
        calibrate.main([str(raw), *gains, "--data", f"user:{train_dir}", "--out", str(calibrated)])
        result = evaluate_folder(Predictor.load(calibrated), held_dir)
    held_files = [f.name for f in files[len(files) - len(held) :]] if len(recs) > 1 else [files[0].name]
    result.update(folder=f"{data}, held out", held_out=how, refused=refused, used=held_files)
    model, stats, meta = export.load(calibrated)
    info = json.loads(meta.get("training", "{}"))
    for part in ("calibration", "velocity_blend"):  # fitted on the training recordings' last 15 %
        info[part]["validation"] = f"user:{data} (training recordings)"
    info.update(
        command=command or f"stpotr finetune {shlex.quote(str(data))} --out {shlex.quote(str(out))}",
        data=f"user:{data}",
        finetune={
            "recipe": asdict(recipe),
            "data": fingerprint(files),
            "refused": refused,
            "held_out": how,
            "scores": result["methods"],
            "windows": result["windows"],
        },
    )
    export.save(model, stats, out, info)
    return result
