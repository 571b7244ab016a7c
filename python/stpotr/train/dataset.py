"""Training data: real recordings split by recording and by time segment, then windowed.

Splits are made on the source frames *before* resampling and windowing: the
phase offsets of one recording and overlapping windows are near-duplicates, so a split by window
index would leak. Test recordings are held out whole; validation is the last part (in time) of
each training recording.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

import numpy as np

from stpotr import data as sd
from stpotr.metrics import walking
from stpotr.skeleton import N_IN, N_OUT, RATE
from stpotr.train import walks

VAL_FRACTION = 0.15

# Held out whole from training and validation; evaluated by `stpotr eval`. The DeepMimic walk is
# the human of `stpotr demo`: held out so that the demo shows motion the model never saw.
PERMISSIVE_TEST = ("climb/mocap_climb_seq_0", "deepmimic/0walk_forward")
LAFAN1 = ("lafan1/test", "lafan1/test2")
# Choosing a recipe (the `selection` protocol): these people are held out of training whole and
# are the "new bodies" of validation (CMU's subject 01 and the C3D walker walk, DART's two do
# not); the bundled default is then retrained with them (`permissive`).
NEW_BODIES = (
    "cmu/01_01",
    "cmu/01_03",
    "c3d/pyc3dsample_testsample",
    "c3d/pyc3dsample_testsample2",
    "c3d/dart_freeform",
    "c3d/dart_squat",
)
STEADY_WALKS_PER_BODY = 30


@dataclass
class Data:
    train_x: np.ndarray
    train_y: np.ndarray
    val_x: np.ndarray
    val_y: np.ndarray
    train_names: list[str] = field(default_factory=list)
    val_names: list[str] = field(default_factory=list)
    test_names: list[str] = field(default_factory=list)
    train_source: np.ndarray | None = None  # (len(train_x),) index into train_names of each window
    val_source: np.ndarray | None = None  # (len(val_x),) the same for validation
    # Validation windows by group ("in-body": the last part of each training recording; "new
    # bodies": people never trained on), each also as its walking slice; see `val_groups`.
    new_body_x: np.ndarray | None = None
    new_body_y: np.ndarray | None = None
    new_body_names: list[str] = field(default_factory=list)
    steady_x: np.ndarray | None = None  # the new bodies' steady walks (python/stpotr/train/walks.py)
    steady_y: np.ndarray | None = None
    walk_names: list[str] = field(default_factory=list)  # the sources of the synthetic walks

    def val_groups(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """name -> (x, y): in-body and new-body validation windows, all and walking."""
        groups = {"in-body": (self.val_x, self.val_y)}
        if self.new_body_x is not None and len(self.new_body_x):
            assert self.new_body_y is not None
            groups["new bodies"] = (self.new_body_x, self.new_body_y)
        out = {}
        for name, (x, y) in groups.items():
            out[name] = (x, y)
            w = walking(x)
            if w.any():
                out[f"{name}, walking"] = (x[w], y[w])
        if self.steady_x is not None and len(self.steady_x):
            assert self.steady_y is not None
            out["new bodies, steady walks"] = (self.steady_x, self.steady_y)
        return out

    def only_validating_on(self, prefix: str) -> Data:
        """The same data, validating (choosing the checkpoint) on recordings named `prefix`... only."""
        if self.val_source is None:
            raise ValueError("this dataset has no per-window sources to select validation by")
        keep = np.array([self.train_names[i].startswith(prefix) for i in self.val_source], dtype=bool)
        if not keep.any():
            raise ValueError(f"no validation windows from recordings named {prefix!r}...")
        names = [n for n in self.val_names if n.startswith(prefix)]
        return dataclasses.replace(
            self,
            val_x=self.val_x[keep],
            val_y=self.val_y[keep],
            val_names=names,
            val_source=self.val_source[keep],
        )

    def sampling_weights(self, weights: dict[str, float]) -> np.ndarray | None:
        """Per-window sampling probabilities: windows of recordings whose name starts with a key of
        `weights` count that many times (data balance); None when nothing is reweighted."""
        if not weights:
            return None
        if self.train_source is None:
            raise ValueError("this dataset has no per-window sources to reweight")
        per_name = np.array(
            [next((w for k, w in weights.items() if n.startswith(k)), 1.0) for n in self.train_names]
        )
        p = per_name[self.train_source]
        return p / p.sum()


def windows_of(joints: np.ndarray, fps: float, history: int = N_IN) -> tuple[np.ndarray, np.ndarray]:
    """Every 10 Hz phase of a recording part, cut into (`history` in, 20 out) windows, stride 1."""
    # make_windows skips sequences shorter than one window.
    return sd.make_windows(sd.resample_phases(joints, fps, RATE), history, N_OUT, stride=1)


@dataclass(frozen=True)
class Options:
    """How a protocol's training data is made (train.py's flags)."""

    speeds: tuple[float, ...] = (1.0,)
    walk_minutes: float = 0.0  # synthetic steered walks (python/stpotr/train/walks.py) added to training
    walk_hold: tuple[float, float] = walks.HOLD  # how long each of their speeds is held, s
    seed: int = 0
    mirror: bool = True
    # Observed frames per window: the model's n_in (train.py), or more to score models of
    # different n_in on the same windows (each sees its own last n_in; `validation.observed`).
    history: int = N_IN


def build(
    train: list[str], test: list[str], opts: Options = Options(), new_bodies: tuple[str, ...] = ()
) -> Data:
    """Windows of the named training recordings (see `build_from`)."""
    data = build_from([sd.load_recording(n) for n in train], test, opts)
    if new_bodies:
        recs = [sd.load_recording(n) for n in new_bodies]
        data.new_body_x, data.new_body_y = windows_of_recordings(recs, opts.history)
        data.new_body_names = list(new_bodies)
        # Their walking, looped by gait cycle and walked on steadily along gentle curves.
        steady = walks.steady_walks(walks.sources_of(recs), STEADY_WALKS_PER_BODY, seed=0)
        data.steady_x, data.steady_y = sd.make_windows(steady, opts.history, N_OUT, stride=1)
    return data


def windows_of_recordings(recs: list[sd.Recording], history: int = N_IN) -> tuple[np.ndarray, np.ndarray]:
    parts = [windows_of(r.joints, r.fps, history) for r in recs]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def build_from(train: list[sd.Recording], test: list[str], opts: Options = Options()) -> Data:
    """Windows of the training recordings; the training part is also mirrored and replayed at each
    of `opts.speeds` (0.8: 0.8x as fast), validation only as recorded. With `opts.walk_minutes`,
    synthetic walks made from the walking in the training parts alone are added to training."""
    speeds, mirror, history = opts.speeds, opts.mirror, opts.history
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {"train": [], "val": []}
    val_names = []
    source: list[np.ndarray] = []
    val_source: list[np.ndarray] = []
    train_parts: list[sd.Recording] = []
    for i, rec in enumerate(train):
        name = rec.name
        # DeepMimic loops are tiled copies of a 1-4 s clip: a time split would put the same motion
        # in both parts, so those clips go to training whole.
        tiled = name.startswith("deepmimic/")
        cut = len(rec.joints) if tiled else int(round(len(rec.joints) * (1 - VAL_FRACTION)))
        if not tiled:
            val_names.append(name)
        segments = {"train": rec.joints[:cut], "val": rec.joints[cut:]}
        train_parts.append(dataclasses.replace(rec, joints=rec.joints[:cut]))
        for split, joints in segments.items():
            if split == "val":
                parts[split].append(windows_of(joints, rec.fps, history))
                val_source.append(np.full(len(parts[split][-1][0]), i))
                continue
            for speed in speeds:
                # Played at `speed`, the same frames pass `speed` times as fast: fps x speed
                # (skipped where that would need upsampling below 10 Hz).
                if rec.fps * speed < RATE:
                    continue
                parts[split].append(windows_of(joints, rec.fps * speed, history))
                if mirror:
                    parts[split].append(windows_of(sd.mirror(joints), rec.fps * speed, history))
            while len(source) < len(parts["train"]):
                source.append(np.full(len(parts["train"][len(source)][0]), i))

    def cat(split: str, i: int) -> np.ndarray:
        return np.concatenate([p[i] for p in parts[split]], axis=0)

    names = [r.name for r in train]
    walk_names: list[str] = []
    if opts.walk_minutes > 0:
        # Walks from the training parts only: validation frames never reach training.
        srcs = walks.sources_of([r for r in train_parts if not r.name.startswith("lafan1/")])
        walk_names = [w.name for w in srcs]
        made = walks.synthetic_walks(srcs, opts.walk_minutes, opts.seed, opts.walk_hold)
        names.append("walks/")
        for rec in made:
            parts["train"].append(windows_of(rec.joints, rec.fps, history))
            if mirror:
                parts["train"].append(windows_of(sd.mirror(rec.joints), rec.fps, history))
        while len(source) < len(parts["train"]):
            source.append(np.full(len(parts["train"][len(source)][0]), len(names) - 1))
    data = Data(cat("train", 0), cat("train", 1), cat("val", 0), cat("val", 1), names, val_names, test)
    data.train_source = np.concatenate(source)
    data.val_source = np.concatenate(val_source)
    data.walk_names = walk_names
    return data


def permissive_names() -> list[str]:
    """Every permissive recording but the held-out test takes: the bundled default's training."""
    return [r.name for r in sd.list_recordings(permissive_only=True) if r.name not in PERMISSIVE_TEST]


def permissive(opts: Options = Options()) -> Data:
    return build(permissive_names(), list(PERMISSIVE_TEST), opts)


def selection(opts: Options = Options()) -> Data:
    """Choosing a recipe: `permissive` without the NEW_BODIES, which validate (with the in-body
    tails); LAFAN1 and the permissive test takes play no part."""
    names = [n for n in permissive_names() if n not in NEW_BODIES]
    return build(names, list(PERMISSIVE_TEST), opts, new_bodies=NEW_BODIES)


def lafan1_in_domain(opts: Options = Options()) -> Data:
    """LAFAN1 in-domain protocol: the permissive training data plus LAFAN1 `test` (its last 15 % held
    out for validation), tested on LAFAN1 `test2`. Weights made this way are CC BY-NC-ND: never ship them."""
    # Only the climbing take is held out here: the test set is LAFAN1 `test2`.
    held = PERMISSIVE_TEST[:1]
    names = [r.name for r in sd.list_recordings(permissive_only=True) if r.name not in held]
    return build([*names, LAFAN1[0]], [LAFAN1[1]], opts)


def h36m(opts: Options = Options(), path: str | None = None) -> Data:
    """The paper's Human3.6M protocol: train S1 S5 S6 S7 S8 (the last 15 % of each take held out for
    validation), test S9 S11, 10 Hz, 5 in / 20 out. `path` (or $STPOTR_H36M) is the user's
    VideoPose3D `data_3d_h36m.npz`; licence-gated, never shipped."""
    train, test = sd.split_h36m(sd.load_h36m(h36m_file(path)))
    return build_from(train, [r.name for r in test], opts)


def h36m_file(path: str | None) -> str:
    """`path`, else $STPOTR_H36M; a clear error when neither names the file."""
    path = path or os.environ.get("STPOTR_H36M")
    if not path:
        raise FileNotFoundError(
            "the h36m protocol needs data_3d_h36m.npz: pass --h36m PATH or set STPOTR_H36M"
        )
    return path


DATASETS = {
    "permissive": permissive,
    "selection": selection,
    "lafan1_in_domain": lafan1_in_domain,
    "h36m": h36m,
}


def user(path: str, opts: Options = Options()) -> Data:
    """Your own recordings (`stpotr.data.read_folder`: a folder or a file of BVH / C3D / npz), the
    last 15 % of each held out for validation: the data of a fine-tuning run."""
    return build_from(sd.read_folder(path), [], opts)


def load(name: str, opts: Options = Options(), h36m_path: str | None = None) -> Data:
    """A protocol's training data by name, or `user:PATH` for your own recordings."""
    if name.startswith("user:"):
        return user(name.removeprefix("user:"), opts)
    if name == "h36m":
        return h36m(opts, h36m_path)
    return DATASETS[name](opts)


def test_sets(name: str, h36m_path: str | None = None) -> list[tuple[str, list[sd.Recording]]]:
    """The held-out data of a protocol as (name, recordings) sets, each scored on its own.

    `cross_dataset` is the bundled default's protocol: trained on `permissive`, tested on LAFAN1.
    """
    if name == "h36m":
        return [("h36m/S9+S11", sd.split_h36m(sd.load_h36m(h36m_file(h36m_path)))[1])]
    if name == "lafan1_in_domain_val":  # choosing between recipes: the validation part, never test2
        rec = sd.load_recording(LAFAN1[0])
        part = sd.split_segments(rec, [1 - VAL_FRACTION, VAL_FRACTION])[1]
        return [(f"{LAFAN1[0]} (last {VAL_FRACTION:.0%}: validation)", [part])]
    names = {
        "permissive": PERMISSIVE_TEST,
        "cross_dataset": LAFAN1,
        "lafan1_in_domain": LAFAN1[1:],
    }
    if name not in names:
        raise ValueError(f"unknown protocol {name!r} (one of {sorted([*names, 'h36m'])})")
    return [(n, [sd.load_recording(n)]) for n in names[name]]


def synthetic_walk(rng: np.random.Generator, seconds: float, fps: float = 30.0) -> np.ndarray:
    """A crude procedural walker (T, 17, 3): for tests, never for shipped weights."""
    t = np.arange(int(seconds * fps)) / fps
    speed = 0.8 + 0.4 * np.sin(2 * np.pi * t / rng.uniform(4, 9) + rng.uniform(0, 6))
    yaw = np.cumsum(0.4 * np.sin(2 * np.pi * t / rng.uniform(3, 7) + rng.uniform(0, 6))) / fps
    pos = np.cumsum(np.stack([speed * np.cos(yaw), speed * np.sin(yaw)], -1), axis=0) / fps
    phase = 2 * np.pi * 1.8 * t
    body = np.array(
        [
            [0, 0, 0.9],
            [0, -0.1, 0.9],
            [0, -0.1, 0.5],
            [0, -0.1, 0.08],
            [0, 0.1, 0.9],
            [0, 0.1, 0.5],
            [0, 0.1, 0.08],
            [0, 0, 1.1],
            [0, 0, 1.35],
            [0.05, 0, 1.5],
            [0.05, 0, 1.62],
            [0, 0.18, 1.38],
            [0, 0.2, 1.1],
            [0.05, 0.2, 0.85],
            [0, -0.18, 1.38],
            [0, -0.2, 1.1],
            [0.05, -0.2, 0.85],
        ]
    )
    local = np.repeat(body[None], len(t), axis=0)
    swing = 0.25 * np.sin(phase)
    local[:, [2, 3], 0] += swing[:, None] * np.array([0.5, 1.0])
    local[:, [5, 6], 0] -= swing[:, None] * np.array([0.5, 1.0])
    local[:, [12, 13], 0] -= swing[:, None] * 0.5
    local[:, [15, 16], 0] += swing[:, None] * 0.5
    local[:, :, 2] += 0.02 * np.cos(2 * phase)[:, None]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    out = np.stack(
        [c * local[..., 0] - s * local[..., 1], s * local[..., 0] + c * local[..., 1], local[..., 2]], -1
    )
    out[..., :2] += pos[:, None, :]
    return out


def synthetic(seed: int, history: int = N_IN) -> Data:
    """Synthetic walkers split like real data: for the training tests (fast, no download)."""
    rng = np.random.default_rng(seed)
    train = [windows_of(synthetic_walk(rng, 20.0), 30.0, history) for _ in range(3)]
    val = [windows_of(synthetic_walk(rng, 8.0), 30.0, history)]
    tx, ty = (np.concatenate([w[i] for w in train]) for i in (0, 1))
    vx, vy = (np.concatenate([w[i] for w in val]) for i in (0, 1))
    return Data(tx, ty, vx, vy, ["synthetic/train"], ["synthetic/val"], [])
