"""Property test over the Python API's inputs: any shape, dtype, byte order, strides and magnitude
gives a finite prediction equal to that of the contiguous float64 copy, or a documented exception
(ValueError for shapes and values, and for predictions no person could follow; TypeError for
dtypes)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import stpotr
from stpotr import _core

PREDICTOR = stpotr.Predictor.load()

DTYPES = ["<f8", ">f8", "<f4", ">f4", "<f2", "<i8", "<c16", "?", "O"]


@st.composite
def histories(draw: st.DrawFn) -> np.ndarray:
    batch = draw(st.sampled_from([None, 1, 3]))
    n = PREDICTOR.history_frames
    frames = draw(st.sampled_from([n, n, n, n - 1, n + 1]))
    joints = draw(st.sampled_from([17, 17, 17, 16]))
    shape = (frames, joints, 3) if batch is None else (batch, frames, joints, 3)
    # Centimetres and decimetres of jitter: histories a person could make, whose predictions are
    # returned; from metres on the hips jump faster than any person and most are refused.
    scale = draw(st.sampled_from([0.01, 0.01, 0.1, 0.1, 1.0, 1e3, 1e8, 1e10, 1e37]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    x = rng.normal(size=shape) * scale
    if draw(st.booleans()):
        x.flat[draw(st.integers(0, x.size - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    dtype = draw(st.sampled_from(DTYPES))
    with np.errstate(all="ignore"):
        x = x.astype(dtype)
    layout = draw(st.sampled_from(["c", "f", "strided", "reversed"]))
    if layout == "f":
        x = np.asfortranarray(x)
    elif layout == "strided":
        x = np.repeat(x, 2, axis=-1)[..., ::2]
    elif layout == "reversed":
        x = x[..., ::-1].copy()[..., ::-1]
    return x


def valid(x: np.ndarray) -> bool:
    if x.dtype.kind != "f" or x.dtype.itemsize not in (4, 8):
        return False
    if x.shape[-3:] != (PREDICTOR.history_frames, 17, 3) or x.ndim not in (3, 4):
        return False
    with np.errstate(all="ignore"):
        v = x.astype(np.float64)
    return bool(np.isfinite(v).all() and (np.abs(v) <= _core.MAX_COORDINATE).all())


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(histories())
def test_predict_is_exact_finite_or_a_documented_error(x: np.ndarray) -> None:
    try:
        got = PREDICTOR.predict(x).joints
    except TypeError:
        assert x.dtype.kind != "f" or x.dtype.itemsize not in (4, 8)
        return
    except ValueError as e:
        # A valid history may still be one no person made (hips a metre apart from frame to frame
        # at scale 1, kilometres beyond): its prediction is refused as not finite, or as moving the
        # hip faster than any person.
        refused = "not finite" in str(e) or "farther than a person can move" in str(e)
        assert not valid(x) or refused, (x.dtype, x.shape, str(e))
        if valid(x):  # refused like the contiguous float64 copy, word for word
            with pytest.raises(ValueError) as again:
                PREDICTOR.predict(np.ascontiguousarray(x, dtype=np.float64))
            assert str(again.value) == str(e)
        return
    assert valid(x)
    assert np.isfinite(got).all()
    reference = PREDICTOR.predict(np.ascontiguousarray(x, dtype=np.float64)).joints
    assert got.tobytes() == reference.tobytes()
