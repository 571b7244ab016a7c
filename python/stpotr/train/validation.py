"""The validation the checkpoints and recipes are chosen on: each group's windows beside the simple
baselines' errors there, the ratios to them (`group_ratios`) and the selection score (`combine`).

`python/stpotr/train/train.py` scores its checkpoints with `validate`; `python/stpotr/train/calibrate.py`,
`training/anchoring.py` and `training/selection.py` read the same groups and ratios.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from stpotr import metrics
from stpotr.skeleton import frame_ahead
from stpotr.train import dataset, frame

# A validation group with fewer windows is reported but not scored (too noisy to choose by).
MIN_SCORED_WINDOWS = 200
# `--score anchored` also weighs how the prediction starts: the hip and pose errors this many
# seconds ahead, each over the best simple baseline's there.
ANCHOR_S = (0.1, 0.5)
SCORES = ("fde", "anchored")


@dataclass
class ValGroup:
    """Validation windows of one group and the numbers of the baselines on them."""

    x: np.ndarray
    y: np.ndarray
    best_traj_fde: float  # the best of zero, constant and fitted velocity
    zero_pose_ade: float
    # At each ANCHOR_S: the best baseline's hip and pose (48-norm) error.
    best_traj_at: tuple[float, ...] = ()
    best_pose_at: tuple[float, ...] = ()


def load_groups(data: str, frames: int) -> dict[str, ValGroup]:
    """The validation groups of protocol `data`, its windows of `frames` observed frames (the
    frames the models scored read, the most of them where they differ)."""
    return val_groups(dataset.load(data, dataset.Options(history=frames)))


def anchor_frames(n_out: int) -> list[int]:
    return [k for k in map(frame_ahead, ANCHOR_S) if k < n_out]


def val_groups(data: dataset.Data) -> dict[str, ValGroup]:
    out = {}
    for name, (x, y) in data.val_groups().items():
        n = y.shape[1]
        base = [
            metrics.mean_per_frame(f(x, n), y)
            for f in (metrics.zero_velocity, metrics.constant_velocity, metrics.fitted_velocity)
        ]
        ks = anchor_frames(n)
        out[name] = ValGroup(
            x,
            y,
            min(float(b["trajectory"][-1]) for b in base),
            float(base[0]["pose"].mean()),
            tuple(min(float(b["trajectory"][k]) for b in base) for k in ks),
            tuple(min(float(b["pose"][k]) for b in base) for k in ks),
        )
    return out


def group_ratios(pred: np.ndarray, g: ValGroup) -> dict[str, float]:
    """One group's errors and ratios to the baselines (`validate`, `python/stpotr/train/calibrate.py`)."""
    pf = metrics.mean_per_frame(pred, g.y)
    traj, pose = pf["trajectory"], pf["pose"]
    ks = anchor_frames(g.y.shape[1])
    anchor = [traj[k] / b for k, b in zip(ks, g.best_traj_at, strict=True)]
    anchor += [pose[k] / b for k, b in zip(ks, g.best_pose_at, strict=True)]
    return {
        "trajectory_fde": float(traj[-1]),
        "pose_ade": float(pose.mean()),
        "trajectory_fde_ratio": float(traj[-1] / g.best_traj_fde),
        "pose_ade_ratio": float(pose.mean() / g.zero_pose_ade),
        # The mean over ANCHOR_S of the hip's and the pose's error over the best baseline's.
        "anchor_ratio": float(np.mean(anchor)) if anchor else float("nan"),
        "windows": len(g.x),
    }


def combine(parts: dict[str, dict[str, float]], score: str = "fde") -> float:
    """The selection score from the groups' ratios: per group the 2 s hip ratio and the pose ADE
    ratio (`fde`), plus the anchor ratio (`anchored`), averaged over the groups of at least
    MIN_SCORED_WINDOWS windows, or all if none is that big (below 1: better than the baselines)."""
    keys = ["trajectory_fde_ratio", "pose_ade_ratio"] + (["anchor_ratio"] if score == "anchored" else [])
    scored = [q for q in parts.values() if q["windows"] >= MIN_SCORED_WINDOWS] or list(parts.values())
    return float(np.mean([q[k] for q in scored for k in keys]))


@torch.no_grad()
def validate(
    model: nn.Module,
    stats: frame.Stats,
    groups: dict[str, ValGroup],
    device: str,
    score: str = "fde",
) -> tuple[float, dict[str, dict[str, float]]]:
    """The selection score (`combine`) and its parts (`group_ratios`), in the world frame."""
    model.eval()
    fc = frame.FrameConfig.of(model.cfg)
    parts: dict[str, dict[str, float]] = {}
    for name, g in groups.items():
        preds = []
        x = frame.observed(g.x, frame.frames_read(model.cfg))
        for i in range(0, len(x), 2048):
            prep, px, tx = frame.prepare(x[i : i + 2048], fc, stats, g.y.shape[1])
            f = lambda a: torch.from_numpy(a).float().to(device)  # noqa: E731
            pose_out, traj_out = model(f(px), f(tx))
            preds.append(
                frame.finish(
                    pose_out[-1].double().cpu().numpy(), traj_out[-1].double().cpu().numpy(), prep, stats
                )
            )
        parts[name] = group_ratios(np.concatenate(preds), g)
    model.train()
    return combine(parts, score), parts
