"""Train STPOTR (or a baseline) and export the best checkpoint (chosen on validation) to safetensors.

    python -m training.train --config small --out python/stpotr/weights/small.safetensors
    python -m training.train --model mlp --data lafan1_in_domain --out runs/lafan1/mlp.safetensors
    torchrun --nproc_per_node 2 -m training.train ...   # DDP, unchanged otherwise

AdamW, a linear warm-up stepped every optimisation step (the released code stepped it once per
50 epochs), cosine decay, gradient-norm clipping, deep supervision (the loss is
the mean over every decoder layer's output), seeded, resumable from `<run>/last.pt`.
Augmentation: mirroring and `--speeds` (in the dataset), and per batch (`python/stpotr/train/augmentation.py`)
`--swap` (another window's body on this one's path), `--turn` (the body turned away from its path),
`--bone-scale` (random body proportions per window, for past and future alike) and `--noise`
(Gaussian noise on the observed frames only, the paper's model of a robot's pose estimator).
The checkpoint is chosen by `python/stpotr/train/validation.py`'s score.
Under torchrun every process draws the same global batch of step s and takes its share of it;
DDP averages the gradients, so the run matches a single process up to BatchNorm statistics.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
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
from torch.optim import swa_utils

from stpotr.predictor import default_weights_path
from stpotr.progress import bar as progress_bar
from stpotr.train import augmentation, baselines, dataset, export, frame, validation
from stpotr.train.model import ABLATIONS, CONFIGS
from stpotr.train.model import Config as STPOTRConfig


@dataclass
class Batch:
    pose: torch.Tensor  # (B, M, 48) normalised
    traj: torch.Tensor  # (B, M, 3)
    pose_y: torch.Tensor  # (B, N, 48)
    traj_y: torch.Tensor  # (B, N, 3)


def to_model_frame(
    x: np.ndarray, y: np.ndarray, stats: frame.Stats, fc: frame.FrameConfig, device: str = "cpu"
) -> Batch:
    """World windows -> normalised model-frame tensors (the targets: residuals over the priors),
    with the transform taken from the history only."""
    prep, px, tx = frame.prepare(x, fc, stats, y.shape[1])
    py, ty = frame.targets(y, prep, stats)
    f = lambda a: torch.from_numpy(a).float().to(device)  # noqa: E731
    return Batch(f(px), f(tx), f(py), f(ty))


# The pose coordinates of the hip line on the ground: the right and left hips' x and y (the pose
# holds joints 1-16 relative to the hip, three coordinates each).
HIP_LINE = (0, 1, 9, 10)


def loss_fn(model: nn.Module, b: Batch, hip_line_weight: float = 1.0) -> torch.Tensor:
    """The mean squared error of the normalised coordinates, pose and trajectory, averaged over
    the decoder layers (deep supervision). `hip_line_weight` weighs the hip line's coordinates
    (`HIP_LINE`, which the facing is read from) that much more in the pose's mean (1: alike)."""
    pose_out, traj_out = model(b.pose, b.traj)
    w = None
    if hip_line_weight != 1.0:
        w = torch.ones(b.pose_y.shape[-1], device=b.pose_y.device)
        w[list(HIP_LINE)] = hip_line_weight
        w = w / w.mean()
    layers = [
        torch.mean((p - b.pose_y) ** 2 if w is None else w * (p - b.pose_y) ** 2)
        + torch.mean((t - b.traj_y) ** 2)
        for p, t in zip(pose_out, traj_out, strict=True)
    ]
    return torch.stack(layers).mean()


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
        if isinstance(current, bool):
            overrides[key] = value == "true"
        elif current is None:  # an unset optional field (`history`): its value as JSON
            overrides[key] = json.loads(value)
        else:
            overrides[key] = type(current)(value)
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
    ap.add_argument(
        "--data",
        default="permissive",
        help=f"the protocol ({', '.join(sorted(dataset.DATASETS))}) or user:PATH (your recordings)",
    )
    ap.add_argument(
        "--init",
        default=None,
        metavar="WEIGHTS",
        help="fine-tune: start from these weights (`bundled`: the default), their config and stats",
    )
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
        "--swap", type=float, default=0.0, help="fraction of windows with another window's body on their path"
    )
    ap.add_argument(
        "--hip-line-weight",
        type=float,
        default=1.0,
        help="weight of the hip line's coordinates (the facing) in the pose loss, 1: as every other",
    )
    ap.add_argument(
        "--walks",
        type=float,
        default=0.0,
        help="minutes of synthetic steered walks (stpotr.train.walks)",
    )
    ap.add_argument(
        "--walk-hold",
        default="1.5,4",
        help="MIN,MAX seconds each speed of a synthetic walk is held (python/stpotr/train/walks.py)",
    )
    ap.add_argument(
        "--fit-decay",
        action="store_true",
        help="set the priors' decays to the damped-velocity baseline's, fitted on the training windows",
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
    ap.add_argument(
        "--score",
        default="fde",
        choices=validation.SCORES,
        help="checkpoint choice: 2 s hip and pose ADE ratios (fde), plus how the start fits (anchored)",
    )
    ap.add_argument(
        "--ema",
        type=float,
        default=0.0,
        metavar="DECAY",
        help="validate and export an exponential moving average of the weights (0: off; e.g. 0.999)",
    )
    ap.add_argument("--synthetic", action="store_true", help="train on synthetic walkers (tests only)")
    ap.add_argument("--resume", action="store_true", help="continue from <run-dir>/last.pt")
    ap.add_argument("--stop-after", type=int, default=None, help="checkpoint and stop after N steps (tests)")
    # `stpotr finetune` refits the gains itself: no note saying how.
    ap.add_argument("--gains-refit-after", action="store_true", help=argparse.SUPPRESS)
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
    if args.data not in dataset.DATASETS and not args.data.startswith("user:"):
        raise SystemExit(f"--data {args.data}: not one of {sorted(dataset.DATASETS)} or user:PATH")
    cfg = model_config(args)
    init = None
    if args.init:
        init = export.load(default_weights_path() if args.init == "bundled" else args.init)
        cfg = init[0].cfg

    speeds = tuple(float(v) for v in args.speeds.split(","))
    hold = tuple(float(v) for v in args.walk_hold.split(","))
    if len(hold) != 2 or not 0 < hold[0] <= hold[1]:
        raise SystemExit(f"--walk-hold {args.walk_hold}: expected MIN,MAX seconds")
    if not 0.0 <= args.ema < 1.0:
        raise SystemExit(f"--ema {args.ema}: expected a decay in [0, 1)")
    if not 0.0 < args.hip_line_weight < 1e6:
        raise SystemExit(f"--hip-line-weight {args.hip_line_weight}: expected a weight > 0")
    opts = dataset.Options(
        speeds=speeds,
        walk_minutes=args.walks,
        seed=args.seed,
        walk_hold=(hold[0], hold[1]),
        history=frame.frames_read(cfg),  # a fine-tune keeps its init's (a calibrated `history`)
    )
    data = (
        dataset.synthetic(args.seed, frame.frames_read(cfg))
        if args.synthetic
        else dataset.load(args.data, opts, args.h36m)
    )
    if args.val_on:
        data = data.only_validating_on(args.val_on)
    if len(data.val_x) == 0:
        raise SystemExit(f"no validation windows: {data.val_names} are too short to hold one out")
    # The damped-velocity baseline, fitted on these training windows: stored with the weights (so
    # every evaluation has it) and, with --fit-decay, the decays of the model's priors.
    damped = baselines.fit_damped(data.train_x, data.train_y) if not args.synthetic else {}
    if args.fit_decay:
        fit = baselines.fit_damped(data.train_x, data.train_y, cfg.prior_frames)
        cfg = cfg.replace(traj_prior_decay=fit["traj_decay"])
    # The targets never see calibrated gains (inference only): fine-tuning a calibrated model trains
    # its network as it was trained, and the gains stay in its config for validation and export.
    fc = dataclasses.replace(frame.FrameConfig.of(cfg), gains=None)
    # Fine-tuning keeps the statistics the weights were trained with (the network's units).
    stats = init[1] if init else frame.compute_stats(data.train_x, data.train_y, fc)
    device = f"cuda:{torch.cuda.current_device()}" if torch.cuda.is_available() else "cpu"
    groups = validation.val_groups(data)
    if lead:
        print(
            f"train windows {len(data.train_x)}, val windows {len(data.val_x)}; "
            f"train {data.train_names}; val {data.val_names}; new bodies {data.new_body_names}; "
            f"walk sources {len(data.walk_names)}; groups "
            f"{ {k: len(g.x) for k, g in groups.items()} }; processes {world}",
            file=sys.stderr,
        )

    model = export.network(cfg).to(device)
    if init:
        model.load_state_dict(init[0].state_dict())
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    # The averaged copy (BatchNorm's running statistics averaged with the weights) is what
    # validation scores and the export writes; the optimiser keeps training the raw weights.
    ema = None
    if args.ema:
        average = swa_utils.get_ema_multi_avg_fn(args.ema)
        ema = swa_utils.AveragedModel(model, multi_avg_fn=average, use_buffers=True)
    scored = model if ema is None else ema.module
    run_dir = args.run_dir or Path("runs") / args.out.stem
    run_dir.mkdir(parents=True, exist_ok=True)
    step, best, best_step, best_parts = 0, float("inf"), -1, {}
    history: list[dict[str, float]] = []
    if args.resume and (run_dir / "last.pt").exists():
        ck = torch.load(run_dir / "last.pt", weights_only=False, map_location=device)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["opt"])
        if ema is not None:
            if ck.get("ema") is None:
                raise SystemExit(f"--resume --ema: {run_dir / 'last.pt'} was written without --ema")
            ema.load_state_dict(ck["ema"])
        step, best, best_step = ck["step"], ck["best"], ck["best_step"]
        best_parts, history = ck.get("best_parts", {}), ck.get("history", [])
        if lead:
            print(f"resumed at step {step}", file=sys.stderr)
    trained = (
        nn.parallel.DistributedDataParallel(model) if world > 1 else model
    )  # device_ids: the current one

    n = len(data.train_x)
    weights = {k: float(v) for k, _, v in (w.partition("=") for w in args.weight)}
    cdf = None if (p := data.sampling_weights(weights)) is None else np.cumsum(p)
    model.train()
    # tqdm sized to the terminal; plain lines now and then in a log file (`stpotr.progress`).
    bar = progress_bar(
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
        x, y = augmentation.augment(
            data.train_x[idx], data.train_y[idx], rng, args.noise, args.bone_scale, args.turn, args.swap
        )
        b = to_model_frame(x[rank::world], y[rank::world], stats, fc, device)
        for g in opt.param_groups:
            g["lr"] = lr_at(step, args.lr, args.warmup, args.steps)
        loss = loss_fn(trained, b, args.hip_line_weight)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), args.clip)
        opt.step()
        if ema is not None:
            ema.update_parameters(model)
        step += 1
        bar.update(1)
        if lead and (step % args.eval_every == 0 or step == stop_at):
            v, parts = validation.validate(scored, stats, groups, device, args.score)
            history.append({"step": step, "loss": float(loss.item()), "val": v})
            if v < best:
                best, best_step, best_parts = v, step, parts
                torch.save(scored.state_dict(), run_dir / "best.pt")
            torch.save(
                {
                    "model": model.state_dict(),
                    "ema": None if ema is None else ema.state_dict(),
                    "opt": opt.state_dict(),
                    "step": step,
                    "best": best,
                    "best_step": best_step,
                    "best_parts": best_parts,
                    "history": history,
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
        if world > 1:
            # A worker has nothing left to write. Leaving without the interpreter's teardown avoids
            # a rare abort there ("terminate called without an active exception", once in CI).
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)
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
        "swap": args.swap,
        "walk_minutes": args.walks,
        "walk_hold": list(opts.walk_hold),
        "walk_sources": data.walk_names,
        "new_body_recordings": data.new_body_names,
        "weights": weights,
        "val_on": args.val_on,
        "init": args.init,
        "loss": "mse",  # what loss_fn is (files written when others were options say which)
        "ema": args.ema,
        "processes": world,
        "train_recordings": data.train_names,
        "val_recordings": data.val_names,
        "test_recordings": data.test_names,
        "steps": args.steps,
        "best_step": best_step,
        "damped_baseline": damped,
        "val_score": best,
        "score": args.score,
        "val_parts": best_parts,
        "val_history": history,
        "seed": args.seed,
    }
    if args.hip_line_weight != 1.0:  # recorded only where used: the default's files stay as they were
        info["hip_line_weight"] = args.hip_line_weight
    export.save(model, stats, args.out, info)
    # The time is printed, not stored: the same command on the same machine writes the same file.
    print(
        f"best val score {best:.4f} at step {best_step}; {time.time() - t0:.0f} s; wrote {args.out}",
        file=sys.stderr,
    )
    if init and cfg.gains is not None and not args.gains_refit_after:
        # The gains came with --init, fitted for its network, not this one (selection round F).
        print(
            f"its per-frame gains are --init's: refit them for this network with\n  python -m "
            f"stpotr.train.calibrate {args.out} --gains --data {args.data} --out <calibrated.safetensors>",
            file=sys.stderr,
        )


if __name__ == "__main__":
    main()
