"""Training: a short run on synthetic walkers exports a file the Rust core loads; resuming is exact."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from safetensors.numpy import load_file

import stpotr
from training import train
from training.model import ABLATIONS, CONFIGS
from training.train import lr_at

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


def run(tmp: Path, name: str, *extra: str) -> Path:
    """A 30-step synthetic run in `tmp/name`; `extra` flags go before `--set` (which takes the rest)."""
    out = tmp / f"{name}.safetensors"
    fixed = ["--synthetic", "--out", str(out), "--run-dir", str(tmp / name), "--steps", "30", "--batch", "16"]
    train.main([*fixed, "--warmup", "10", "--eval-every", "10", "--threads", "1", *extra, "--set", *TINY])
    return out


def test_short_run_learns_and_exports(tmp_path: Path) -> None:
    out = run(tmp_path, "a")
    predictor = stpotr.Predictor.load(out)
    meta = json.loads(predictor.metadata["training"])
    assert meta["data"] == "synthetic" and meta["steps"] == 30
    assert 0 < meta["best_step"] <= 30 and np.isfinite(meta["val_metric_m"])
    cfg = json.loads(predictor.metadata["config"])
    assert cfg["d_pose"] == 32 and cfg["dec_layers"] == 2


def test_resume_is_exact(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    straight = load_file(str(run(tmp_path, "straight")))
    out = run(tmp_path, "resumed", "--stop-after", "20")
    assert not out.exists()
    capsys.readouterr()
    run(tmp_path, "resumed", "--resume")
    assert "resumed at step 20" in capsys.readouterr().err  # it continued rather than restarted
    resumed = load_file(str(out))
    assert straight.keys() == resumed.keys()
    for k in straight:
        assert straight[k].tobytes() == resumed[k].tobytes(), k


def test_warmup_really_warms_up() -> None:
    lrs = [lr_at(s, 1e-3, 100, 1000) for s in range(1000)]
    assert lrs[0] == 1e-5 and abs(lrs[99] - 1e-3) < 1e-12
    assert all(a < b for a, b in zip(lrs[:99], lrs[1:100], strict=True))
    assert lrs[-1] < 0.1 * 1e-3


def test_config_round_trips_through_rust(random_small: Path) -> None:
    from training.model import SMALL

    predictor = stpotr.Predictor.load(random_small)
    assert json.loads(predictor.metadata["config"]) == dataclasses.asdict(SMALL)
    assert json.loads(predictor._model.config_json) == dataclasses.asdict(SMALL)
    for config in CONFIGS.values():
        for changes in ABLATIONS.values():
            cfg = config.replace(**changes)
            assert type(cfg).from_json(cfg.to_json()) == cfg
