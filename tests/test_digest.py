"""A weights file cannot lie about itself: its digest binds every tensor and metadata entry
(`python/stpotr/train/export.py` writes it, the Rust core checks it), the config's floats are bounded, and a
prediction that moves the hip faster than any person is refused."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from safetensors import safe_open
from safetensors.numpy import load_file, save, save_file

import stpotr
from stpotr import _core
from stpotr.train import export
from training.reference import random_history

BUNDLED = stpotr.Predictor.load().path
N = stpotr.Predictor.load().history_frames
REPO = Path(__file__).resolve().parent.parent

Tensors = dict[str, np.ndarray]
Meta = dict[str, str]


def rewritten(tmp_path: Path, edit: Callable[[Tensors, Meta], None], sealed: bool = False) -> Path:
    """The bundled file with `edit` applied to its tensors and metadata; `sealed`: with the digest
    of the edited content (else the bundled file's, which no longer matches)."""
    tensors = load_file(str(BUNDLED))
    with safe_open(str(BUNDLED), framework="np") as f:
        meta = dict(f.metadata())
    edit(tensors, meta)
    out = tmp_path / "edited.safetensors"
    save_file(tensors, str(out), metadata=meta)
    return export.seal(out) if sealed else out


def set_config(meta: Meta, **changes: object) -> None:
    cfg = json.loads(meta["config"])
    for key, value in changes.items():
        if value is None:
            del cfg[key]
        else:
            cfg[key] = value
    meta["config"] = json.dumps(cfg)


def test_the_digest_follows_the_documented_layout() -> None:
    a, b = np.zeros((2, 1), np.float32), np.array([1.0, -2.0], np.float32)
    data = save({"b": b, "a": a}, metadata={"format": "stpotr", "x": "é"})
    # The same value as src/weights.rs's test of the layout.
    expected = "sha256:245153ab3f85827a7d2873bf0edf15881e4f679a29f60d580ccffab215233c16"
    assert export.digest(data) == expected

    def field(s: bytes) -> bytes:
        return len(s).to_bytes(8, "little") + s

    def u64(*ns: int) -> bytes:
        return b"".join(n.to_bytes(8, "little") for n in ns)

    message = u64(2) + field(b"format") + field(b"stpotr") + field(b"x") + field("é".encode())
    message += u64(2) + field(b"a") + field(b"F32") + u64(2, 2, 1) + field(a.tobytes())
    message += field(b"b") + field(b"F32") + u64(1, 2) + field(b.tobytes())
    assert "sha256:" + hashlib.sha256(message).hexdigest() == expected
    # Sealing adds it, and a second seal changes no byte.
    once = export.sealed(data)
    assert export.sealed(once) == once and export.digest(once) == expected
    assert metadata_of(once) == {"format": "stpotr", "x": "é", "digest": expected}


def metadata_of(data: bytes) -> dict[str, str]:
    n = int.from_bytes(data[:8], "little")
    return json.loads(data[8 : 8 + n])["__metadata__"]


def test_every_weights_file_in_the_repo_is_sealed() -> None:
    files = [BUNDLED, *sorted((REPO / "tests" / "fixtures").glob("*.safetensors"))]
    weights = [f for f in files if not f.name.endswith(".io.safetensors")]
    assert len(weights) >= 9
    for path in weights:
        export.check_digest(path)
        data = path.read_bytes()
        assert export.sealed(data) == data, path  # canonical, and nothing to renew
        stpotr.Predictor.load(path)


def test_save_seals_and_export_load_checks(tmp_path: Path, random_small: Path) -> None:
    with safe_open(str(random_small), framework="np") as f:
        assert f.metadata()["digest"] == export.digest(random_small.read_bytes())
    export.load(random_small)
    changed = tmp_path / "changed.safetensors"
    data = bytearray(random_small.read_bytes())
    data[-1] ^= 1  # the last byte of the last tensor
    changed.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="changed since export"):
        export.load(changed)
    with pytest.raises(stpotr.WeightsError, match="does not match the content's"):
        stpotr.Predictor.load(changed)


def _nudge_tensor(t: Tensors, m: Meta) -> None:
    name = "traj.head.weight"
    t[name] = t[name].copy()
    t[name].flat[0] += 0.01


def _nudge_stats(t: Tensors, m: Meta) -> None:
    s = json.loads(m["stats"])
    s["traj_std"][0] *= 1.01
    m["stats"] = json.dumps(s)


def _rename_training(t: Tensors, m: Meta) -> None:
    info = json.loads(m["training"])
    info["test_recordings"] = ["somewhere/else"]
    m["training"] = json.dumps(info, sort_keys=True)


EDITS: dict[str, Callable[[Tensors, Meta], None]] = {
    "tensor": _nudge_tensor,
    "n_in 5 -> 6": lambda t, m: set_config(m, n_in=6),
    "gains removed": lambda t, m: set_config(m, gains=None),
    "stats": _nudge_stats,
    "training record": _rename_training,
    "a new entry": lambda t, m: m.update(note="trust me"),
}


@pytest.mark.parametrize("edit", EDITS, ids=list(EDITS))
def test_a_file_changed_after_export_is_refused(tmp_path: Path, history: np.ndarray, edit: str) -> None:
    path = rewritten(tmp_path, EDITS[edit])
    with pytest.raises(stpotr.WeightsError, match="does not match the content's .*changed after export"):
        stpotr.Predictor.load(path)
    with pytest.raises(ValueError, match="changed since export"):
        export.check_digest(path)
    # Sealed again the change loads: the digest alone refused it (the model edits move the
    # prediction, in range but wrong).
    resealed = stpotr.Predictor.load(export.seal(path))
    if edit in ("tensor", "n_in 5 -> 6", "gains removed", "stats"):
        moved = np.abs(resealed.predict(history).joints - stpotr.predict(history).joints).max()
        assert moved > 1e-3, moved


def test_a_file_without_digest_is_refused(tmp_path: Path) -> None:
    path = rewritten(tmp_path, lambda t, m: m.pop("digest"))
    with pytest.raises(stpotr.WeightsError, match=r"no `digest` entry.*stpotr\.train\.export seal"):
        stpotr.Predictor.load(path)
    with pytest.raises(ValueError, match="no `digest`"):
        export.load(path)
    # The command the message names makes it load, with its content unchanged.
    export.main(["seal", str(path)])
    assert stpotr.Predictor.load(path).metadata["config"] == stpotr.Predictor.load().metadata["config"]


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"pe_alpha": 1e300}, "pe_alpha is 1e300, expected 0 < pe_alpha <= 1000"),
        ({"ln_eps": 1e300}, "ln_eps is 1e300, expected 1e-12 <= ln_eps < 1"),
        ({"bn_eps": 1e-50}, "bn_eps is 1e-50"),
        ({"pe_beta": 0.5}, "pe_beta is 0.5, expected 1 <= pe_beta"),
    ],
)
def test_sealed_config_values_out_of_range_are_refused(tmp_path: Path, changes: dict, message: str) -> None:
    path = rewritten(tmp_path, lambda t, m: set_config(m, **changes), sealed=True)
    with pytest.raises(stpotr.WeightsError, match=message.replace(".", r"\.")):
        stpotr.Predictor.load(path)


def _at_most(names: Callable[[str], bool]) -> Callable[[Tensors, Meta], None]:
    def edit(t: Tensors, m: Meta) -> None:
        for k in t:
            if names(k):
                t[k] = np.full_like(t[k], 1e5)  # weights.rs's MAX_VALUE: the largest a tensor may hold

    return edit


def test_weights_at_the_largest_allowed_value_are_refused_at_predict(
    tmp_path: Path, history: np.ndarray
) -> None:
    # Every weight matrix and affine gain: finite predictions 1e15 m away.
    p = stpotr.Predictor.load(rewritten(tmp_path, _at_most(lambda k: k.endswith(".weight")), sealed=True))
    with pytest.raises(
        ValueError, match=r"batch 0 puts the hip \S+e1\d m from .* farther than a person can move"
    ):
        p.predict(history)
    # Every tensor: infinite ones.
    p = stpotr.Predictor.load(rewritten(tmp_path, _at_most(lambda k: True), sealed=True))
    with pytest.raises(ValueError, match="batch 0 is not finite"):
        p.predict(history)


def walker(speed: float, batch: int = 1, seed: int = 0) -> np.ndarray:
    """Plausible bodies whose every joint moves at `speed` m/s along x."""
    x = random_history(batch, seed, N)
    x = x[:, :1] + np.arange(N)[None, :, None, None] * np.array([speed * 0.1, 0.0, 0.0])
    return x


def test_a_hip_faster_than_any_person_is_refused() -> None:
    assert _core.MAX_HIP_SPEED == 15.0
    p = stpotr.Predictor.load()
    # A sprinter's top speed (12.4 m/s) is followed; 20 m/s is no person's.
    for speed in (0.0, 1.4, 6.0, 12.4):
        assert np.isfinite(p.predict(walker(speed, 16)).joints).all(), speed
    with pytest.raises(ValueError, match="farther than a person can move in that time") as info:
        p.predict(walker(20.0))
    assert "batch 0" in str(info.value) and "at 15 m/s" in str(info.value)
    # The batch index is the whole batch's, past the core's 1024-sample slices.
    batch = random_history(1500, 4, N)
    batch[1300] = walker(20.0)[0]
    with pytest.raises(ValueError, match="batch 1300 puts the hip"):
        p.predict(batch)


def test_plausible_histories_are_never_refused() -> None:
    """The bundled model on random walkers (0-1.5 m/s, skeleton-sized point clouds): every
    prediction within the bound, with room (the measured maximum is ~2 m/s)."""
    p = stpotr.Predictor.load()
    x = np.concatenate([random_history(512, seed, N) for seed in range(4)])
    y = p.predict(x).joints
    t = (np.arange(p.n_out) + 1) / 10.0
    speed = np.linalg.norm(y[:, :, 0] - x[:, -1:, 0], axis=-1) / t
    assert speed.max() < _core.MAX_HIP_SPEED / 3, speed.max()
