"""The prediction's spread: fitted and calibrated in Python (stpotr.train.spread), computed by the
Rust core from the file's `spread` entry with the same promises as the mean."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import stpotr
from stpotr import metrics
from stpotr.data import make_windows
from stpotr.train import export
from stpotr.train import spread as sp
from stpotr.train.dataset import synthetic_walk

FIXTURE = Path(__file__).parent / "fixtures" / "shipped.safetensors"


def known_noise(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Walk windows and a 'prediction' that is the truth plus noise of a known, speed-dependent,
    anisotropic spread."""
    rng = np.random.default_rng(seed)
    x, y = make_windows([synthetic_walk(rng, 60.0, fps=10.0) for _ in range(16)], 10, 20, stride=2)
    speed = sp.features(x)[:, 1:2]
    k = np.arange(1, 21) / 10
    along, across = (0.05 + 0.2 * speed) * k, 0.03 + 0.05 * k * np.ones_like(speed)
    theta = metrics.facing(x[:, -1])
    u = np.stack([np.cos(theta), np.sin(theta)], -1)[:, None]
    n = np.stack([-u[..., 1], u[..., 0]], -1)
    shift = rng.normal(size=along.shape)[..., None] * along[..., None] * u
    shift += rng.normal(size=across.shape)[..., None] * across[..., None] * n
    pred = y.copy()
    pred[..., :2] -= shift[:, :, None, :]
    pred[:, :, 1:] += rng.normal(scale=0.02, size=pred[:, :, 1:].shape)
    return x, pred, y


def test_coverage_is_recovered_on_a_set_with_known_noise() -> None:
    x, pred, y = known_noise()
    half = len(x) // 2
    s = sp.calibrate(sp.fit(x[:half], pred[:half], y[:half]), x[:half], pred[:half], y[:half])
    cover = sp.scores(s, x[half:], pred[half:], y[half:])
    for region in ("hip", "joints", "facing"):
        for i, level in enumerate((0.5, 0.9, 0.95)):
            assert np.abs(cover[region]["per_frame"][i] - level).max() < 0.06, (region, level)
    # The spread follows the speed it was made to follow: the conditional design is sharper
    # and more likely than a constant per frame.
    flat = sp.calibrate(sp.fit(x[:half], pred[:half], y[:half], False), x[:half], pred[:half], y[:half])
    cond, horizon = (sp.scores(m, x[half:], pred[half:], y[half:]) for m in (s, flat))
    assert cond["nll"].mean() < horizon["nll"].mean() - 0.03
    assert s.beta["along"][-1][1] > 0.5  # the along-track variance grows with speed


def test_chi2_quantiles() -> None:
    assert sp.chi2_quantile(0.9, 1) == pytest.approx(1.6448536**2, rel=1e-6)
    assert sp.chi2_quantile(0.9, 2) == pytest.approx(-2 * math.log(0.1), rel=1e-9)
    assert sp.chi2_quantile(0.9, 3) == pytest.approx(6.251389, rel=1e-6)


def with_spread(tmp_path: Path, spread: sp.Spread | str) -> Path:
    net, stats, meta = export.load(FIXTURE)
    text = spread if isinstance(spread, str) else json.dumps(spread.to_dict())
    return export.save(net, stats, tmp_path / "spread.safetensors", json.loads(meta["training"]), spread=text)


def fitted() -> sp.Spread:
    x, pred, y = known_noise(1)
    return sp.calibrate(sp.fit(x, pred, y), x, pred, y)


def test_the_core_computes_the_reference_spread_deterministically(tmp_path: Path) -> None:
    s = fitted()
    model = stpotr.Predictor.load(with_spread(tmp_path, s))
    assert model.has_spread and not stpotr.Predictor.load(FIXTURE).has_spread
    rng = np.random.default_rng(5)
    walks = [synthetic_walk(rng, 4.0, fps=10.0)[:10] for _ in range(6)]
    hist = np.stack(walks)
    p = model.predict(hist)
    ref = s.predict(hist)
    assert p.hip_cov is not None and p.joint_spread is not None and p.facing_spread is not None
    assert p.hip_cov.shape == (6, 20, 2, 2) and p.joint_spread.shape == (6, 20, 17)
    np.testing.assert_allclose(p.hip_cov, ref["hip_cov"], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(p.joint_spread, ref["joint_spread"], rtol=1e-9)
    np.testing.assert_allclose(p.facing_spread, ref["facing_spread"], rtol=1e-9)
    assert np.all(np.linalg.eigvalsh(p.hip_cov) > 0)
    # The same bits alone, at any batch position and thread count, on every call.
    one = model.predict(hist[3])
    assert one.hip_cov is not None and one.hip_cov.tobytes() == p.hip_cov[3].tobytes()
    threaded = stpotr.Predictor.load(model.path, threads=2).predict(hist[::-1])
    assert threaded.hip_cov is not None and threaded.hip_cov[::-1].tobytes() == p.hip_cov.tobytes()
    assert model.predict(hist).facing_spread.tobytes() == p.facing_spread.tobytes()  # type: ignore[union-attr]
    np.testing.assert_allclose(model.spread_radius("hip", 0.9), s.radius["hip"][:, 2], rtol=1e-12)


def test_bad_spread_entries_and_questions_are_clear_errors(tmp_path: Path) -> None:
    good = fitted().to_dict()
    broken = {**good, "beta": {**good["beta"], "along": good["beta"]["along"][:5]}}
    for text, message in [
        ("not json", "invalid spread"),
        (json.dumps({**good, "features": ["bias"]}), "features"),
        (json.dumps(broken), "20 frames"),
        (json.dumps({**good, "scale": {**good["scale"], "hip": [-1.0] * 20}}), "positive"),
    ]:
        with pytest.raises(stpotr.WeightsError, match=message):
            stpotr.Predictor.load(with_spread(tmp_path, text))
    model = stpotr.Predictor.load(with_spread(tmp_path, fitted()))
    with pytest.raises(ValueError, match="calibrated levels"):
        model.spread_radius("hip", 0.42)
    with pytest.raises(ValueError, match="'hip', 'joints' or 'facing'"):
        model.spread_radius("knees", 0.9)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="carries no spread"):
        stpotr.Predictor.load(FIXTURE)._model.predict_spread(np.zeros((10, 17, 3)))
    with pytest.raises(ValueError, match="NaN|finite"):
        model._model.predict_spread(np.full((10, 17, 3), np.nan))


def test_extreme_histories_give_a_finite_spread(tmp_path: Path) -> None:
    model = stpotr.Predictor.load(with_spread(tmp_path, fitted()))
    hist = np.zeros((10, 17, 3))
    hist[:, 4, 1] = 0.1  # hips apart
    hist[::2, :, 0] = 1e8  # jumping 1e8 m each frame: accepted input, no person
    cov, joints, facing = model._model.predict_spread(hist)
    assert np.isfinite(cov).all() and np.isfinite(joints).all() and np.isfinite(facing).all()


def test_the_follow_core_carries_the_spread_and_the_goals_covariance(tmp_path: Path) -> None:
    from walkers import walker

    from stpotr.ros import FollowCore

    model = stpotr.Predictor.load(with_spread(tmp_path, fitted()))
    outs = []
    for odometry in (False, True):  # the prediction alone, then through the one-call step
        core = FollowCore(model)
        if odometry:
            core.on_odometry(0.0, 2.0, 0.5, 0.0)
        for i in range(12):
            out = core.on_skeleton(0.1 * i, walker(0.1 * i))
        assert out is not None and out.hip_cov is not None and out.facing_spread is not None
        outs.append(out)
    want = model.predict(core.tracker.history())
    for out in outs:
        assert out.hip_cov.tobytes() == want.hip_cov.tobytes()  # type: ignore[union-attr]
        cov = out.goal_covariance
        assert cov is not None and np.all(np.linalg.eigvalsh(cov) >= -1e-12)
        k = out.goal.frame
        # The goal is at least as uncertain as the person, more across the facing's swing.
        assert np.all(np.diag(cov)[:2] >= np.diag(out.hip_cov[k]) - 1e-15)  # type: ignore[index]
        assert cov[2, 2] == pytest.approx(float(out.facing_spread[k]) ** 2)  # type: ignore[index]
    assert FollowCore(stpotr.Predictor.load(FIXTURE)).on_skeleton(0.0, walker(0.0)) is None
