"""STPOTR: a non-autoregressive transformer that predicts hip trajectory and body pose together.

One file, read top to bottom: config, building blocks, the two branches, the model.

Shapes: B batch, M = n_in observed frames (5), N = 20 predicted frames. The model works in the
*normalised model frame* (see `stpotr/frame` in Rust and `python/stpotr/train/frame.py`): pose is the 48
hip-relative joint coordinates, trajectory the 3 hip coordinates as an offset from the last
observed hip, both z-scored with training-split statistics.

Where the paper and its released code disagree we follow the paper:
- the decoder is fully pre-norm (LayerNorm before self-attention, cross-attention and
  the FFN, each with its residual), both stacks end in a LayerNorm, and attention is plain
  multi-head attention without an extra Linear in front of its projections;
- queries and the output residual use the last *observed* frame (index M-1), never a
  future one.

The tensor names of `state_dict()` are the names in the exported safetensors file and in
`src/model/`; change them in both places or not at all.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import Literal, Self

import torch
from torch import Tensor, nn

from stpotr.train.frame import FrameConfig, Gains

SharedAttention = Literal["pose_to_traj", "traj_to_pose", "none"]
Norm = Literal["pre", "post"]


# Config fields left out of a file's JSON at these values (the Rust core reads them as defaults).
OPTIONAL_FIELDS: dict[str, object] = {"gains": None, "history": None}


class JsonConfig:
    """JSON round trip and `replace` for the frozen config dataclasses (stored in weights files)."""

    def to_json(self) -> str:
        d = dataclasses.asdict(self)  # type: ignore[call-overload]
        # Files without these keep the schema they had before the fields existed (and so their
        # bits: the bundled default's training command still writes the committed file).
        for key, unset in OPTIONAL_FIELDS.items():
            if key in d and d[key] == unset:
                del d[key]
        gains = getattr(self, "gains", None)
        if gains is not None:
            d["gains"] = gains.as_dict()
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Self:
        return cls(**json.loads(text))

    def replace(self, **changes: object) -> Self:
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


# The most frames a prediction may read (the Rust core's `MAX_IN_FRAMES`).
MAX_HISTORY = 64


def check_frame_fields(cfg: object) -> None:
    """The model-frame fields shared by STPOTR's and the baselines' configs."""
    if not 0.0 <= cfg.traj_prior_decay <= 1.0:  # type: ignore[attr-defined]
        raise ValueError(f"traj_prior_decay must be in [0, 1], got {cfg.traj_prior_decay}")  # type: ignore[attr-defined]
    n_in = cfg.n_in  # type: ignore[attr-defined]
    # The hip's velocity (the prior's and the gains' `hip_prior` term) is fitted over the
    # network's frames.
    if not 2 <= cfg.prior_frames <= n_in:  # type: ignore[attr-defined]
        raise ValueError(f"prior_frames must be in 2..{n_in}, got {cfg.prior_frames}")  # type: ignore[attr-defined]
    if not 0 <= cfg.residual_ramp <= cfg.n_out:  # type: ignore[attr-defined]
        raise ValueError(f"residual_ramp must be in 0..n_out, got {cfg.residual_ramp}")  # type: ignore[attr-defined]
    history = cfg.history  # type: ignore[attr-defined]
    if history is not None and not n_in <= history <= MAX_HISTORY:
        raise ValueError(f"history must be in n_in..{MAX_HISTORY} ({n_in}..), got {history}")
    gains = Gains.coerce(cfg.gains)  # type: ignore[attr-defined]
    object.__setattr__(cfg, "gains", gains)  # JSON gives a dict; frozen configs hold a Gains
    if gains is not None and len(gains) != cfg.n_out:  # type: ignore[attr-defined]
        raise ValueError(f"gains need {cfg.n_out} frames, got {len(gains)}")  # type: ignore[attr-defined]


@dataclass(frozen=True)
class Config(FrameConfig, JsonConfig):
    """Everything that fixes the weights' shapes and the forward pass (serialised into the weights
    file); the model-frame fields and their defaults are `FrameConfig`'s (python/stpotr/train/frame.py)."""

    name: str = "small"
    n_in: int = 5  # observed frames (M)
    n_out: int = 20  # predicted frames (N)
    n_joints: int = 17  # hip + 16 pose joints
    d_pose: int = 128
    d_traj: int = 32
    ffn_pose: int = 256
    ffn_traj: int = 128
    gcn_pose: int = 64  # hidden width of the pose graph-conv embedding
    gcn_traj: int = 32
    heads_pose: int = 4
    heads_traj: int = 4
    enc_layers: int = 2
    dec_layers: int = 2
    dropout: float = 0.1
    shared_attention: SharedAttention = "pose_to_traj"
    end_attention: bool = True
    norm: Norm = "pre"
    pe_alpha: float = 10.0
    pe_beta: float = 500.0
    ln_eps: float = 1e-5
    bn_eps: float = 1e-5

    def __post_init__(self) -> None:
        if self.d_pose % self.heads_pose or self.d_traj % self.heads_traj:
            raise ValueError("model widths must be divisible by their head counts")
        if self.shared_attention not in ("pose_to_traj", "traj_to_pose", "none"):
            raise ValueError(f"unknown shared_attention {self.shared_attention!r}")
        if self.norm not in ("pre", "post"):
            raise ValueError(f"unknown norm {self.norm!r}")
        check_frame_fields(self)

    @property
    def n_pose(self) -> int:
        return self.n_joints - 1


# The paper's configuration and the shipped default.
PAPER = Config(
    name="paper",
    d_pose=512,
    d_traj=64,
    ffn_pose=2048,
    ffn_traj=2048,
    gcn_pose=512,
    gcn_traj=64,
    heads_pose=8,
    heads_traj=8,
    enc_layers=4,
    dec_layers=4,
)
SMALL = Config()
CONFIGS = {"paper": PAPER, "small": SMALL}

# The Table-2 ablations, as changes to a base config.
ABLATIONS: dict[str, dict[str, object]] = {
    "full": {},
    "no_shared_attention": {"shared_attention": "none"},
    "shared_attention_traj_to_pose": {"shared_attention": "traj_to_pose"},
    "no_end_attention": {"end_attention": False},
    "post_norm": {"norm": "post"},
}


def positional_encoding(length: int, dim: int, alpha: float, beta: float) -> Tensor:
    """Fixed sinusoids: angle = alpha * p / beta^(2 floor(i/2) / dim); sin on even, cos on odd channels."""
    p = torch.arange(length, dtype=torch.float64)[:, None]
    i = torch.arange(dim, dtype=torch.float64)[None, :]
    angle = alpha * p / beta ** (2 * torch.div(i, 2, rounding_mode="floor") / dim)
    pe = torch.where(i.long() % 2 == 0, torch.sin(angle), torch.cos(angle))
    return pe.float()


class GraphConv(nn.Module):
    """out = A (H W): a learned dense n x n adjacency (not the skeleton graph), no bias."""

    def __init__(self, n: int, d_in: int, d_out: int) -> None:
        super().__init__()
        self.adjacency = nn.Parameter(torch.eye(n) + 0.01 * torch.randn(n, n))
        self.weight = nn.Parameter(torch.randn(d_in, d_out) / math.sqrt(d_in))

    def forward(self, h: Tensor) -> Tensor:  # (..., n, d_in) -> (..., n, d_out)
        return self.adjacency @ (h @ self.weight)


class GraphBlock(nn.Module):
    """GraphConv, BatchNorm over (node, feature), tanh, dropout."""

    def __init__(self, n: int, d_in: int, d_out: int, cfg: Config) -> None:
        super().__init__()
        self.gc = GraphConv(n, d_in, d_out)
        self.bn = nn.BatchNorm1d(n * d_out, eps=cfg.bn_eps)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, h: Tensor) -> Tensor:
        y = self.gc(h)
        shape = y.shape
        y = self.bn(y.reshape(-1, shape[-2] * shape[-1])).reshape(shape)
        return self.drop(torch.tanh(y))


class Embedding(nn.Module):
    """phi: GC(3->H), a residual block of two GC(H->H), GC(H->D), flatten nodes, Linear(n D -> D)."""

    def __init__(self, n: int, hidden: int, d_model: int, cfg: Config) -> None:
        super().__init__()
        self.n = n
        self.inp = GraphBlock(n, 3, hidden, cfg)
        self.res1 = GraphBlock(n, hidden, hidden, cfg)
        self.res2 = GraphBlock(n, hidden, hidden, cfg)
        self.out = GraphConv(n, hidden, d_model)
        self.proj = nn.Linear(n * d_model, d_model)

    def forward(self, x: Tensor) -> Tensor:  # (B, T, n*3) -> (B, T, D)
        b, t, _ = x.shape
        h = self.inp(x.reshape(b * t, self.n, 3))
        h = h + self.res2(self.res1(h))
        h = self.out(h)
        return self.proj(h.reshape(b, t, -1))


class Attention(nn.Module):
    """Plain multi-head attention: q, k, v and output projections with bias."""

    def __init__(self, d_model: int, heads: int, dropout: float, d_kv: int | None = None) -> None:
        super().__init__()
        d_kv = d_model if d_kv is None else d_kv
        self.heads = heads
        self.q = nn.Linear(d_model, d_model)
        self.k = nn.Linear(d_kv, d_model)
        self.v = nn.Linear(d_kv, d_model)
        self.o = nn.Linear(d_model, d_model)
        self.drop = nn.Dropout(dropout)

    def forward(self, query: Tensor, kv: Tensor) -> Tensor:  # (B, Tq, D), (B, Tk, Dkv)
        b, tq, d = query.shape
        tk = kv.shape[1]
        h = self.heads
        q = self.q(query).reshape(b, tq, h, d // h).transpose(1, 2)
        k = self.k(kv).reshape(b, tk, h, d // h).transpose(1, 2)
        v = self.v(kv).reshape(b, tk, h, d // h).transpose(1, 2)
        w = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(d // h), dim=-1)
        y = (self.drop(w) @ v).transpose(1, 2).reshape(b, tq, d)
        return self.o(y)


class FeedForward(nn.Module):
    def __init__(self, d_model: int, d_ffn: int, dropout: float) -> None:
        super().__init__()
        self.up = nn.Linear(d_model, d_ffn)
        self.down = nn.Linear(d_ffn, d_model)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        return self.down(self.drop(torch.relu(self.up(x))))


class EncoderLayer(nn.Module):
    def __init__(self, d: int, ffn: int, heads: int, cfg: Config) -> None:
        super().__init__()
        self.pre = cfg.norm == "pre"
        self.self_attn = Attention(d, heads, cfg.dropout)
        self.ffn = FeedForward(d, ffn, cfg.dropout)
        self.norm1 = nn.LayerNorm(d, eps=cfg.ln_eps)
        self.norm2 = nn.LayerNorm(d, eps=cfg.ln_eps)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x: Tensor) -> Tensor:
        if self.pre:
            h = self.norm1(x)
            x = x + self.drop(self.self_attn(h, h))
            return x + self.drop(self.ffn(self.norm2(x)))
        x = self.norm1(x + self.drop(self.self_attn(x, x)))
        return self.norm2(x + self.drop(self.ffn(x)))


class DecoderLayer(nn.Module):
    def __init__(self, d: int, ffn: int, heads: int, cfg: Config) -> None:
        super().__init__()
        self.pre = cfg.norm == "pre"
        self.self_attn = Attention(d, heads, cfg.dropout)
        self.cross_attn = Attention(d, heads, cfg.dropout)
        self.ffn = FeedForward(d, ffn, cfg.dropout)
        self.norm1 = nn.LayerNorm(d, eps=cfg.ln_eps)
        self.norm2 = nn.LayerNorm(d, eps=cfg.ln_eps)
        self.norm3 = nn.LayerNorm(d, eps=cfg.ln_eps)
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x: Tensor, memory: Tensor) -> Tensor:
        if self.pre:
            h = self.norm1(x)
            x = x + self.drop(self.self_attn(h, h))
            x = x + self.drop(self.cross_attn(self.norm2(x), memory))
            return x + self.drop(self.ffn(self.norm3(x)))
        x = self.norm1(x + self.drop(self.self_attn(x, x)))
        x = self.norm2(x + self.drop(self.cross_attn(x, memory)))
        return self.norm3(x + self.drop(self.ffn(x)))


class Branch(nn.Module):
    """One transformer (pose or trajectory): embedding, encoder, decoder, End Attention, psi head."""

    pe_enc: Tensor
    pe_dec: Tensor

    def __init__(self, n: int, hidden: int, d: int, ffn: int, heads: int, out: int, cfg: Config) -> None:
        super().__init__()
        self.cfg = cfg
        self.embed = Embedding(n, hidden, d, cfg)
        self.encoder = nn.ModuleList(EncoderLayer(d, ffn, heads, cfg) for _ in range(cfg.enc_layers))
        self.decoder = nn.ModuleList(DecoderLayer(d, ffn, heads, cfg) for _ in range(cfg.dec_layers))
        # Pre-norm stacks end in a LayerNorm (the released code has none).
        self.enc_norm = nn.LayerNorm(d, eps=cfg.ln_eps) if cfg.norm == "pre" else None
        self.dec_norm = nn.LayerNorm(d, eps=cfg.ln_eps) if cfg.norm == "pre" else None
        if cfg.end_attention:
            self.end_norm = nn.LayerNorm(d, eps=cfg.ln_eps)
            self.end_attn = Attention(d, heads, cfg.dropout)
        self.head = nn.Linear(d, out)  # psi
        self.register_buffer(
            "pe_enc", positional_encoding(cfg.n_in, d, cfg.pe_alpha, cfg.pe_beta), persistent=False
        )
        self.register_buffer(
            "pe_dec", positional_encoding(cfg.n_out, d, cfg.pe_alpha, cfg.pe_beta), persistent=False
        )

    def encode(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """(B, M, n*3) -> (memory (B, M, D), query embedding of the last observed frame (B, D))."""
        e = self.embed(x)
        h = e + self.pe_enc
        for layer in self.encoder:
            h = layer(h)
        if self.enc_norm is not None:
            h = self.enc_norm(h)
        return h, e[:, -1]

    def decode(self, memory: Tensor, query: Tensor, last: Tensor, last_only: bool = False) -> list[Tensor]:
        """Every decoder layer's prediction (deep supervision); the last one is the output.
        `last_only` (inference): only the last layer's."""
        n_out = self.cfg.n_out
        h = query[:, None, :].expand(-1, n_out, -1) + self.pe_dec
        outputs = []
        for i, layer in enumerate(self.decoder):
            h = layer(h, memory)
            if last_only and i < len(self.decoder) - 1:
                continue
            y = self.dec_norm(h) if self.dec_norm is not None else h
            if self.cfg.end_attention:
                # Self-attention over [memory; decoder output] (M + N rows), keep the last N;
                # the residual keeps the decoder output as the base (our choice: the paper is silent).
                z = self.end_norm(torch.cat([memory, y], dim=1))
                y = y + self.end_attn(z, z)[:, -n_out:]
            outputs.append(self.head(y) + last[:, None, :])
        return outputs


class STPOTR(nn.Module):
    cfg: Config

    def __init__(self, cfg: Config) -> None:
        super().__init__()
        self.cfg = cfg
        self.pose = Branch(
            cfg.n_pose, cfg.gcn_pose, cfg.d_pose, cfg.ffn_pose, cfg.heads_pose, cfg.n_pose * 3, cfg
        )
        self.traj = Branch(1, cfg.gcn_traj, cfg.d_traj, cfg.ffn_traj, cfg.heads_traj, 3, cfg)
        if cfg.shared_attention == "pose_to_traj":
            # P' = Linear(D -> d)(pose memory); query = trajectory memory; result added to it.
            self.shared_proj = nn.Linear(cfg.d_pose, cfg.d_traj)
            self.shared_attn = Attention(cfg.d_traj, cfg.heads_traj, cfg.dropout)
        elif cfg.shared_attention == "traj_to_pose":
            self.shared_proj = nn.Linear(cfg.d_traj, cfg.d_pose)
            self.shared_attn = Attention(cfg.d_pose, cfg.heads_pose, cfg.dropout)

    def forward(
        self, pose: Tensor, traj: Tensor, last_only: bool = False
    ) -> tuple[list[Tensor], list[Tensor]]:
        """Normalised (B, M, 48), (B, M, 3) -> per decoder layer (B, N, 48), (B, N, 3) (only the
        last layer's with `last_only`)."""
        pose_mem, pose_q = self.pose.encode(pose)
        traj_mem, traj_q = self.traj.encode(traj)
        if self.cfg.shared_attention == "pose_to_traj":
            traj_mem = traj_mem + self.shared_attn(traj_mem, self.shared_proj(pose_mem))
        elif self.cfg.shared_attention == "traj_to_pose":
            t = self.shared_proj(traj_mem)
            pose_mem = pose_mem + self.shared_attn(pose_mem, t)
        pose_out = self.pose.decode(pose_mem, pose_q, pose[:, -1], last_only)
        traj_out = self.traj.decode(traj_mem, traj_q, traj[:, -1], last_only)
        return pose_out, traj_out

    def infer(self, pose: Tensor, traj: Tensor) -> tuple[Tensor, Tensor]:
        """The prediction (eval mode): the last decoder layer's (B, N, 48), (B, N, 3), the others
        not computed (what the Rust core and the peer engines run)."""
        pose_out, traj_out = self.forward(pose, traj, last_only=True)
        return pose_out[-1], traj_out[-1]


def export_state(model: nn.Module) -> dict[str, Tensor]:
    """The tensors that go into the weights file: parameters and BatchNorm running statistics."""
    return {
        k: v.detach().float().contiguous()
        for k, v in model.state_dict().items()
        if not k.endswith("num_batches_tracked")
    }
