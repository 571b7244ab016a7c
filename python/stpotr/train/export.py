"""Write a model to the `.safetensors` file the Rust core loads.

Tensors: every parameter and BatchNorm running statistic of `STPOTR.state_dict()`, float32, under
its PyTorch name. Metadata (all strings): `format` = "stpotr", `format_version`, `config` (the
Config JSON), `stats` (normalisation statistics JSON), `training` (what data and command made it)
and `digest`. The learned baselines (`python/stpotr/train/baselines.py`) use the same layout with `format` =
"stpotr-baseline"; they run in PyTorch only, and the Rust core refuses them by that field.

`digest` is "sha256:" and the lowercase hex SHA-256 of these bytes, where u64 is 8 bytes
little-endian and field(s) is u64(byte length of s) followed by s (strings in UTF-8):

    u64(number of metadata entries but `digest`)
    for each metadata entry but `digest`, by key:  field(key) field(value)
    u64(number of tensors)
    for each tensor, by name:  field(name) field(dtype as the header names it, e.g. "F32")
                               u64(rank) u64(each dimension) field(the tensor's data bytes)

Keys and names are ordered by their UTF-8 bytes. Every metadata entry is covered, `training` too:
`stpotr eval` reads its test recordings and baseline parameters from it. A file whose tensors or
metadata changed after export no longer matches its digest, and the Rust core and `load` refuse
it (`src/weights.rs` holds the same layout). `seal` adds the digest to an existing file:

    python -m stpotr.train.export seal FILE...
"""

from __future__ import annotations

import argparse
import hashlib
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from safetensors import safe_open
from safetensors.torch import load_file
from safetensors.torch import save as to_bytes

from stpotr.atomic import write_file
from stpotr.train import baselines
from stpotr.train.frame import Stats
from stpotr.train.model import STPOTR, Config, export_state

FORMAT_VERSION = "1"
BASELINE_FORMAT = "stpotr-baseline"
DIGEST = "digest"
DIGEST_PREFIX = "sha256:"


def save(
    model: Network,
    stats: Stats,
    path: str | Path,
    training: dict[str, Any] | None = None,
    spread: str | None = None,
) -> Path:
    """The weights file: tensors, config, statistics, the training record and, where given, the
    spread model (`stpotr.train.spread`'s JSON), sealed with a digest."""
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
    if spread is not None:
        metadata["spread"] = spread
    # Whole or not at all: an interrupted run leaves the file that was there.
    return write_file(path, sealed(to_bytes(export_state(model), metadata=metadata)))


def _split(data: bytes) -> tuple[dict[str, Any], bytes]:
    """A safetensors file's JSON header and the data after it (tensor offsets count from there)."""
    n = int.from_bytes(data[:8], "little")
    return json.loads(data[8 : 8 + n]), data[8 + n :]


def _join(header: dict[str, Any], body: bytes) -> bytes:
    text = json.dumps(header, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()
    text += b" " * (-len(text) % 8)  # the data that follows stays 8-byte aligned, as the writer keeps it
    return len(text).to_bytes(8, "little") + text + body


def canonical(data: bytes) -> bytes:
    """The same safetensors file with its JSON header's keys sorted. The writer orders the metadata
    as a hash map iterates, which changes from run to run, so two saves of one model would differ
    in their bytes; this way the same model and metadata always make the same file."""
    return _join(*_split(data))


def digest(data: bytes) -> str:
    """The digest of a safetensors file's content (the layout in the module docstring); an entry
    `digest` already in its metadata is left out."""
    header, body = _split(data)
    h = hashlib.sha256()

    def u64(n: int) -> None:
        h.update(n.to_bytes(8, "little"))

    def field(b: bytes | str) -> None:
        b = b.encode() if isinstance(b, str) else b
        u64(len(b))
        h.update(b)

    def by_utf8(d: dict[str, Any]) -> Iterator[tuple[str, Any]]:
        return iter(sorted(d.items(), key=lambda kv: kv[0].encode()))

    metadata = {k: v for k, v in (header.pop("__metadata__", None) or {}).items() if k != DIGEST}
    u64(len(metadata))
    for key, value in by_utf8(metadata):
        field(key)
        field(value)
    u64(len(header))
    for name, info in by_utf8(header):
        field(name)
        field(info["dtype"])
        u64(len(info["shape"]))
        for d in info["shape"]:
            u64(d)
        start, end = info["data_offsets"]
        field(body[start:end])
    return DIGEST_PREFIX + h.hexdigest()


def sealed(data: bytes) -> bytes:
    """`data` with its `digest` entry set to its content's, in canonical form (tensors and every
    other entry unchanged)."""
    header, body = _split(data)
    header.setdefault("__metadata__", {})[DIGEST] = digest(data)
    return _join(header, body)


# Config fields of options deleted after they lost their selection rounds, at the values that
# left them off: a file that holds one at that value loses it when sealed; any other value is a
# model the code no longer runs.
REMOVED = {
    "canonical_bones": False,
    "hip_derivatives": False,
    "pose_prior_decay": 0.0,
    "pose_prior_frames": 2,
    "pose_residual_scale": 1.0,
}


def without_removed(data: bytes) -> bytes:
    """`data` with the config fields of removed options dropped (ValueError if one is in use)."""
    header, body = _split(data)
    meta = header.get("__metadata__") or {}
    if "config" not in meta:
        return data
    config = json.loads(meta["config"])
    for key, off in REMOVED.items():
        if key in config and config.pop(key) != off:
            raise ValueError(f"the config uses {key}, an option since removed: this code cannot run it")
    meta["config"] = json.dumps(config, sort_keys=True)
    return _join(header, body)


def seal(path: str | Path) -> Path:
    """Adds (or renews) the digest of an existing weights file, in place: for files written
    before digests, and for tests that craft files. The config fields of removed options, off,
    are dropped (`REMOVED`); nothing else in the file changes."""
    path = Path(path)
    path.write_bytes(sealed(without_removed(path.read_bytes())))
    return path


def check_digest(path: str | Path) -> None:
    """Raises ValueError unless the file's `digest` entry matches its content."""
    data = Path(path).read_bytes()
    found = (_split(data)[0].get("__metadata__") or {}).get(DIGEST)
    if found is None:
        raise ValueError(f"{path}: no `digest` metadata entry (seal it: stpotr.train.export.seal)")
    content = digest(data)
    if found != content:
        raise ValueError(f"{path}: digest {found}, the content's {content}: changed since export")


# A network this package trains: STPOTR or a learned baseline, each with its config as `cfg`.
Network = STPOTR | baselines.Baseline


def network(cfg: Config | baselines.BaselineConfig) -> Network:
    """A fresh network of `cfg`: STPOTR or the baseline it names."""
    return STPOTR(cfg) if isinstance(cfg, Config) else baselines.build(cfg)


def load(path: str | Path) -> tuple[Network, Stats, dict[str, str]]:
    """The inverse of `save`, for evaluation and tests: an STPOTR or a baseline, in eval mode."""
    check_digest(path)
    with safe_open(str(path), framework="pt") as f:
        metadata = f.metadata()
    baseline = metadata.get("format") == BASELINE_FORMAT
    model = network((baselines.BaselineConfig if baseline else Config).from_json(metadata["config"]))
    result = model.load_state_dict(load_file(str(path)), strict=False)
    bad = [k for k in result.missing_keys if not k.endswith("num_batches_tracked")] + result.unexpected_keys
    if bad:
        raise ValueError(f"{path}: tensors do not match the config: {bad}")
    return model.eval(), Stats.from_dict(json.loads(metadata["stats"])), metadata


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Add or renew the digest of weights files, in place.")
    parser.add_argument("command", choices=["seal"])
    parser.add_argument("files", nargs="+", type=Path)
    for path in parser.parse_args(argv).files:
        seal(path)


if __name__ == "__main__":
    main()
