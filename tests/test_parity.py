"""The Rust forward pass against live PyTorch (eval mode), for every config and ablation flag."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import stpotr
from training import export
from training.model import ABLATIONS, CONFIGS
from training.reference import predict_world, random_history, random_model, random_stats

CASES = [(c, a) for c in ("small", "paper") for a in ABLATIONS] + [("small", "canonical_off")]


@pytest.mark.parametrize(("config", "ablation"), CASES)
def test_rust_matches_pytorch(tmp_path: Path, config: str, ablation: str) -> None:
    changes = {"canonical_frame": False} if ablation == "canonical_off" else ABLATIONS[ablation]
    cfg = CONFIGS[config].replace(**changes)
    seed = len(ablation) + 7 * len(config)
    model, stats = random_model(cfg, seed), random_stats(seed)
    path = export.save(model, stats, tmp_path / "m.safetensors")
    history = random_history(4, seed)
    expected = predict_world(model, stats, history)
    got = stpotr.Predictor.load(path).predict(history).joints
    assert got.shape == expected.shape == (4, 20, 17, 3)
    err = np.abs(got - expected).max()
    assert err < 1e-4, f"max |rust - torch| = {err:.2e} m"
    # The model really does something: the prediction is not the last frame held still.
    assert np.abs(expected - history[:, -1:, :, :]).max() > 1e-2
