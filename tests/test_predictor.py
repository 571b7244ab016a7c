"""The Python API: results, determinism (bitwise), equivariance, and bad input."""

from __future__ import annotations

from pathlib import Path
from typing import get_args

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import stpotr
from stpotr import _core
from stpotr.predictor import Precision
from training.reference import random_history

PRECISIONS = get_args(Precision)


N = stpotr.Predictor.load().history_frames  # the frames the bundled default reads


@pytest.fixture(scope="module")
def bundled() -> stpotr.Predictor:
    return stpotr.Predictor.load()


def test_bundled_model_loads_and_predicts(bundled: stpotr.Predictor, history: np.ndarray) -> None:
    meta = bundled.metadata
    assert meta["format"] == "stpotr"
    assert bundled.config["name"] == "small"
    p = bundled.predict(history[0])
    assert p.joints.shape == (20, 17, 3) and p.joints.dtype == np.float64
    assert p.trajectory.shape == (20, 3) and p.pose.shape == (20, 16, 3)
    np.testing.assert_array_equal(p.trajectory, p.joints[:, 0])
    np.testing.assert_array_equal(p.pose, p.joints[:, 1:] - p.joints[:, :1])
    np.testing.assert_allclose(p.times, np.arange(1, 21) / 10)
    batch = bundled.predict(history)
    assert batch.joints.shape == (6, 20, 17, 3)


def test_public_names_are_listed_and_resolve() -> None:
    # They are imported lazily: dir() and tab completion must still show them.
    for name in stpotr.__all__:
        assert name in dir(stpotr)
        assert getattr(stpotr, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'Predicter'"):
        stpotr.Predicter  # noqa: B018


def test_module_level_predict_uses_the_default(history: np.ndarray, bundled: stpotr.Predictor) -> None:
    a = stpotr.predict(history[0]).joints
    b = bundled.predict(history[0]).joints
    assert a.tobytes() == b.tobytes()


def test_float32_input_is_accepted(bundled: stpotr.Predictor, history: np.ndarray) -> None:
    h32 = history.astype(np.float32)
    a = bundled.predict(h32).joints
    b = bundled.predict(h32.astype(np.float64)).joints
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("precision", PRECISIONS)
def test_deterministic_across_calls_threads_and_batch_position(random_small: Path, precision: str) -> None:
    history = random_history(9, 5)
    one = stpotr.Predictor.load(random_small, threads=1, precision=precision)  # type: ignore[arg-type]
    ref = one.predict(history).joints
    assert one.predict(history).joints.tobytes() == ref.tobytes()
    for threads in (2, 3, 8):
        p = stpotr.Predictor.load(random_small, threads=threads, precision=precision)  # type: ignore[arg-type]
        assert p.predict(history).joints.tobytes() == ref.tobytes()
    for i in range(len(history)):
        alone = one.predict(history[i]).joints
        assert alone.tobytes() == ref[i].tobytes(), f"sample {i} differs alone vs in a batch"
    shuffled = one.predict(history[::-1].copy()).joints
    assert shuffled[::-1].tobytes() == ref.tobytes()


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@settings(max_examples=25, deadline=None)
@given(
    angle=st.floats(-np.pi, np.pi),
    shift=st.tuples(*[st.floats(-50.0, 50.0)] * 2, st.floats(-1.0, 1.0)),
    seed=st.integers(0, 1000),
)
def test_prediction_is_equivariant(angle: float, shift: tuple[float, float, float], seed: int) -> None:
    predictor = stpotr.Predictor.load()
    history = random_history(2, seed, N)
    r, t = rot_z(angle), np.array(shift)
    base = predictor.predict(history).joints
    moved = predictor.predict(history @ r.T + t).joints
    err = np.abs(moved - (base @ r.T + t)).max()
    assert err < 1e-4, f"equivariance error {err:.2e} m"


BAD_SHAPES = [
    (17, 3),
    (N - 1, 17, 3),
    (N, 16, 3),
    (N, 17, 2),
    (2, N + 1, 17, 3),
    (1, 1, N, 17, 3),
    (0, N, 17, 3),
]


@pytest.mark.parametrize("shape", BAD_SHAPES)
def test_wrong_shape_is_rejected(bundled: stpotr.Predictor, shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match="shape"):
        bundled.predict(np.zeros(shape))


@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.complex128, np.float16, object, bool])
def test_wrong_dtype_is_rejected(bundled: stpotr.Predictor, dtype: type) -> None:
    with pytest.raises(TypeError, match="dtype"):
        bundled.predict(np.zeros((N, 17, 3), dtype=dtype))


def test_non_array_input_is_rejected(bundled: stpotr.Predictor) -> None:
    with pytest.raises((TypeError, ValueError)):
        bundled.predict("not an array")  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_history_is_rejected(bundled: stpotr.Predictor, history: np.ndarray, value: float) -> None:
    bad = history.copy()
    bad[3, 2, 7, 1] = value
    with pytest.raises(ValueError, match=r"(?i)nan|infinite|finite") as info:
        bundled.predict(bad)
    assert "batch 3" in str(info.value) and "frame 2" in str(info.value) and "joint 7" in str(info.value)


def test_non_contiguous_input_is_handled(bundled: stpotr.Predictor, history: np.ndarray) -> None:
    strided = np.asfortranarray(history)
    assert bundled.predict(strided).joints.tobytes() == bundled.predict(history).joints.tobytes()


@pytest.mark.parametrize("args", [(), ("small.safetensors",), (Path("small.safetensors"),)])
def test_the_constructor_points_to_load(args: tuple[object, ...]) -> None:
    with pytest.raises(TypeError, match=r"Predictor\.load\(path\)"):
        stpotr.Predictor(*args)  # type: ignore[arg-type]


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nope.safetensors"):
        stpotr.Predictor.load(tmp_path / "nope.safetensors")


def test_directory_instead_of_file(tmp_path: Path) -> None:
    with pytest.raises(OSError):
        stpotr.Predictor.load(tmp_path)


@pytest.mark.parametrize("keep", [0, 7, 100, 0.5, 0.999])
def test_truncated_file(tmp_path: Path, random_small: Path, keep: float) -> None:
    data = random_small.read_bytes()
    n = int(len(data) * keep) if isinstance(keep, float) else keep
    bad = tmp_path / "truncated.safetensors"
    bad.write_bytes(data[:n])
    assert stpotr.WeightsError is _core.WeightsError and issubclass(stpotr.WeightsError, ValueError)
    with pytest.raises(stpotr.WeightsError):
        stpotr.Predictor.load(bad)


def test_garbage_and_hostile_headers(tmp_path: Path) -> None:
    cases = {
        "garbage": b"\x00\x01 definitely not safetensors" * 10,
        "huge_header_len": (2**62).to_bytes(8, "little") + b"{}",
        "header_not_json": (5).to_bytes(8, "little") + b"{nope",
        "huge_shape": _header({"t": {"dtype": "F32", "shape": [2**40, 2**40], "data_offsets": [0, 4]}})
        + b"\0" * 4,
    }
    for name, data in cases.items():
        path = tmp_path / f"{name}.safetensors"
        path.write_bytes(data)
        with pytest.raises(_core.WeightsError):
            stpotr.Predictor.load(path)


def _header(obj: dict[str, object]) -> bytes:
    import json

    text = json.dumps(obj).encode()
    return len(text).to_bytes(8, "little") + text


def test_mismatched_tensor_is_named(tmp_path: Path) -> None:
    import torch
    from safetensors import safe_open
    from safetensors.torch import load_file, save_file

    from stpotr.train import export
    from stpotr.train.model import SMALL
    from training.reference import random_model, random_stats

    path = export.save(random_model(SMALL, 1), random_stats(1), tmp_path / "ok.safetensors")
    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata()
    tensors = load_file(str(path))
    name = "traj.decoder.1.ffn.up.weight"

    reshaped = dict(tensors)
    reshaped[name] = torch.zeros(3, 3)
    save_file(reshaped, str(tmp_path / "reshaped.safetensors"), metadata=meta)
    export.seal(tmp_path / "reshaped.safetensors")  # refused for the change, not the digest
    with pytest.raises(_core.WeightsError, match=name.replace(".", r"\.")):
        stpotr.Predictor.load(tmp_path / "reshaped.safetensors")

    missing = {k: v for k, v in tensors.items() if k != name}
    save_file(missing, str(tmp_path / "missing.safetensors"), metadata=meta)
    export.seal(tmp_path / "missing.safetensors")
    with pytest.raises(_core.WeightsError, match=name.replace(".", r"\.")):
        stpotr.Predictor.load(tmp_path / "missing.safetensors")

    half = dict(tensors)
    half[name] = tensors[name].half()
    save_file(half, str(tmp_path / "f16.safetensors"), metadata=meta)
    export.seal(tmp_path / "f16.safetensors")
    with pytest.raises(_core.WeightsError, match=name.replace(".", r"\.")):
        stpotr.Predictor.load(tmp_path / "f16.safetensors")

    nan = dict(tensors)
    nan[name] = tensors[name].clone()
    nan[name][0, 0] = float("nan")
    save_file(nan, str(tmp_path / "nan.safetensors"), metadata=meta)
    export.seal(tmp_path / "nan.safetensors")
    with pytest.raises(_core.WeightsError, match=name.replace(".", r"\.")):
        stpotr.Predictor.load(tmp_path / "nan.safetensors")

    save_file(tensors, str(tmp_path / "nometa.safetensors"))
    with pytest.raises(_core.WeightsError, match="metadata|format"):
        stpotr.Predictor.load(tmp_path / "nometa.safetensors")


@pytest.mark.parametrize("threads", [0, -1, 1.5, True])
def test_bad_thread_count(threads: object) -> None:
    with pytest.raises(ValueError, match="threads"):
        stpotr.Predictor.load(threads=threads)  # type: ignore[arg-type]


def test_reduced_precision_weights_move_the_prediction_by_their_rounding(history: np.ndarray) -> None:
    f32 = stpotr.Predictor.load()
    assert f32.precision == "f32" and stpotr.Predictor.load(precision="f32").predict(
        history
    ).joints.tobytes() == (f32.predict(history).joints.tobytes())
    ref = f32.predict(history).joints
    # float16 keeps 11 significant bits, bfloat16 8, int8 127 steps per column: the bundled model
    # moves by well under a millimetre, a few millimetres and about a centimetre
    # (docs/results/precision.md measures every held-out window).
    assert set(PRECISIONS) == {"f32", "f16", "bf16", "int8"}
    for precision, bound in (("f16", 1e-3), ("bf16", 1e-2), ("int8", 3e-2)):
        p = stpotr.Predictor.load(precision=precision)  # type: ignore[arg-type]
        assert p.precision == precision and precision in repr(p)
        dev = np.linalg.norm(p.predict(history).joints - ref, axis=-1)
        assert 0.0 < dev.max() < bound, (precision, dev.max())
    with pytest.raises(ValueError, match="precision must be"):
        stpotr.Predictor.load(precision="f64")  # type: ignore[arg-type]


def test_float16_refuses_weights_beyond_its_range(tmp_path: Path, random_small: Path) -> None:
    from safetensors import safe_open
    from safetensors.numpy import load_file, save_file

    from stpotr.train import export

    tensors = load_file(str(random_small))
    with safe_open(str(random_small), "np") as f:
        meta = f.metadata()
    name = next(n for n in tensors if n.endswith("ffn.up.weight"))
    tensors[name] = tensors[name].copy()
    tensors[name].flat[3] = 1e5
    path = tmp_path / "big.safetensors"
    save_file(tensors, str(path), metadata=meta)
    export.seal(path)
    with pytest.raises(stpotr.WeightsError, match="beyond the range of f16"):
        stpotr.Predictor.load(path, precision="f16")
    assert stpotr.Predictor.load(path, precision="bf16").precision == "bf16"


def test_from_bytes_matches_load(random_small: Path) -> None:
    history = random_history(6, 123)
    a = _core.Model.from_bytes(random_small.read_bytes()).predict(history)
    b = _core.Model.load(str(random_small)).predict(history)
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("threads", [1, 2])
def test_shared_between_python_threads(random_small: Path, threads: int) -> None:
    """`predict` releases the GIL and the model is shared: concurrent calls give the sequential
    bits, also when each call itself runs on the worker pool."""
    from concurrent.futures import ThreadPoolExecutor

    predictor = stpotr.Predictor.load(random_small, threads=threads)
    histories = [random_history(3, seed) for seed in range(16)]
    one = stpotr.Predictor.load(random_small)
    expected = [one.predict(h).joints.tobytes() for h in histories]
    with ThreadPoolExecutor(max_workers=4) as pool:
        got = list(pool.map(lambda h: predictor.predict(h).joints.tobytes(), histories))
    assert got == expected


def test_every_simd_kernel_path_gives_the_same_bits(tmp_path: Path) -> None:
    # The path is fixed per process, so each runs in its own; every kernel (products, softmax,
    # LayerNorm, tanh, adjacency) is on the path, so this covers the whole forward pass. (The
    # portable path of an x86-64 build multiplies and adds separately: deterministic, but other
    # bits; `kernels::tests` checks it against its own definition.)
    import os
    import subprocess
    import sys

    np.save(tmp_path / "h.npy", random_history(7, 11, N))
    script = (
        "import sys, numpy as np, stpotr; from stpotr import _core\n"
        f"h = np.load({str(tmp_path / 'h.npy')!r})\n"
        "load = stpotr.Predictor.load\n"
        f"p = np.stack([load(precision=q).predict(h).joints for q in {PRECISIONS!r}])\n"
        "np.save(sys.argv[1], p); print(_core.kernels())\n"
    )
    outs = {}
    for name in ("portable", "avx2", "avx512"):
        out = tmp_path / f"{name}.npy"
        env = {**os.environ, "STPOTR_KERNELS": name}
        r = subprocess.run([sys.executable, "-c", script, str(out)], env=env, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        outs[r.stdout.strip()] = np.load(out)
    assert "portable" in outs  # the variable is honoured
    simd = [v for k, v in outs.items() if k != "portable"]
    if len(simd) < 2:
        pytest.skip(f"one SIMD path on this CPU: {sorted(outs)}")
    assert simd[0].tobytes() == simd[1].tobytes()
