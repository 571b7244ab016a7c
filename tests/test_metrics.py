from __future__ import annotations

import numpy as np
import pytest

from stpotr import metrics


def test_baselines_are_exact_on_their_own_motion() -> None:
    rng = np.random.default_rng(0)
    start, vel = rng.normal(size=(17, 3)), rng.normal(size=(17, 3)) * 0.1
    t = np.arange(25, dtype=np.float64)[:, None, None]
    motion = start + t * vel
    x, y = motion[:5], motion[5:]
    cv = metrics.summarise(metrics.constant_velocity(x[None]), y[None])
    assert cv["trajectory_ade"] < 1e-12 and cv["pose_ade"] < 1e-12
    still = np.repeat(start[None], 25, axis=0)
    zv = metrics.summarise(metrics.zero_velocity(still[None, :5]), still[None, 5:])
    assert zv["trajectory_fde"] == 0 and zv["pose_mpjpe_ade"] == 0


def test_error_definitions() -> None:
    true = np.zeros((1, 20, 17, 3))
    pred = true.copy()
    pred[..., 0, 0] += 1.0  # hip moved 1 m in x: trajectory error 1, every pose joint off by 1 in x
    e = metrics.summarise(pred, true)
    assert np.isclose(e["trajectory_ade"], 1.0) and np.isclose(e["trajectory_at_2s"], 1.0)
    assert np.isclose(e["pose_mpjpe_ade"], 1.0)
    assert np.isclose(e["pose_ade"], 4.0)  # the 48-value norm: sqrt(16) = 4x the per-joint error


def test_errors_that_grow_over_the_horizon() -> None:
    """ADE is the mean over the 20 frames, FDE the last frame, @h the frame h seconds ahead: an
    error that differs per frame tells them apart (an off-by-one or a swapped index fails)."""
    true = np.zeros((2, 20, 17, 3))
    pred = true.copy()
    hip = 0.1 * (np.arange(20) + 1.0)  # 0.1 m at 0.1 s ... 2.0 m at 2 s
    pred[:, :, 0, 0] = hip[None]
    pred[:, :, 1:, 1] = (0.05 * np.arange(20) ** 2)[None, :, None]  # the pose only: hip-relative
    e = metrics.summarise(pred, true)
    assert np.isclose(e["trajectory_ade"], hip.mean()) and np.isclose(e["trajectory_fde"], 2.0)
    for h in metrics.HORIZONS_S:
        assert np.isclose(e[f"trajectory_at_{h:g}s"], hip[round(h * 10) - 1])
    # pose: joints 1..16 are off by (0.05 k^2 in y) - (the hip's x offset), relative to the hip
    per_joint = np.sqrt(hip**2 + (0.05 * np.arange(20) ** 2) ** 2)
    assert np.isclose(e["pose_mpjpe_ade"], per_joint.mean()) and np.isclose(e["pose_fde"], 4 * per_joint[-1])
    assert np.isclose(e["pose_at_0.5s"], 4 * per_joint[4])


def test_fitted_and_damped_baselines() -> None:
    rng = np.random.default_rng(1)
    start, vel = rng.normal(size=(17, 3)), rng.normal(size=(17, 3)) * 0.1
    t = np.arange(25, dtype=np.float64)[:, None, None]
    motion = (start + t * vel)[None]
    x, y = motion[:, :5], motion[:, 5:]
    # Linear motion: the fitted velocity is exact; so is the undamped prior but for the hip's
    # height, which it holds (a gait's bob does not extrapolate).
    assert np.abs(metrics.fitted_velocity(x) - y).max() < 1e-12
    d = metrics.damped_velocity(x, 20, 1.0, 1.0, 5)
    assert np.abs((d - y)[..., :2]).max() < 1e-12
    assert np.allclose(d[..., 0, 2], x[:, -1:, 0, 2])
    # Decay 0 holds everything; decay 0.5 travels 1 - 0.5^k frames of velocity by frame k.
    assert np.abs(metrics.damped_velocity(x, 20, 0.0, 0.0, 2) - metrics.zero_velocity(x)).max() < 1e-12
    half = metrics.damped_velocity(x, 20, 0.5, 0.5, 2)
    gain = 1 - 0.5 ** np.arange(1, 21)
    expected = x[:, -1:, 0, 0] + gain * vel[0, 0]
    assert np.allclose(half[:, :, 0, 0], expected)
    # walking: the hip moved >= 0.5 m/s over the observed frames
    slow, fast = motion.copy(), motion.copy()
    slow[..., :2] = 0.0
    fast[..., 0] = t[:, 0, 0][None, :, None] * 0.06  # 0.6 m/s
    assert list(metrics.walking(np.concatenate([slow, fast])[:, :5])) == [False, True]
    # ... judged on the last WALKING_FRAMES frames whatever the history: a walker who stood still
    # before them is walking, one who stopped within them is not.
    both = np.concatenate([slow, fast])
    started = np.concatenate([slow[:, :5], fast[:, :5] - fast[:, :1]], axis=1)
    stopped = np.concatenate([fast[:, :5], np.repeat(fast[:, 4:5], 5, axis=1)], axis=1)
    assert metrics.WALKING_FRAMES == 5 and both.shape[1] >= 10
    assert list(metrics.walking(np.concatenate([started, stopped]))) == [True, False]


def test_velocity_blend_holds_the_simple_baselines_as_special_cases() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(0, 0.3, (6, 5, 17, 3))
    x[..., 0, 2] = 1.0  # the hip at one height: the blend moves it on the ground plane only
    n = 20
    steps = np.arange(1.0, n + 1)
    zero = {t: np.zeros(n) for t in metrics.BLEND_TERMS}
    np.testing.assert_array_equal(metrics.velocity_blend(x, n, **zero), metrics.zero_velocity(x, n))
    cv = {**zero, "pose_last": steps, "hip_last": steps}
    np.testing.assert_allclose(
        metrics.velocity_blend(x, n, **cv), metrics.constant_velocity(x, n), atol=1e-12
    )
    fit = {**zero, "pose_fit": steps, "hip_fit": steps}
    np.testing.assert_allclose(metrics.velocity_blend(x, n, **fit), metrics.fitted_velocity(x, n), atol=1e-12)
    # Halving the hip's gains halves its travel and leaves the pose alone.
    half = metrics.velocity_blend(x, n, **{**cv, "hip_last": steps / 2})
    full = metrics.velocity_blend(x, n, **cv)
    hip0 = x[:, -1:, 0]
    np.testing.assert_allclose(half[:, :, 0] - hip0, (full[:, :, 0] - hip0) / 2, atol=1e-12)
    np.testing.assert_allclose(half - half[:, :, :1], full - full[:, :, :1], atol=1e-12)
    with pytest.raises(ValueError, match="needs the gains"):
        metrics.velocity_blend(x, n, pose_last=steps)
    with pytest.raises(ValueError, match="must have 20 values"):
        metrics.velocity_blend(x, n, **{**zero, "hip_fit": steps[:3]})


def test_the_blends_vertical_term_carries_the_hips_last_vertical_velocity() -> None:
    """With the optional `hip_vertical` term at (k + 1) beside `hip_last`, the blend's hip is
    constant velocity's in all three axes (without it, the hip's height is held)."""
    rng = np.random.default_rng(4)
    x = rng.normal(0, 0.3, (6, 5, 17, 3))
    n = 20
    steps = np.arange(1.0, n + 1)
    cv = {**{t: np.zeros(n) for t in metrics.BLEND_TERMS}, "pose_last": steps, "hip_last": steps}
    with_vertical = metrics.velocity_blend(x, n, **cv, hip_vertical=steps)
    np.testing.assert_allclose(with_vertical, metrics.constant_velocity(x, n), atol=1e-12)
    ground = metrics.velocity_blend(x, n, **cv)
    np.testing.assert_allclose(ground[:, :, 0, 2], np.broadcast_to(x[:, -1:, 0, 2], (6, n)), atol=1e-12)
    with pytest.raises(ValueError, match="must have 20 values"):
        metrics.velocity_blend(x, n, **cv, hip_vertical=steps[:3])


def _turned(joints: np.ndarray, degrees: np.ndarray | float) -> np.ndarray:
    """`joints` (..., 17, 3) turned about the vertical through each frame's hip by `degrees`."""
    a = np.radians(np.broadcast_to(degrees, joints.shape[:-2]))[..., None]
    hip = joints[..., :1, :]
    d = joints - hip
    out = joints.copy()
    out[..., 0] = hip[..., 0] + np.cos(a) * d[..., 0] - np.sin(a) * d[..., 1]
    out[..., 1] = hip[..., 1] + np.sin(a) * d[..., 0] + np.cos(a) * d[..., 1]
    return out


def _walker(seconds: float = 3.0) -> np.ndarray:
    from stpotr.train.dataset import synthetic_walk

    return synthetic_walk(np.random.default_rng(5), seconds, fps=10.0)


def test_facing_is_the_goals_hip_line_heading() -> None:
    from stpotr import follow

    frames = _turned(_walker()[:8], np.array([0.0, 45.0, 90.0, 135.0, 179.0, -179.0, -90.0, 200.0]))
    h = metrics.facing(frames)
    assert h.shape == (8,)
    for i, frame in enumerate(frames):
        assert metrics.angle_error(h[i], follow.heading(frame)) < 1e-9
        assert metrics.angle_error(h[i], follow.heading(frames, i)) < 1e-9
    # a person facing +x has the left hip at +y
    body = np.zeros((17, 3))
    body[4, 1], body[1, 1] = 0.1, -0.1
    assert metrics.facing(body) == 0.0


def test_facing_error_of_a_turned_body_is_the_turn() -> None:
    true = _walker()[None, 10:30]
    e = metrics.summarise(true, true)
    assert e["facing_mean"] == 0.0 and e["facing_at_2s"] == 0.0
    for turn, expected in ((10.0, 10.0), (-30.0, 30.0), (179.0, 179.0), (180.0, 180.0), (190.0, 170.0)):
        err = metrics.facing_error(_turned(true, turn), true)
        np.testing.assert_allclose(err, expected, atol=1e-9)
        assert err.shape == (1, 20)
    # Across the +-180 seam: a body facing 175 degrees predicted at -175 is 10 degrees off.
    base = _turned(true, 175.0 - np.degrees(metrics.facing(true)))
    np.testing.assert_allclose(np.degrees(metrics.facing(base)), 175.0, atol=1e-9)
    np.testing.assert_allclose(metrics.facing_error(_turned(base, 10.0), base), 10.0, atol=1e-9)
    np.testing.assert_allclose(metrics.facing_error(base, _turned(base, 10.0)), 10.0, atol=1e-9)
    # Per frame, as the summary's horizons read it: a turn growing 3 degrees a frame.
    grow = 3.0 * (np.arange(20) + 1)
    s = metrics.summarise(_turned(true, grow), true)
    assert np.isclose(s["facing_at_0.5s"], 15.0) and np.isclose(s["facing_at_1s"], 30.0)
    assert np.isclose(s["facing_at_2s"], 60.0) and np.isclose(s["facing_mean"], grow.mean())
    # A turn about the hip moves no hip: the trajectory error stays 0; the existing keys are the same.
    assert s["trajectory_ade"] < 1e-12
    assert "facing_fde" not in s and "facing_ade" not in s


def test_turning_picks_the_windows_whose_true_facing_leaves_the_last_observed_by_30_degrees() -> None:
    # A body walking straight at 1 m/s, facing +x; each window turns it about its hip per frame.
    body = _walker()[0] - _walker()[0, :1] * np.array([1.0, 1.0, 0.0])
    body = _turned(body, -np.degrees(metrics.facing(body)))
    walk = body + (np.arange(25) * 0.1)[:, None, None] * np.array([1.0, 0.0, 0.0])
    k = np.arange(1, 21) / 20  # the future frames' share of the horizon
    turns = {
        "straight": 0 * k,
        "29 to the left": 29 * k,
        "31 to the left": 31 * k,
        "40 to the right": -40 * k,
        "45 and back": 45 * np.sin(np.pi * k),  # the net change is 0, the largest 45
        "turned 60 before the window": 0 * k,
    }
    x = np.repeat(walk[None, :5], len(turns), axis=0)
    y = np.stack([_turned(walk[5:], t) for t in turns.values()])
    x[-1] = _turned(x[-1], np.array([60.0, 45.0, 30.0, 15.0, 0.0]))  # a turn in the history only
    picked = metrics.turning(x, y)
    chosen = [n for n, p in zip(turns, picked, strict=True) if p]
    assert chosen == ["31 to the left", "40 to the right", "45 and back"]
    assert list(metrics.slices(x, y)["turning"]) == list(picked)
    assert set(metrics.slices(x)) == {"all", "walking"}  # without the future, no turning slice


def test_hold_heading_is_zero_velocitys_facing_and_exact_on_a_straight_walk() -> None:
    rng = np.random.default_rng(6)
    body = rng.normal(0, 0.2, (17, 3))
    t = np.arange(25, dtype=np.float64)[:, None, None]
    straight = (body + t * np.array([0.1, 0.05, 0.0]))[None]  # walking straight, never turning
    straight[..., 2:4, :] += rng.normal(0, 0.01, (1, 25, 2, 3))  # a knee and foot swing: no matter
    x, y = straight[:, :5], straight[:, 5:]
    hold = metrics.hold_heading(x, y)
    assert hold["summary"]["facing_mean"] < 1e-9 and set(hold["summary"]) == {
        "facing_mean",
        *(f"facing_at_{h:g}s" for h in metrics.HORIZONS_S),
    }
    # On any motion, holding the facing is what zero velocity does.
    walk = _walker(6.0)
    wx = np.stack([walk[i : i + 5] for i in range(0, 30, 3)])
    wy = np.stack([walk[i + 5 : i + 25] for i in range(0, 30, 3)])
    zero = metrics.score({"z": metrics.zero_velocity(wx)}, wy)["z"]
    np.testing.assert_allclose(
        metrics.hold_heading(wx, wy)["per_frame"]["facing"], zero["per_frame"]["facing"]
    )
    keep = metrics.turning(wx, wy)
    assert 0 < keep.sum() < len(keep)
    kept = metrics.hold_heading(wx, wy, keep)["summary"]
    assert kept == metrics.hold_heading(wx[keep], wy[keep])["summary"]
    assert kept["facing_at_2s"] > metrics.hold_heading(wx, wy)["summary"]["facing_at_2s"]
