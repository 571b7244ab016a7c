"""Training: a short run on synthetic walkers exports a file the Rust core loads; resuming is exact."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from safetensors.numpy import load_file

import stpotr
from stpotr.train import augmentation, dataset, export, frame, train, validation
from stpotr.train.model import ABLATIONS, CONFIGS
from stpotr.train.train import lr_at
from training import reference

TINY = [
    "d_pose=32",
    "d_traj=16",
    "ffn_pose=64",
    "ffn_traj=32",
    "gcn_pose=16",
    "gcn_traj=8",
    "heads_pose=2",
    "heads_traj=2",
    "enc_layers=1",
    "dec_layers=2",
]


def run(tmp: Path, name: str, *extra: str, fields: tuple[str, ...] = ()) -> Path:
    """A 30-step synthetic run in `tmp/name`; `extra` flags go before `--set` (TINY and `fields`)."""
    out = tmp / f"{name}.safetensors"
    fixed = ["--synthetic", "--out", str(out), "--run-dir", str(tmp / name), "--steps", "30", "--batch", "16"]
    train.main(
        [*fixed, "--warmup", "10", "--eval-every", "10", "--threads", "1", *extra, "--set", *TINY, *fields]
    )
    return out


def test_short_run_learns_and_exports(tmp_path: Path) -> None:
    out = run(tmp_path, "a")
    predictor = stpotr.Predictor.load(out)
    meta = json.loads(predictor.metadata["training"])
    assert meta["data"] == "synthetic" and meta["steps"] == 30
    assert 0 < meta["best_step"] <= 30 and np.isfinite(meta["val_score"])
    # It learns: the validation score at the end of training is below the one after 10 steps.
    scores = [h["val"] for h in meta["val_history"]]
    assert [h["step"] for h in meta["val_history"]] == [10, 20, 30]
    assert scores[-1] < scores[0], scores
    cfg = json.loads(predictor.metadata["config"])
    assert cfg["d_pose"] == 32 and cfg["dec_layers"] == 2
    # Options left unset are left out, so a recipe that predates them still writes the same bits.
    assert "hip_derivatives" not in cfg


def assert_resumes_exactly(
    tmp: Path, capsys: pytest.CaptureFixture[str], straight: dict[str, np.ndarray], *flags: str
) -> None:
    """The run with `flags`, stopped after 20 steps and resumed, writes `straight`'s bits."""
    name = "resumed_" + "_".join(f.strip("-") for f in flags)
    out = run(tmp, name, *flags, "--stop-after", "20")
    assert not out.exists()
    capsys.readouterr()
    run(tmp, name, *flags, "--resume")
    assert "resumed at step 20" in capsys.readouterr().err  # it continued rather than restarted
    resumed = load_file(str(out))
    assert straight.keys() == resumed.keys()
    for k in straight:
        assert straight[k].tobytes() == resumed[k].tobytes(), k


def assert_option_trains(
    tmp: Path, capsys: pytest.CaptureFixture[str], key: str, value: float, flag: str
) -> None:
    """`flag value` changes what is written (the same seed and batches as without it), is recorded
    in the training metadata as `key`, and a resumed run with it writes the same bits."""
    raw = load_file(str(run(tmp, "raw")))
    out = run(tmp, key, flag, str(value))
    flagged = load_file(str(out))
    assert json.loads(stpotr.Predictor.load(out).metadata["training"])[key] == value
    assert any(raw[k].tobytes() != flagged[k].tobytes() for k in raw)
    assert_resumes_exactly(tmp, capsys, flagged, flag, str(value))


def test_resume_is_exact(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert_resumes_exactly(tmp_path, capsys, load_file(str(run(tmp_path, "straight"))))


def test_ema_exports_the_average_and_resumes_exactly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # What is written is not the raw weights (the average is), and the average is checkpointed
    # with them, so a resumed run writes the same bits.
    assert_option_trains(tmp_path, capsys, "ema", 0.9, "--ema")
    with pytest.raises(SystemExit, match="--ema 1.0"):
        run(tmp_path, "bad", "--ema", "1.0")
    with pytest.raises(SystemExit, match="written without --ema"):  # no average to resume
        run(tmp_path, "raw", "--ema", "0.9", "--resume")


def test_warmup_really_warms_up() -> None:
    lrs = [lr_at(s, 1e-3, 100, 1000) for s in range(1000)]
    assert lrs[0] == 1e-5 and abs(lrs[99] - 1e-3) < 1e-12
    assert all(a < b for a, b in zip(lrs[:99], lrs[1:100], strict=True))
    assert lrs[-1] < 0.1 * 1e-3


def test_saving_a_model_twice_writes_the_same_bytes(tmp_path: Path) -> None:
    """The safetensors writer orders the metadata as a hash map iterates (from run to run
    differently); `export.save` sorts the header, so a rerun of a command writes the same file."""
    from stpotr.train import export
    from stpotr.train.model import SMALL
    from training.reference import random_model, random_stats

    model, stats = random_model(SMALL, 0), random_stats(0)
    info = {"command": "python -m training.train ...", "val_score": 0.9}
    files = [export.save(model, stats, tmp_path / f"{i}.safetensors", info) for i in range(4)]
    assert len({f.read_bytes() for f in files}) == 1
    data = files[0].read_bytes()
    n = int.from_bytes(data[:8], "little")
    header = json.loads(data[8 : 8 + n])
    assert list(header["__metadata__"]) == sorted(header["__metadata__"]) and (8 + n) % 8 == 0
    assert stpotr.Predictor.load(files[0]).metadata["training"] == json.dumps(info, sort_keys=True)


def test_config_round_trips_through_rust(random_small: Path) -> None:
    from stpotr.train.model import SMALL

    predictor = stpotr.Predictor.load(random_small)
    from stpotr.train.model import OPTIONAL_FIELDS

    # Uncalibrated: every field but `gains` and an unset `history`, which such files leave out.
    fields = {k: v for k, v in dataclasses.asdict(SMALL).items() if k not in OPTIONAL_FIELDS}
    assert json.loads(predictor.metadata["config"]) == fields
    assert json.loads(predictor._model.config_json) == fields
    for config in CONFIGS.values():
        for changes in ABLATIONS.values():
            cfg = config.replace(**changes)
            assert type(cfg).from_json(cfg.to_json()) == cfg
    # Calibrated: the gains survive both round trips.
    from training.make_fixtures import GAINS

    cfg = SMALL.replace(prior_frames=5, gains=GAINS)
    assert type(cfg).from_json(cfg.to_json()) == cfg
    fixture = Path(__file__).parent / "fixtures" / "frame_gains.safetensors"
    rust = json.loads(stpotr.Predictor.load(fixture)._model.config_json)["gains"]
    assert rust == GAINS.as_dict()


def test_baselines_train_export_and_stay_out_of_the_rust_core(tmp_path: Path) -> None:
    from stpotr.train import export
    from training import reference

    history = reference.random_history(4, 1)
    for kind in ("mlp", "hip_gru"):
        out = tmp_path / f"{kind}.safetensors"
        fixed = ["--synthetic", "--steps", "20", "--batch", "16", "--warmup", "5", "--eval-every", "10"]
        train.main(
            [*fixed, "--threads", "1", "--model", kind, "--out", str(out), "--run-dir", str(tmp_path / kind)]
        )
        model, stats, meta = export.load(out)
        assert meta["format"] == "stpotr-baseline" and json.loads(meta["config"])["kind"] == kind
        pred = reference.predict_world(model, stats, history)
        assert pred.shape == (4, 20, 17, 3) and np.isfinite(pred).all()
        if kind == "hip_gru":  # predicts the hip only: the pose is the last observed one, held
            rel = pred[:, :, 1:] - pred[:, :, :1]
            last = history[:, -1:, 1:] - history[:, -1:, :1]
            np.testing.assert_allclose(rel, np.broadcast_to(last, rel.shape), atol=1e-5)
        with pytest.raises(stpotr.WeightsError, match="stpotr-baseline"):
            stpotr.Predictor.load(out)


def test_augmentation_noises_the_past_only_and_rescales_past_and_future_alike() -> None:
    from stpotr.data import PARENTS
    from training.reference import random_history

    x = random_history(8, 2)
    y = random_history(8, 3)[:, :4]
    bones = lambda a: np.linalg.norm(a[..., 1:, :] - a[..., list(PARENTS[1:]), :], axis=-1)  # noqa: E731
    xs, ys = augmentation.augment(x, y, np.random.default_rng(0), noise=0.0, bone_scale=0.15)
    rx, ry = bones(xs) / bones(x), bones(ys) / bones(y)
    np.testing.assert_allclose(rx[:, :1], ry[:, :1])  # one person per window
    assert np.ptp(rx[:, 0], axis=0).max() > 0.01  # not all bones alike: parts scale on their own
    assert rx.min() >= 0.85**2 - 1e-9 and rx.max() <= 1.15**2 + 1e-9
    np.testing.assert_array_equal(xs[:, :, 0], x[:, :, 0])  # the hip stays
    xn, yn = augmentation.augment(x, y, np.random.default_rng(0), noise=0.02, bone_scale=0.0)
    np.testing.assert_array_equal(yn, y)
    assert 0.015 < np.std(xn - x) < 0.025


def test_ddp_with_two_processes_matches_one(tmp_path: Path) -> None:
    """torchrun, 2 CPU processes on gloo: each takes half of every batch; DDP averages the gradients.
    Without dropout or BatchNorm (the MLP baseline) that is the single-process run, to rounding."""
    import os
    import subprocess
    import sys

    args = [
        "--model",
        "mlp",
        "--synthetic",
        "--steps",
        "20",
        "--batch",
        "16",
        "--warmup",
        "5",
        "--eval-every",
        "10",
    ]
    args += ["--threads", "1", "--set", "dropout=0.0", "hidden=64", "layers=2"]
    one, two = tmp_path / "one.safetensors", tmp_path / "two.safetensors"
    train.main([*args[:-4], "--out", str(one), "--run-dir", str(tmp_path / "r1"), *args[-4:]])
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2"]
    cmd += [
        "-m",
        "stpotr.train.train",
        *args[:-4],
        "--out",
        str(two),
        "--run-dir",
        str(tmp_path / "r2"),
        *args[-4:],
    ]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "processes 2" in done.stderr
    a, b = load_file(str(one)), load_file(str(two))
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(a[k], b[k], atol=1e-6, err_msg=k)
    from safetensors import safe_open

    with safe_open(str(two), framework="np") as f:
        assert json.loads(f.metadata()["training"])["processes"] == 2


def test_fine_tuning_on_the_users_folder_keeps_the_units_and_learns(tmp_path: Path) -> None:
    """`--data user:PATH --init WEIGHTS`: the user's recordings, the weights' config and stats."""
    from stpotr.train.dataset import synthetic_walk

    base = run(tmp_path, "base")
    folder = tmp_path / "mine"
    folder.mkdir()
    for i in range(2):
        walk = synthetic_walk(np.random.default_rng(10 + i), 20.0)
        np.savez(folder / f"walk{i}.npz", joints=walk, fps=30.0)
    out = tmp_path / "tuned.safetensors"
    train.main(
        ["--data", f"user:{folder}", "--init", str(base), "--out", str(out), "--run-dir", str(tmp_path / "t")]
        + ["--steps", "20", "--batch", "16", "--warmup", "5", "--eval-every", "10", "--threads", "1"]
    )
    before, after = stpotr.Predictor.load(base), stpotr.Predictor.load(out)
    assert after.metadata["stats"] == before.metadata["stats"]
    assert json.loads(after.metadata["config"]) == json.loads(before.metadata["config"])
    meta = json.loads(after.metadata["training"])
    assert meta["train_recordings"] == ["user/walk0", "user/walk1"] and meta["init"] == str(base)
    scores = [h["val"] for h in meta["val_history"]]
    assert scores[-1] < scores[0], scores


def test_anchored_score_weighs_the_start_and_only_it() -> None:
    # A walker at 1 m/s: constant velocity is exact. A prediction that is exact at 2 s but starts
    # 5 cm off keeps the fde score and raises the anchored one.
    rng = np.random.default_rng(0)
    pose = rng.normal(scale=0.3, size=(1, 1, 17, 3))
    t = np.arange(25, dtype=np.float64) / stpotr.skeleton.RATE
    walk = pose + np.stack([t, 0 * t, 0 * t], -1)[None, :, None, :]
    x, y = np.repeat(walk[:, :5], 300, 0), np.repeat(walk[:, 5:], 300, 0)
    g = validation.ValGroup(x, y, 1.0, 1.0, (0.1, 0.1), (0.1, 0.1))
    late = y.copy()
    late[:, :5, :, 0] += 0.05 * np.linspace(1, 0, 5)[:, None]  # the body off at the start, on by 0.5 s
    exact = {"g": validation.group_ratios(y, g)}
    off = {"g": validation.group_ratios(late, g)}
    assert validation.combine(off, "fde") == pytest.approx(validation.combine(exact, "fde"), abs=1e-12)
    assert validation.combine(off, "anchored") > validation.combine(exact, "anchored")
    assert off["g"]["anchor_ratio"] == pytest.approx(np.mean([0.05 / 0.1, 0.0, 0.0, 0.0]))


def test_the_loss_is_zero_at_the_targets_and_squares_each_part() -> None:
    """Doubling an error of the pose or of the trajectory quadruples the loss, averaged over the
    decoder layers (deep supervision)."""
    import torch

    rng = np.random.default_rng(0)
    t = lambda *s: torch.from_numpy(rng.normal(0, 1, s)).float()  # noqa: E731
    b = train.Batch(t(4, 5, 48), t(4, 5, 3), t(4, 20, 48), t(4, 20, 3))
    dp, dt = t(4, 20, 48), t(4, 20, 3)

    def loss(fp: float, ft: float) -> float:
        outs = ([b.pose_y + fp * dp] * 2, [b.traj_y + ft * dt] * 2)
        return float(train.loss_fn(lambda *_: outs, b))  # type: ignore[arg-type]

    assert loss(0, 0) == 0.0
    assert loss(2, 0) == pytest.approx(4 * loss(1, 0), rel=1e-5)
    assert loss(0, 2) == pytest.approx(4 * loss(0, 1), rel=1e-5)
    assert loss(1, 1) == pytest.approx(loss(1, 0) + loss(0, 1), rel=1e-5)


def test_the_hip_line_weight_moves_the_pose_loss_onto_the_hips() -> None:
    """`--hip-line-weight W`: 1 is the plain loss to the bit; with W > 1 an error of the hip line's
    coordinates costs more and one elsewhere less (the weights keep a mean of 1)."""
    import torch

    rng = np.random.default_rng(1)
    t = lambda *s: torch.from_numpy(rng.normal(0, 1, s)).float()  # noqa: E731
    b = train.Batch(t(4, 5, 48), t(4, 5, 3), t(4, 20, 48), t(4, 20, 3))
    on_hips = torch.zeros(4, 20, 48)
    on_hips[..., list(train.HIP_LINE)] = 1.0
    elsewhere = 1.0 - on_hips

    def loss(err: torch.Tensor, weight: float) -> float:
        outs = ([b.pose_y + err] * 2, [b.traj_y] * 2)
        return float(train.loss_fn(lambda *_: outs, b, weight))  # type: ignore[arg-type]

    err = t(4, 20, 48)
    assert loss(err, 1.0) == float(train.loss_fn(lambda *_: ([b.pose_y + err] * 2, [b.traj_y] * 2), b))  # type: ignore[arg-type]
    assert loss(on_hips, 10.0) > 5 * loss(on_hips, 1.0)
    assert loss(elsewhere, 10.0) < loss(elsewhere, 1.0)


def test_a_longer_history_trains_on_its_own_windows_and_runs_in_the_rust_core(tmp_path: Path) -> None:
    """`--set n_in=10`: the windows hold 10 observed frames, the exported model reads 10 in the
    Rust core (and refuses 5), and its predictions are the PyTorch reference's."""
    assert dataset.synthetic(0, 10).train_x.shape[1:] == (10, 17, 3)
    out = run(tmp_path, "history10", fields=("n_in=10",))
    predictor = stpotr.Predictor.load(out)
    assert predictor.history_frames == 10
    x = dataset.synthetic(1, 10).val_x[:4]
    model, stats, _ = export.load(out)
    ref = reference.predict_world(model, stats, x)
    assert np.abs(predictor.predict(x).joints - ref).max() < 1e-3
    with pytest.raises(ValueError, match="10"):
        predictor.predict(x[:, 5:])


def test_a_model_sees_the_last_n_in_frames_of_a_longer_window(random_small: Path) -> None:
    """Models of different n_in are scored on the same windows: each reads its own last n_in
    (`frame.observed`), so a 5-frame model predicts the same from 10 frames as from their last 5."""
    model, stats, _ = export.load(random_small)
    x = dataset.synthetic(2, 10).val_x[:6]
    whole, last = (reference.predict_world(model, stats, h) for h in (x, x[:, 5:]))
    assert np.array_equal(whole, last)
    with pytest.raises(ValueError, match="4 frames, the model needs 5"):
        frame.observed(x[:, :4], 5)
