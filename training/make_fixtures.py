"""Write the Rust parity fixtures to tests/fixtures/: tiny random-weight models, one per ablation.

For each variant NAME: `NAME.safetensors` (the weights file, via `stpotr.train.export.save`) and
`NAME.io.safetensors` (float64 `history` (3, frames read, 17, 3) and the PyTorch reference `output`
(3, 20, 17, 3) of `training.reference.predict_world`). Deterministic: rerunning rewrites the same
files (the weights files' header may list the metadata in another order). `--paper DIR` also
writes random models of the shipped sizes, `small` and `paper`, with their io files to DIR
(150 MB: keep it out of the repo) for the env-gated Rust check (STPOTR_REFERENCE_DIR=DIR).

    python -m training.make_fixtures [--paper /tmp/stpotr-paper]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
from safetensors.numpy import save_file

from stpotr.train.export import save
from stpotr.train.frame import Gains, frames_read
from stpotr.train.model import PAPER, SMALL, Config
from training.reference import predict_world, random_history, random_model, random_stats

FIXTURES = Path(__file__).resolve().parent.parent / "tests" / "fixtures"

TINY = Config(
    name="tiny",
    d_pose=8,
    d_traj=4,
    ffn_pose=16,
    ffn_traj=8,
    gcn_pose=4,
    gcn_traj=4,
    heads_pose=2,
    heads_traj=2,
    enc_layers=2,
    dec_layers=2,
)
# The ablations test one switch each; one layer per stack keeps their files small (the full
# variant covers the layer loop).
ONE_LAYER = {"enc_layers": 1, "dec_layers": 1}

# The training recipe's model-frame options: the hip's prior velocity over 5 frames and the
# residual ramp (the fixture here, the live parity test in tests/test_parity.py).
FRAME_PRIORS: dict[str, object] = {"traj_prior_decay": 1.0, "prior_frames": 5, "residual_ramp": 4}

# Calibrated per-frame gains (python/stpotr/train/calibrate.py) over the priors: smooth, in the fitted gains'
# ranges, none of them trivial.
_K = np.arange(1.0, 21.0)
GAINS = Gains(
    pose_residual=0.1 + 0.02 * _K,
    pose_prior=0.9 - 0.01 * _K,
    hip_residual=np.minimum(1.0, 0.15 * _K),
    hip_prior=0.75 * _K - 0.5,
    hip_last=1.0 + 0.2 * _K,
)
FRAME_GAINS: dict[str, object] = {**FRAME_PRIORS, "gains": GAINS}

# The shipped combination: the bundled model's frame options and every gains row, reading 10
# frames of which the network sees 5.
SHIPPED: dict[str, object] = {
    "traj_prior_decay": 1.0,
    "prior_frames": 5,
    "residual_ramp": 5,
    "history": 10,
    "gains": dataclasses.replace(GAINS, hip_vertical=1.2 - 0.05 * _K, hip_history=0.5 + 0.1 * _K),
}

VARIANTS: dict[str, dict[str, object]] = {
    "full": {},
    "no_shared_attention": {"shared_attention": "none", **ONE_LAYER},
    "traj_to_pose": {"shared_attention": "traj_to_pose", **ONE_LAYER},
    "no_end_attention": {"end_attention": False, **ONE_LAYER},
    "post_norm": {"norm": "post", "enc_layers": 2, "dec_layers": 2},
    "no_canonical_frame": {"canonical_frame": False, **ONE_LAYER},
    "frame_priors": {**FRAME_PRIORS, **ONE_LAYER},
    "frame_gains": {**FRAME_GAINS, **ONE_LAYER},
    "shipped": SHIPPED,
}


def write(cfg: Config, seed: int, directory: Path, name: str, batch: int = 3) -> None:
    model = random_model(cfg, seed)
    stats = random_stats(seed)
    save(model, stats, directory / f"{name}.safetensors", training={"fixture": name, "seed": seed})
    history = random_history(batch, seed, frames_read(cfg))
    output = predict_world(model, stats, history)
    save_file(
        {"history": np.ascontiguousarray(history), "output": np.ascontiguousarray(output)},
        str(directory / f"{name}.io.safetensors"),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paper", type=Path, help="also write small and paper models to this directory")
    args = parser.parse_args()
    FIXTURES.mkdir(parents=True, exist_ok=True)
    for seed, (name, changes) in enumerate(VARIANTS.items()):
        write(TINY.replace(name=name, **changes), seed, FIXTURES, name)
    if args.paper is not None:
        args.paper.mkdir(parents=True, exist_ok=True)
        write(SMALL, 100, args.paper, "small")
        write(PAPER, 101, args.paper, "paper")


if __name__ == "__main__":
    main()
