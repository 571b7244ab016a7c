"""The Rust forward pass against live PyTorch (eval mode), for every config and ablation flag."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import stpotr
from stpotr.train import export, frame
from stpotr.train.model import ABLATIONS, CONFIGS
from training.make_fixtures import FRAME_GAINS, FRAME_PRIORS, GAINS, SHIPPED
from training.reference import predict_world, random_history, random_model, random_stats

# The model frame's options: the canonical frame off; the hip's prior and the residual ramp; the
# same with calibrated per-frame gains, with their optional vertical row, and reading 10 frames
# with the hip's velocity over all of them (`hip_history`); the shipped combination.
FRAME_CASES: dict[str, dict[str, object]] = {
    "canonical_off": {"canonical_frame": False},
    "frame_priors": FRAME_PRIORS,
    "frame_gains": FRAME_GAINS,
    "vertical_gains": {
        **FRAME_GAINS,
        "gains": dataclasses.replace(GAINS, hip_vertical=tuple(1.2 - 0.05 * np.arange(20.0))),
    },
    "history_gains": {
        **FRAME_GAINS,
        "history": 10,
        "gains": dataclasses.replace(
            GAINS,
            hip_vertical=tuple(1.2 - 0.05 * np.arange(20.0)),
            hip_history=tuple(0.5 + 0.1 * np.arange(20.0)),
        ),
    },
    "shipped": SHIPPED,
}
CASES = [(c, a) for c in ("small", "paper") for a in ABLATIONS] + [("small", k) for k in FRAME_CASES]


@pytest.mark.parametrize(("config", "ablation"), CASES)
def test_rust_matches_pytorch(tmp_path: Path, config: str, ablation: str) -> None:
    changes = FRAME_CASES.get(ablation) or ABLATIONS[ablation]
    cfg = CONFIGS[config].replace(**changes)
    seed = len(ablation) + 7 * len(config)
    model, stats = random_model(cfg, seed), random_stats(seed)
    path = export.save(model, stats, tmp_path / "m.safetensors")
    history = random_history(4, seed, frame.frames_read(cfg))
    expected = predict_world(model, stats, history)
    got = stpotr.Predictor.load(path).predict(history).joints
    assert got.shape == expected.shape == (4, 20, 17, 3)
    err = np.abs(got - expected).max()
    assert err < 1e-4, f"max |rust - torch| = {err:.2e} m"
    # The model really does something: the prediction is not the last frame held still.
    assert np.abs(expected - history[:, -1:, :, :]).max() > 1e-2


@pytest.mark.parametrize("ablation", list(ABLATIONS))
def test_infer_is_the_last_decoder_layer(ablation: str) -> None:
    """`STPOTR.infer` (what the peer benchmark exports) is the full forward's last output."""
    import torch

    cfg = CONFIGS["small"].replace(**ABLATIONS[ablation])
    model = random_model(cfg, 3).eval()
    pose, traj = torch.randn(2, cfg.n_in, 48), torch.randn(2, cfg.n_in, 3)
    with torch.no_grad():
        full_pose, full_traj = model(pose, traj)
        pose_last, traj_last = model.infer(pose, traj)
    assert len(full_pose) == cfg.dec_layers > 1
    assert torch.equal(pose_last, full_pose[-1]) and torch.equal(traj_last, full_traj[-1])


def test_the_hip_prior_reads_only_the_networks_frames() -> None:
    """`prior_frames` is at most `n_in`: a prior over more frames than the network sees lost its
    selection round and is gone."""
    cfg = CONFIGS["small"].replace(**FRAME_PRIORS)
    with pytest.raises(ValueError, match=r"prior_frames must be in 2\.\.5"):
        cfg.replace(history=10, prior_frames=6)


def test_frames_before_the_networks_reach_only_the_history_term(tmp_path: Path) -> None:
    """A model reading 10 frames whose network sees 5: the first 5 frames move the prediction
    through the gains' `hip_history` row alone, in the Rust core as in the reference."""
    cfg = CONFIGS["small"].replace(**FRAME_CASES["history_gains"])
    model, stats = random_model(cfg, 11), random_stats(11)
    path = export.save(model, stats, tmp_path / "m.safetensors")
    predictor = stpotr.Predictor.load(path)
    assert predictor.history_frames == 10
    history = random_history(3, 11, 10)
    earlier = history.copy()
    earlier[:, :5, :, :2] -= 0.2  # the same last 5 frames, a faster walk before them
    base, moved = (predictor.predict(h).joints for h in (history, earlier))
    assert np.abs(moved - base).max() > 1e-2
    # Without the row (weight 0), the first 5 frames play no part at all.
    assert cfg.gains is not None
    zero = cfg.replace(gains=dataclasses.replace(cfg.gains, hip_history=(0.0,) * 20))
    off = type(model)(zero)
    off.load_state_dict(model.state_dict())
    p = stpotr.Predictor.load(export.save(off, stats, tmp_path / "off.safetensors"))
    assert np.array_equal(p.predict(history).joints, p.predict(earlier).joints)
    with pytest.raises(ValueError, match=r"\(B, 10, 17, 3\)"):
        predictor.predict(history[:, 5:])
