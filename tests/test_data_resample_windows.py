"""10 Hz phase resampling, windows, and splits that never share source frames."""

from __future__ import annotations

import numpy as np
import pytest

from stpotr.data.motion import Recording
from stpotr.data.resample import phase_count, resample_phases
from stpotr.data.windows import make_windows, recording_windows, split_segments


def ramp(n: int) -> np.ndarray:
    """(n, 17, 3) whose every value is the frame index: windows then name their source frames."""
    return np.broadcast_to(np.arange(n, dtype=np.float64)[:, None, None], (n, 17, 3)).copy()


def recording(n: int, fps: float) -> Recording:
    return Recording(name="r", fps=fps, joints=ramp(n), licence="x", source="y", permissive=True)


def test_30_fps_gives_exactly_the_three_decimated_sequences() -> None:
    phases = resample_phases(ramp(31), 30.0)
    assert len(phases) == 3
    np.testing.assert_array_equal(phases[0][:, 0, 0], np.arange(0, 31, 3))
    np.testing.assert_array_equal(phases[1][:, 0, 0], np.arange(1, 31, 3))
    np.testing.assert_array_equal(phases[2][:, 0, 0], np.arange(2, 31, 3))


@pytest.mark.parametrize(
    ("fps", "count"), [(10.0, 1), (30.0, 3), (1 / 0.033333, 3), (100.0, 10), (120.0, 12)]
)
def test_integer_rate_ratios_give_one_phase_per_source_frame(fps: float, count: int) -> None:
    assert phase_count(fps) == count
    assert len(resample_phases(ramp(200), fps)) == count


@pytest.mark.parametrize(("fps", "count"), [(16.0, 2), (24.0, 3), (25.0, 3)])
def test_non_integer_ratios_interpolate_a_linear_signal_exactly(fps: float, count: int) -> None:
    n = 97
    t = np.arange(n) / fps
    signal = (2.5 * t - 1.0)[:, None, None] * np.ones((1, 17, 3))
    phases = resample_phases(signal, fps)
    assert len(phases) == count
    for p, seq in enumerate(phases):
        t0 = p / (count * 10.0)
        times = t0 + np.arange(seq.shape[0]) / 10.0
        assert times[-1] <= t[-1] + 1e-9 and times[-1] + 0.1 > t[-1] - 1e-9  # covers the whole take
        np.testing.assert_allclose(seq[:, 0, 0], 2.5 * times - 1.0, atol=1e-12)


def test_upsampling_is_refused() -> None:
    with pytest.raises(ValueError, match="cannot resample"):
        phase_count(5.0)


def test_make_windows_shapes_and_contents() -> None:
    x, y = make_windows([ramp(30)])
    assert x.shape == (6, 5, 17, 3) and y.shape == (6, 20, 17, 3) and x.dtype == np.float64
    np.testing.assert_array_equal(x[:, 0, 0, 0], np.arange(6))
    np.testing.assert_array_equal(y[:, -1, 0, 0], np.arange(6) + 24)
    np.testing.assert_array_equal(y[:, 0, 0, 0], x[:, -1, 0, 0] + 1)  # the future follows the past
    xs, _ = make_windows([ramp(30)], stride=2)
    np.testing.assert_array_equal(xs[:, 0, 0, 0], [0, 2, 4])


def test_windows_never_cross_sequences_and_short_ones_give_none() -> None:
    a, b = ramp(26), ramp(24) + 1000
    x, y = make_windows([a, b])
    assert x.shape[0] == 2  # 26 - 25 + 1; b is too short
    assert (y < 1000).all()
    x0, y0 = make_windows([ramp(10)])
    assert x0.shape == (0, 5, 17, 3) and y0.shape == (0, 20, 17, 3)
    with pytest.raises(ValueError, match="must be"):
        make_windows([np.zeros((30, 16, 3))])


def test_split_segments_are_contiguous_and_cover_the_recording() -> None:
    parts = split_segments(recording(100, 30.0), [0.7, 0.15, 0.15])
    assert [p.num_frames for p in parts] == [70, 15, 15]
    assert [p.name for p in parts] == ["r#0", "r#1", "r#2"]
    np.testing.assert_array_equal(np.concatenate([p.joints for p in parts]), ramp(100))
    with pytest.raises(ValueError, match="positive"):
        split_segments(recording(10, 30.0), [1.0, 0.0])


@pytest.mark.parametrize("fps", [30.0, 24.0])
def test_train_and_validation_windows_share_no_source_frame(fps: float) -> None:
    train, val = split_segments(recording(600, fps), [0.8, 0.2])
    xt, yt = recording_windows([train])
    xv, yv = recording_windows([val])
    assert xt.shape[0] > 0 and xv.shape[0] > 0
    # Values are (interpolated) source frame indices; a frame is "used" by both neighbours of a value.
    used_train = np.concatenate([xt.ravel(), yt.ravel()])
    used_val = np.concatenate([xv.ravel(), yv.ravel()])
    train_frames = set(np.floor(used_train).astype(int)) | set(np.ceil(used_train).astype(int))
    val_frames = set(np.floor(used_val).astype(int)) | set(np.ceil(used_val).astype(int))
    assert not train_frames & val_frames
    assert max(train_frames) < min(val_frames)
