"""The learned baselines STPOTR must beat, trained by the same `stpotr.train.train` on the same data.

Both take and return what `STPOTR` does (normalised model-frame pose (B, M, 48) and trajectory
(B, M, 3) in, one-element lists of (B, N, 48) and (B, N, 3) out), so the loss, validation, export
and evaluation code is shared. They run in PyTorch only: the Rust core serves STPOTR.

- `MLP`: the flattened canonical-frame history -> every future frame at once, a residual on the
  last observed frame (simple MLPs are strong on short-horizon motion).
- `HipGRU`: the paper's Hip-Only GRU baseline: a transformer encoder over the hip history, then a
  GRU that rolls the hip forward one frame at a time. It predicts no pose: its pose output is the
  last observed pose held still (zero velocity).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from torch import Tensor, nn

from stpotr import metrics
from stpotr.train.frame import FrameConfig
from stpotr.train.model import JsonConfig, check_frame_fields, positional_encoding

Kind = Literal["mlp", "hip_gru"]


@dataclass(frozen=True)
class BaselineConfig(FrameConfig, JsonConfig):
    """A learned baseline's config; the model-frame fields are `FrameConfig`'s, as STPOTR's."""

    kind: Kind = "mlp"
    name: str = "mlp"
    n_in: int = 5
    n_out: int = 20
    n_joints: int = 17
    hidden: int = 1024  # MLP width
    layers: int = 3  # MLP hidden layers
    d_model: int = 64  # HipGRU encoder width
    heads: int = 4
    enc_layers: int = 2
    gru_hidden: int = 128
    dropout: float = 0.1

    def __post_init__(self) -> None:
        check_frame_fields(self)


BASELINES = {"mlp": BaselineConfig(), "hip_gru": BaselineConfig(kind="hip_gru", name="hip_gru")}


class MLP(nn.Module):
    cfg: BaselineConfig

    def __init__(self, cfg: BaselineConfig) -> None:
        super().__init__()
        self.cfg = cfg
        width = 3 * cfg.n_joints
        layers: list[nn.Module] = []
        d = cfg.n_in * width
        for _ in range(cfg.layers):
            layers += [nn.Linear(d, cfg.hidden), nn.GELU(), nn.Dropout(cfg.dropout)]
            d = cfg.hidden
        layers.append(nn.Linear(d, cfg.n_out * width))
        self.net = nn.Sequential(*layers)

    def forward(self, pose: Tensor, traj: Tensor) -> tuple[list[Tensor], list[Tensor]]:
        x = torch.cat([traj, pose], dim=-1)  # (B, M, 51)
        b = x.shape[0]
        y = self.net(x.reshape(b, -1)).reshape(b, self.cfg.n_out, -1) + x[:, -1:]
        return [y[..., 3:]], [y[..., :3]]


class HipGRU(nn.Module):
    cfg: BaselineConfig

    def __init__(self, cfg: BaselineConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.embed = nn.Linear(3, cfg.d_model)
        layer = nn.TransformerEncoderLayer(
            cfg.d_model, cfg.heads, 4 * cfg.d_model, cfg.dropout, batch_first=True, norm_first=True
        )
        self.encoder = nn.TransformerEncoder(layer, cfg.enc_layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(cfg.d_model)
        self.init = nn.Linear(cfg.d_model, cfg.gru_hidden)
        self.gru = nn.GRUCell(3, cfg.gru_hidden)
        self.head = nn.Linear(cfg.gru_hidden, 3)
        self.register_buffer("pe", positional_encoding(cfg.n_in, cfg.d_model, 10.0, 500.0), persistent=False)

    def forward(self, pose: Tensor, traj: Tensor) -> tuple[list[Tensor], list[Tensor]]:
        memory = self.norm(self.encoder(self.embed(traj) + self.pe))
        h = torch.tanh(self.init(memory[:, -1]))
        pos = traj[:, -1]
        out = []
        for _ in range(self.cfg.n_out):  # each step moves the hip on from the last prediction
            h = self.gru(pos, h)
            pos = pos + self.head(h)
            out.append(pos)
        held = pose[:, -1:].expand(-1, self.cfg.n_out, -1)
        return [held], [torch.stack(out, dim=1)]


Baseline = MLP | HipGRU


def build(cfg: BaselineConfig) -> Baseline:
    return MLP(cfg) if cfg.kind == "mlp" else HipGRU(cfg)


DECAYS = tuple(i / 20 for i in range(21))  # the grid the damped baseline's decays are fitted on
FIT_WINDOWS = 10000


def fit_damped(x: np.ndarray, y: np.ndarray, frames: int | None = None) -> dict[str, float | int]:
    """The damped-velocity baseline fitted on training windows: for the pose and for the hip, the
    decay (a grid of `DECAYS`) and, unless `frames` is given, the fit length (2..n_in frames) that
    minimise its pose ADE and hip ADE (`stpotr.metrics.damped_velocity`'s keywords)."""
    n = y.shape[1]
    if len(x) > FIT_WINDOWS:  # a fixed random subset: the grid search is many passes
        pick = np.sort(np.random.default_rng(0).choice(len(x), FIT_WINDOWS, replace=False))
        x, y = x[pick], y[pick]
    lengths = [frames] if frames else list(range(2, x.shape[1] + 1))
    # The same numbers as metrics.damped_velocity, computed once per fit length.
    rel_x, rel_y = x - x[:, :, :1], y - y[:, :, :1]
    pose_target = (rel_y - rel_x[:, -1:])[:, :, 1:].reshape(len(x), n, -1)  # (B, N, 48)
    hip_target = (y[:, :, 0] - x[:, -1:, 0])[..., :2]  # (B, N, 2)
    best_pose, best_traj = (np.inf, 0.0, 0), (np.inf, 0.0, 0)
    for f in lengths:
        pv = metrics.slope(rel_x, f)[:, 1:].reshape(len(x), 1, -1)
        hv = metrics.slope(x[:, :, :1], f)[:, 0, :2][:, None, :]
        for d in DECAYS:
            gain = np.cumsum(d ** np.arange(1, n + 1, dtype=np.float64))[None, :, None]
            pe = float(np.linalg.norm(pose_target - gain * pv, axis=-1).mean())
            # The hip's vertical offset is held (0) whatever the decay: only the plane counts here.
            te = float(np.linalg.norm(hip_target - gain * hv, axis=-1).mean())
            best_pose = min(best_pose, (pe, d, f))
            best_traj = min(best_traj, (te, d, f))
    return {
        "pose_decay": best_pose[1],
        "traj_decay": best_traj[1],
        "frames": best_pose[2],
        "traj_frames": best_traj[2],
    }
