"""SHA-256 of what a refactor must not change: every model's predictions, bit for bit.

    python benches/fingerprint.py [MODEL ...] > before.txt   # ... change ...
    python benches/fingerprint.py [MODEL ...] | diff before.txt -

Hashes the float32 bytes of `Predictor.predict` over every window of the held-out permissive
recordings (and LAFAN1 `test` / `test2` when fetched), for the bundled default, the random-weight
`small` and `paper` bench models (`benches/make_weights.py`) and every parity fixture, batched and
one window at a time; then the committed results files the demo and the harness write.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import stpotr  # noqa: E402
from benches.make_weights import bench_dir, ensure  # noqa: E402
from stpotr import data as sd  # noqa: E402
from stpotr.train import dataset  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RESULTS = (
    "follow.json",
    "follow_real.json",
    "accuracy_cross_dataset.json",
    "accuracy_permissive.json",
    "accuracy_lafan1_in_domain.json",
)


def windows(frames: int) -> np.ndarray:
    """Every observed window (`frames` at 10 Hz) of the held-out recordings that are here."""
    names = [*dataset.PERMISSIVE_TEST, *dataset.LAFAN1]
    out = []
    for name in names:
        try:
            rec = sd.load_recording(name)
        except (FileNotFoundError, KeyError, ValueError):
            continue
        x, _ = dataset.windows_of(rec.joints, rec.fps, frames)
        out.append(x)
    return np.concatenate(out).astype(np.float64)


def digest(model: stpotr.Predictor, x: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(model.predict(x).joints, np.float32).tobytes())
    for i in range(0, len(x), max(1, len(x) // 64)):  # one window at a time, a sample of them
        h.update(np.ascontiguousarray(model.predict(x[i]).joints, np.float32).tobytes())
    return h.hexdigest()[:16]


def main(paths: list[str]) -> None:
    cut: dict[int, np.ndarray] = {}  # each model on the windows of the frames it reads
    if not paths:
        bench = ensure(bench_dir())
        fixtures = sorted((ROOT / "tests/fixtures").glob("*.safetensors"))
        paths = [
            "bundled",
            str(bench / "small.safetensors"),
            str(bench / "paper.safetensors"),
            *[str(p) for p in fixtures if not p.name.endswith(".io.safetensors")],
        ]
    for p in paths:
        model = stpotr.Predictor.load() if p == "bundled" else stpotr.Predictor.load(p)
        x = cut.setdefault(model.history_frames, windows(model.history_frames))
        print(f"{Path(p).name:32s} {digest(model, x)} ({len(x)} windows of {model.history_frames} frames)")
    for name in RESULTS:
        f = ROOT / "docs/results" / name
        if f.exists():
            print(f"{name:32s} {hashlib.sha256(f.read_bytes()).hexdigest()[:16]}")


if __name__ == "__main__":
    main(sys.argv[1:])
