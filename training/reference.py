"""PyTorch eval-mode prediction in the world frame: the reference the Rust core is tested against."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch

from stpotr.train import export, frame, validation
from stpotr.train.model import STPOTR, Config


@torch.no_grad()
def predict_world(model: STPOTR, stats: frame.Stats, history: np.ndarray) -> np.ndarray:
    """World history (B, M >= n_in, 17, 3) -> predicted world joints (B, N, 17, 3), float64."""
    model.eval()
    history = frame.observed(np.asarray(history, dtype=np.float64), frame.frames_read(model.cfg))
    prep, pose, traj = frame.prepare(history, frame.FrameConfig.of(model.cfg), stats, model.cfg.n_out)
    pose_out, traj_out = model(torch.from_numpy(pose).float(), torch.from_numpy(traj).float())
    return frame.finish(pose_out[-1].double().numpy(), traj_out[-1].double().numpy(), prep, stats)


def predict_world_in_chunks(
    model: STPOTR, stats: frame.Stats, history: np.ndarray, chunk: int = 2048
) -> np.ndarray:
    """`predict_world` over `chunk` windows at a time: a validation group's thousands of windows
    at once would hold every layer's activations for all of them."""
    parts = [predict_world(model, stats, history[i : i + chunk]) for i in range(0, len(history), chunk)]
    return np.concatenate(parts)


def scored_validation_predictions(
    weights: str, data: str
) -> Iterator[tuple[str, validation.ValGroup, np.ndarray]]:
    """(name, group, the model's world prediction of its windows) for every validation group of
    protocol `data` with enough windows to be scored, the model read from `weights` now (one
    thread), the groups loaded and predicted as they are walked."""
    torch.set_num_threads(1)
    model, stats, _ = export.load(weights)

    def walk() -> Iterator[tuple[str, validation.ValGroup, np.ndarray]]:
        for name, g in validation.load_groups(data, frame.frames_read(model.cfg)).items():
            if len(g.x) >= validation.MIN_SCORED_WINDOWS:
                yield name, g, predict_world_in_chunks(model, stats, g.x)

    return walk()


def random_model(cfg: Config, seed: int) -> STPOTR:
    """A model whose every tensor (LayerNorm, BatchNorm statistics too) is random: for parity tests."""
    torch.manual_seed(seed)
    model = STPOTR(cfg)
    with torch.no_grad():
        for name, t in model.state_dict().items():
            if name.endswith("num_batches_tracked"):
                continue
            if name.endswith("running_var"):
                t.uniform_(0.5, 2.0)
            elif name.endswith("running_mean"):
                t.normal_(0.0, 0.2)
            elif t.dim() == 1:  # biases, LayerNorm / BatchNorm affine
                t.copy_(t + 0.1 * torch.randn_like(t))
    return model.eval()


def random_stats(seed: int) -> frame.Stats:
    """Random statistics."""
    rng = np.random.default_rng(seed)
    return frame.Stats(
        rng.normal(0, 0.2, 48), rng.uniform(0.05, 0.4, 48), rng.normal(0, 0.1, 3), rng.uniform(0.1, 0.6, 3)
    )


def random_history(batch: int, seed: int, frames: int = 5) -> np.ndarray:
    """Plausible-looking world histories: a skeleton-sized cloud walking in a random direction."""
    rng = np.random.default_rng(seed)
    base = rng.normal(0, 0.3, (batch, 1, 17, 3)) + np.array([0.0, 0.0, 1.0])
    base[:, :, 1] = base[:, :, 0] + np.array([0.0, -0.1, 0.0])  # right hip
    base[:, :, 4] = base[:, :, 0] + np.array([0.0, 0.1, 0.0])  # left hip
    angle = rng.uniform(-np.pi, np.pi, batch)
    c, s = np.cos(angle), np.sin(angle)
    rot = np.stack(
        [np.stack([c, -s, 0 * c], -1), np.stack([s, c, 0 * c], -1), np.tile([0.0, 0.0, 1.0], (batch, 1))], -2
    )
    pts = base @ rot.transpose(0, 2, 1)[:, None]
    vel = (rot @ np.array([1.0, 0.0, 0.0]))[:, None, None, :] * rng.uniform(0.0, 0.15, (batch, 1, 1, 1))
    steps = np.arange(frames)[None, :, None, None]
    hist = pts + steps * vel + rng.normal(0, 0.01, (batch, frames, 17, 3))
    return hist + rng.normal(0, 3.0, (batch, 1, 1, 3)) * np.array([1.0, 1.0, 0.0])
