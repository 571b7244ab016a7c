"""Random-weight `small` and `paper` models (and their PyTorch reference io files) for the benches.

    python benches/make_weights.py [DIR]      # default: $STPOTR_BENCH_DIR or /tmp/stpotr-paper

Writes DIR/small.safetensors, DIR/paper.safetensors (150 MB: keep it out of the repository) and
their `.io.safetensors`, with the same seeds as `python -m training.make_fixtures --paper DIR`,
without touching tests/fixtures. Existing files are kept.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from stpotr.train.export import check_digest  # noqa: E402
from stpotr.train.model import PAPER, SMALL  # noqa: E402
from training.make_fixtures import write  # noqa: E402


def bench_dir() -> Path:
    return Path(os.environ.get("STPOTR_BENCH_DIR", "/tmp/stpotr-paper"))


def ensure(directory: Path) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    for cfg, seed in ((SMALL, 100), (PAPER, 101)):
        path = directory / f"{cfg.name}.safetensors"
        try:
            check_digest(path)  # a file from before digests (or changed since) is written again
        except (OSError, ValueError):
            write(cfg, seed, directory, cfg.name)
    return directory


if __name__ == "__main__":
    print(ensure(Path(sys.argv[1]) if len(sys.argv) > 1 else bench_dir()))
