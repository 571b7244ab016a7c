"""stpotr.Tracker: a stream at any rate in, the model's history out (the core's own tests are in
src/tracker.rs)."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import stpotr
from stpotr.skeleton import DT

N = stpotr.Predictor.load().history_frames  # the frames the bundled default reads


def walker(t: np.ndarray, seed: int = 0) -> np.ndarray:
    """(T, 17, 3): a body swaying as it walks at 1.3 m/s along a gentle curve (smooth in t)."""
    rng = np.random.default_rng(seed)
    rest = rng.normal(scale=0.25, size=(17, 3)) + [0.0, 0.0, 1.0]
    rest[0] = [0.0, 0.0, 0.9]
    phase = rng.uniform(0, 2 * np.pi, size=(17, 3))
    t = np.asarray(t)[:, None, None]
    sway = 0.05 * np.sin(2 * np.pi * 1.8 * t + phase)
    path = np.concatenate([1.3 * t, 0.1 * t**2, 0 * t], axis=-1)
    return rest + sway + path


def test_a_10_hz_stream_gives_the_same_bits_as_predict() -> None:
    for start in (0.0, 1.7e9):  # a monotonic clock and a UNIX timestamp
        tracker = stpotr.Tracker()
        times = start + np.arange(N + 7) * DT
        frames = walker(times - start)
        for t, f in zip(times, frames, strict=True):
            tracker.push(float(t), f)
        np.testing.assert_array_equal(tracker.history(), frames[-N:])
        assert np.array_equal(tracker.predict().joints, stpotr.predict(frames[-N:]).joints)


def test_a_30_hz_jittered_stream_with_drops_resamples_to_the_grid() -> None:
    rng = np.random.default_rng(1)
    tracker = stpotr.Tracker()
    t, pushed = 3.0, 0
    while t < 5.0:
        if rng.random() >= 0.05:  # 5 % dropped
            tracker.push(t, walker(np.array([t - 3.0]))[0])
            pushed += 1
        t += 1 / 30 + rng.uniform(-0.005, 0.005)
    newest = tracker.last_time
    assert newest is not None and tracker.ready and tracker.restarts == 0
    grid = newest - 3.0 - DT * np.arange(N - 1, -1, -1)
    clean = walker(grid)
    # Linear interpolation of a smooth motion between frames <= 1/15 s apart: millimetres.
    err = np.abs(tracker.history() - clean).max()
    assert err < 0.005, err
    dp = np.abs(tracker.predict().joints - stpotr.predict(clean).joints).max()
    assert dp < 0.05, dp
    assert len(tracker) < 4 * N  # old frames are dropped as they leave the window (30 Hz: ~3 N)


def test_bad_streams_raise_value_errors_that_say_why() -> None:
    tracker = stpotr.Tracker()
    f = walker(np.array([0.0]))[0]
    tracker.push(1.0, f)
    with pytest.raises(ValueError, match="must increase"):
        tracker.push(1.0, f)
    with pytest.raises(ValueError, match="not finite"):
        tracker.push(float("nan"), f)
    with pytest.raises(ValueError, match=r"shape \(17, 3\)") as bad_shape:
        tracker.push(1.1, f[:16])
    assert not isinstance(bad_shape.value, stpotr.FrameRefused)  # malformed is not refused
    with pytest.raises(ValueError, match="real numeric"):
        tracker.push(1.1, f.astype(complex))
    with pytest.raises(ValueError, match=r"confidence must have shape \(17,\)"):
        tracker.push(1.1, f, np.ones(3))
    with pytest.raises(ValueError, match="not ready"):
        tracker.history()
    with pytest.raises(ValueError, match="max_gap"):
        stpotr.TrackerConfig(max_gap=-1.0)
    with pytest.raises(ValueError, match="max_missing"):
        stpotr.TrackerConfig(max_missing=-1)
    assert len(tracker) == 1
    # A gap longer than max_gap restarts, and says so.
    pushed = tracker.push(1.0 + tracker.config.max_gap + 0.01, f)
    assert pushed.restarted and tracker.restarts == 1 and len(tracker) == 1


def test_missing_joints_are_filled_and_refusals_are_the_documented_ones() -> None:
    tracker = stpotr.Tracker()
    times = np.arange(N + 3) * DT
    frames = walker(times)
    for k, (t, f) in enumerate(zip(times, frames, strict=True)):
        g = f.copy()
        if k >= 4:
            g[13] = np.nan  # the left wrist vanishes behind the body
        conf = np.ones(17)
        conf[16] = 0.1 if k >= 5 else 1.0  # the right wrist is unsure
        assert tracker.push(float(t), g, conf).filled == (k >= 4) + (k >= 5)
    h = tracker.history()
    assert np.isfinite(h).all()
    # Held from the last sighting, moved with the hip: close to where the wrist really is.
    assert np.abs(h[-1, 13] - frames[-1, 13]).max() < 0.15
    hip_gone = frames[-1].copy()
    hip_gone[[0, 1]] = np.nan
    with pytest.raises(stpotr.FrameRefused, match="hip is missing"):
        tracker.push(float(times[-1]) + DT, hip_gone)
    legs_and_arm = frames[-1].copy()
    legs_and_arm[[1, 2, 3, 4, 5, 6, 11, 12, 13]] = np.nan
    with pytest.raises(stpotr.FrameRefused, match="9 joints missing"):
        tracker.push(float(times[-1]) + 2 * DT, legs_and_arm)
    assert issubclass(stpotr.FrameRefused, ValueError)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.booleans(), min_size=17, max_size=17), min_size=N + 1, max_size=N + 1))
def test_any_missing_pattern_predicts_finite_or_is_a_documented_refusal(masks: list[list[bool]]) -> None:
    tracker = stpotr.Tracker()
    frames = walker(np.arange(N + 1) * DT)
    for k, mask in enumerate(masks):
        f = frames[k].copy()
        f[np.asarray(mask)] = np.nan
        try:
            tracker.push(k * DT, f)
        except stpotr.FrameRefused as e:
            assert "hip is missing" in str(e) or "joints missing" in str(e), e
    if tracker.ready:
        assert np.isfinite(tracker.predict().joints).all()


def test_threads_can_share_a_tracker() -> None:
    tracker = stpotr.Tracker()
    frames = walker(np.arange(400) * 0.01)
    lock = threading.Lock()
    clock = iter(range(400))
    errors: list[Exception] = []

    def feed() -> None:
        for _ in range(100):
            with lock:  # one clock for all threads: times still increase
                k = next(clock)
                tracker.push(k * 0.01, frames[k])
            if tracker.ready:
                try:
                    tracker.predict()
                except ValueError as e:  # pragma: no cover - would be a bug
                    errors.append(e)

    threads = [threading.Thread(target=feed) for _ in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors and tracker.ready and tracker.last_time == pytest.approx(3.99)
