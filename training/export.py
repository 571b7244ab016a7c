"""Write a model to the `.safetensors` file the Rust core loads.

Tensors: every parameter and BatchNorm running statistic of `STPOTR.state_dict()`, float32, under
its PyTorch name. Metadata (all strings): `format` = "stpotr", `format_version`, `config` (the
Config JSON), `stats` (normalisation statistics JSON), `training` (what data and command made it).
The learned baselines (`training/baselines.py`) use the same layout with `format` =
"stpotr-baseline"; they run in PyTorch only, and the Rust core refuses them by that field.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from safetensors import safe_open
from safetensors.torch import load_file
from safetensors.torch import save as to_bytes
from torch import nn

from training import baselines
from training.frame import Stats
from training.model import STPOTR, Config, export_state

FORMAT_VERSION = "1"
BASELINE_FORMAT = "stpotr-baseline"


def save(model: nn.Module, stats: Stats, path: str | Path, training: dict[str, Any] | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = {
        "format": "stpotr" if isinstance(model, STPOTR) else BASELINE_FORMAT,
        "format_version": FORMAT_VERSION,
        "config": model.cfg.to_json(),
        # repr-exact floats: the Rust core parses these as f64.
        "stats": json.dumps(stats.to_dict()),
        "training": json.dumps(training or {}, sort_keys=True),
    }
    path.write_bytes(canonical(to_bytes(export_state(model), metadata=metadata)))
    return path


def canonical(data: bytes) -> bytes:
    """The same safetensors file with its JSON header's keys sorted. The writer orders the metadata
    as a hash map iterates, which changes from run to run, so two saves of one model would differ
    in their bytes; this way the same model and metadata always make the same file."""
    n = int.from_bytes(data[:8], "little")
    header = json.loads(data[8 : 8 + n])
    text = json.dumps(header, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()
    text += b" " * (-len(text) % 8)  # the data that follows stays 8-byte aligned, as the writer keeps it
    return len(text).to_bytes(8, "little") + text + data[8 + n :]


def load(path: str | Path) -> tuple[nn.Module, Stats, dict[str, str]]:
    """The inverse of `save`, for evaluation and tests: an STPOTR or a baseline, in eval mode."""
    with safe_open(str(path), framework="pt") as f:
        metadata = f.metadata()
    model: nn.Module
    if metadata.get("format") == BASELINE_FORMAT:
        model = baselines.build(baselines.BaselineConfig.from_json(metadata["config"]))
    else:
        model = STPOTR(Config.from_json(metadata["config"]))
    result = model.load_state_dict(load_file(str(path)), strict=False)
    bad = [k for k in result.missing_keys if not k.endswith("num_batches_tracked")] + result.unexpected_keys
    if bad:
        raise ValueError(f"{path}: tensors do not match the config: {bad}")
    return model.eval(), Stats.from_dict(json.loads(metadata["stats"])), metadata
