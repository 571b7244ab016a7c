"""Train STPOTR (or a baseline) and export the best checkpoint (chosen on validation) to safetensors.

    python -m training.train --config small --out python/stpotr/weights/small.safetensors
    python -m training.train --model mlp --data lafan1_in_domain --out runs/lafan1/mlp.safetensors
    torchrun --nproc_per_node 2 -m training.train ...   # DDP, unchanged otherwise

AdamW, a linear warm-up stepped every optimisation step (the released code stepped it once per
50 epochs: SPEC defect 3), cosine decay, gradient-norm clipping, deep supervision (the loss is
the mean over every decoder layer's output), seeded, resumable from `<run>/last.pt`.
Augmentation: mirroring and `--speeds` (in the dataset), `--noise` (Gaussian noise on the observed
frames only, the paper's model of a robot's pose estimator) and `--bone-scale` (random body
proportions per window, for past and future alike).
Under torchrun every process draws the same global batch of step s and takes its share of it;
DDP averages the gradients, so the run matches a single process up to BatchNorm statistics.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import distributed as dist
from torch import nn
from tqdm import tqdm

from stpotr.data import BONE_GROUPS, scale_bones
from training import baselines, dataset, export, frame
from training.model import ABLATIONS, CONFIGS, STPOTR
from training.model import Config as STPOTRConfig


@dataclass
class Batch:
    pose: torch.Tensor  # (B, M, 48) normalised
    traj: torch.Tensor  # (B, M, 3)
    pose_y: torch.Tensor  # (B, N, 48)
    traj_y: torch.Tensor  # (B, N, 3)


def to_model_frame(
    x: np.ndarray, y: np.ndarray, stats: frame.Stats, canonical: bool, device: str = "cpu"
) -> Batch:
    """World windows -> normalised model-frame tensors, with the transform taken from the history only."""
    origin, cs = frame.transform(x, canonical)
    px, tx = frame.normalise(*frame.to_model(x, origin, cs), stats)
    py, ty = frame.normalise(*frame.to_model(y, origin, cs), stats)
    f = lambda a: torch.from_numpy(a).float().to(device)  # noqa: E731
    return Batch(f(px), f(tx), f(py), f(ty))


def augment(
    x: np.ndarray, y: np.ndarray, rng: np.random.Generator, noise: float, bone_scale: float, turn: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Random body proportions (one draw per window, past and future alike: the same person),
    the body turned away from its path (`turn`: the fraction of windows), and pose-estimator noise
    on the observed frames only (the future is the truth the robot wants)."""
    if turn > 0:
        # People side-step, back up and walk crabwise; most of our recordings walk where they face.
        # Turning every frame's body about its own hip by one random yaw keeps the hip path and the
        # pose in the body's frame, and only changes which way the body faces along the path.
        joints = np.concatenate([x, y], axis=1)
        yaw = np.where(rng.random(len(x)) < turn, rng.uniform(-np.pi, np.pi, len(x)), 0.0)
        c, s = np.cos(yaw)[:, None, None], np.sin(yaw)[:, None, None]
        rel = joints - joints[:, :, :1]
        turned = np.stack(
            [c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1], rel[..., 2]], -1
        )
        joints = turned + joints[:, :, :1]
        x, y = joints[:, : x.shape[1]], joints[:, x.shape[1] :]
    if bone_scale > 0:
        b = len(x)
        scale = rng.uniform(1 - bone_scale, 1 + bone_scale, (b, 1, 1)) * np.ones((1, 1, 17))
        for group in ("legs", "torso"):  # and non-uniformly: long legs, short torso, ...
            scale[..., list(BONE_GROUPS[group])] *= rng.uniform(1 - bone_scale, 1 + bone_scale, (b, 1, 1))
        x, y = scale_bones(x, scale), scale_bones(y, scale)
    if noise > 0:
        x = x + rng.normal(0.0, noise, x.shape)
    return x, y


def error_m(
    pose: torch.Tensor, traj: torch.Tensor, b: Batch, scale: tuple[torch.Tensor, ...]
) -> torch.Tensor:
    """The metric in metres: mean per-frame error norm of the pose (48 values) plus that of the
    trajectory; `scale` is (pose std, trajectory std) on the batch's device."""
    ps, ts = scale
    return ((pose - b.pose_y) * ps).norm(dim=-1).mean() + ((traj - b.traj_y) * ts).norm(dim=-1).mean()


def loss_fn(
    model: nn.Module, b: Batch, kind: str = "mse", scale: tuple[torch.Tensor, ...] = ()
) -> torch.Tensor:
    """`mse`: mean squared error of the normalised coordinates. `norm`: the metric itself
    (`error_m`), which aims at the median rather than the mean of the futures."""
    pose_out, traj_out = model(b.pose, b.traj)
    if kind == "norm":
        layers = [error_m(p, t, b, scale) for p, t in zip(pose_out, traj_out, strict=True)]
    else:
        layers = [
            torch.mean((p - b.pose_y) ** 2) + torch.mean((t - b.traj_y) ** 2)
            for p, t in zip(pose_out, traj_out, strict=True)
        ]
    return torch.stack(layers).mean()


@torch.no_grad()
def validate(model: nn.Module, b: Batch, scale: tuple[torch.Tensor, ...]) -> float:
    """Pose ADE (48-norm) + trajectory ADE in metres on the validation split (model frame)."""
    model.eval()
    pose_out, traj_out = model(b.pose, b.traj)
    model.train()
    return float(error_m(pose_out[-1], traj_out[-1], b, scale))


def lr_at(step: int, base: float, warmup: int, total: int) -> float:
    if step < warmup:
        return base * (step + 1) / warmup
    progress = (step - warmup) / max(1, total - warmup)
    return base * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * progress)))


def model_config(args: argparse.Namespace) -> STPOTRConfig | baselines.BaselineConfig:
    """The config named by --model / --config / --ablation, with the --set overrides."""
    cfg: STPOTRConfig | baselines.BaselineConfig
    if args.model == "stpotr":
        cfg = CONFIGS[args.config].replace(**ABLATIONS[args.ablation])
        name = cfg.name if args.ablation == "full" else f"{cfg.name}-{args.ablation}"
    else:
        cfg = baselines.BASELINES[args.model]
        name = cfg.name
    overrides: dict[str, object] = {}
    for item in args.set:
        key, _, value = item.partition("=")
        if not hasattr(cfg, key):
            raise SystemExit(f"--set {item}: {type(cfg).__name__} has no field {key!r}")
        current = getattr(cfg, key)
        overrides[key] = type(current)(value) if not isinstance(current, bool) else value == "true"
    return cfg.replace(**overrides, name=name)


def check_replicas(model: nn.Module, world: int) -> None:
    """DDP keeps every process's parameters identical; fail loudly if they are not."""
    digest = torch.stack([p.detach().double().sum() for p in model.parameters()]).sum().reshape(1)
    gathered = [torch.zeros_like(digest) for _ in range(world)]
    dist.all_gather(gathered, digest)
    if any(g.item() != digest.item() for g in gathered):
        raise RuntimeError(f"DDP replicas diverged: parameter sums {[g.item() for g in gathered]}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="stpotr", choices=["stpotr", *sorted(baselines.BASELINES)])
    ap.add_argument("--config", default="small", choices=sorted(CONFIGS), help="STPOTR size")
    ap.add_argument("--ablation", default="full", choices=sorted(ABLATIONS))
    ap.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="override config fields")
    ap.add_argument("--out", type=Path, required=True, help="the exported .safetensors file")
    ap.add_argument("--run-dir", type=Path, default=None, help="checkpoints (default runs/<out stem>)")
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=5e-4)
    ap.add_argument("--weight-decay", type=float, default=1e-4)
    ap.add_argument("--warmup", type=int, default=500)
    ap.add_argument("--clip", type=float, default=1.0)
    ap.add_argument("--eval-every", type=int, default=250)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--data", default="permissive", choices=sorted(dataset.DATASETS), help="the protocol")
    ap.add_argument("--h36m", default=None, help="data_3d_h36m.npz for --data h36m (or $STPOTR_H36M)")
    ap.add_argument(
        "--speeds", default="1.0", help="comma-separated playback speeds of the training part (augmentation)"
    )
    ap.add_argument("--noise", type=float, default=0.0, help="Gaussian noise on the observed frames, m")
    ap.add_argument(
        "--bone-scale",
        type=float,
        default=0.0,
        help="bone lengths times U(1-s, 1+s), whole body and per part",
    )
    ap.add_argument(
        "--turn", type=float, default=0.0, help="fraction of windows with the body turned off its path"
    )
    ap.add_argument(
        "--weight",
        nargs="*",
        default=[],
        metavar="PREFIX=W",
        help="sample windows of recordings named PREFIX... W times as often (data balance)",
    )
    ap.add_argument(
        "--val-on", default=None, metavar="PREFIX", help="choose the checkpoint on these recordings"
    )
    ap.add_argument("--loss", default="mse", choices=["mse", "norm"], help="see loss_fn")
    ap.add_argument("--synthetic", action="store_true", help="train on synthetic walkers (tests only)")
    ap.add_argument("--resume", action="store_true", help="continue from <run-dir>/last.pt")
    ap.add_argument("--stop-after", type=int, default=None, help="checkpoint and stop after N steps (tests)")
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = 0
    if world > 1:  # launched by torchrun
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
        rank = dist.get_rank()
        if torch.cuda.is_available():
            torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
        if args.batch % world:
            raise SystemExit(f"--batch {args.batch} must be divisible by the {world} processes")
    lead = rank == 0
    torch.manual_seed(args.seed)
    cfg = model_config(args)

    speeds = tuple(float(v) for v in args.speeds.split(","))
    data = dataset.synthetic(args.seed) if args.synthetic else dataset.load(args.data, speeds, args.h36m)
    if args.val_on:
        data = data.only_validating_on(args.val_on)
    if len(data.val_x) == 0:
        raise SystemExit(f"no validation windows: {data.val_names} are too short to hold one out")
    stats = frame.compute_stats(data.train_x, data.train_y, cfg.canonical_frame)
    device = f"cuda:{torch.cuda.current_device()}" if torch.cuda.is_available() else "cpu"
    val = to_model_frame(data.val_x, data.val_y, stats, cfg.canonical_frame, device)
    if lead:
        print(
            f"train windows {len(data.train_x)}, val windows {len(data.val_x)}; "
            f"train {data.train_names}; val {data.val_names}; processes {world}",
            file=sys.stderr,
        )

    model = (STPOTR(cfg) if isinstance(cfg, STPOTRConfig) else baselines.build(cfg)).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    run_dir = args.run_dir or Path("runs") / args.out.stem
    run_dir.mkdir(parents=True, exist_ok=True)
    step, best, best_step = 0, float("inf"), -1
    if args.resume and (run_dir / "last.pt").exists():
        ck = torch.load(run_dir / "last.pt", weights_only=False, map_location=device)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        step, best, best_step = ck["step"], ck["best"], ck["best_step"]
        if lead:
            print(f"resumed at step {step}", file=sys.stderr)
    trained = (
        nn.parallel.DistributedDataParallel(model) if world > 1 else model
    )  # device_ids: the current one

    n = len(data.train_x)
    scale = tuple(torch.from_numpy(v).float().to(device) for v in (stats.pose_std, stats.traj_std))
    weights = {k: float(v) for k, _, v in (w.partition("=") for w in args.weight)}
    cdf = None if (p := data.sampling_weights(weights)) is None else np.cumsum(p)
    model.train()
    bar = tqdm(
        total=args.steps,
        initial=step,
        desc=f"train {cfg.name}",
        unit="step",
        file=sys.stderr,
        disable=not lead,
    )
    t0 = time.time()
    stop_at = args.steps if args.stop_after is None else min(args.steps, step + args.stop_after)
    while step < stop_at:
        # The batch (and dropout) of step s depend on (seed, s, rank) alone: a resumed run sees the
        # same data; every process draws the same global batch and takes its own share.
        rng = np.random.default_rng([args.seed, step])
        torch.manual_seed(int(rng.integers(2**62)) + rank)
        idx = (
            rng.integers(0, n, args.batch)
            if cdf is None
            else np.searchsorted(cdf, rng.random(args.batch) * cdf[-1])
        )
        idx = np.minimum(idx, n - 1)
        x, y = augment(data.train_x[idx], data.train_y[idx], rng, args.noise, args.bone_scale, args.turn)
        b = to_model_frame(x[rank::world], y[rank::world], stats, cfg.canonical_frame, device)
        for g in opt.param_groups:
            g["lr"] = lr_at(step, args.lr, args.warmup, args.steps)
        loss = loss_fn(trained, b, args.loss, scale)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), args.clip)
        opt.step()
        step += 1
        bar.update(1)
        if lead and (step % args.eval_every == 0 or step == stop_at):
            v = validate(model, val, scale)
            if v < best:
                best, best_step = v, step
                torch.save(model.state_dict(), run_dir / "best.pt")
            torch.save(
                {
                    "model": model.state_dict(),
                    "opt": opt.state_dict(),
                    "step": step,
                    "best": best,
                    "best_step": best_step,
                },
                run_dir / "last.pt",
            )
            bar.set_postfix(loss=f"{loss.item():.4f}", val=f"{v:.4f}", best=f"{best:.4f}@{best_step}")
    bar.close()
    if world > 1:
        check_replicas(model, world)
        dist.barrier()
        dist.destroy_process_group()
    if not lead:
        return
    if step < args.steps:
        print(f"stopped at step {step}; continue with --resume", file=sys.stderr)
        return

    model.load_state_dict(torch.load(run_dir / "best.pt", map_location=device))
    model.cpu()
    info = {
        "command": "python -m training.train " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:])),
        "data": args.data if not args.synthetic else "synthetic",
        "speeds": list(speeds),
        "noise_m": args.noise,
        "bone_scale": args.bone_scale,
        "turn": args.turn,
        "weights": weights,
        "val_on": args.val_on,
        "loss": args.loss,
        "processes": world,
        "train_recordings": data.train_names,
        "val_recordings": data.val_names,
        "test_recordings": data.test_names,
        "steps": args.steps,
        "best_step": best_step,
        "val_metric_m": best,
        "seed": args.seed,
        "train_seconds": round(time.time() - t0, 1),
    }
    export.save(model, stats, args.out, info)
    print(f"best val {best:.4f} m at step {best_step}; wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
