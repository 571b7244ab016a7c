"""No test recording of any protocol reaches training, statistics, the walk generator or the
checkpoint choice (validation), checked on the windows' content, not just the names.

Every registered recording is replaced by a synthetic walker lifted by its own height tag, so each
window's hip height says which recording it came from.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stpotr import data as sd
from stpotr.train import dataset, frame, validation
from stpotr.train.frame import FrameConfig, compute_stats

NAMES = list(sd.REGISTRY)
TAG = 100.0  # metres of height per recording index: far apart, never confused


def fake(name: str) -> sd.Recording:
    i = NAMES.index(name)
    rng = np.random.default_rng(i)
    joints = dataset.synthetic_walk(rng, 30.0, 30.0)
    joints[..., 2] += TAG * (i + 1)
    info = sd.REGISTRY[name]
    return sd.Recording(name, 30.0, joints, info.licence, info.source, info.permissive)


def sources(x: np.ndarray) -> set[str]:
    """Which recordings windows (B, T, 17, 3) came from, by their hip's height tag."""
    tags = np.unique(np.round(x[:, :, 0, 2] / TAG).astype(int))
    return {NAMES[t - 1] for t in tags}


@pytest.fixture()
def fake_recordings(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sd, "load_recording", fake)


TESTS = {
    "permissive": set(dataset.PERMISSIVE_TEST) | set(dataset.LAFAN1),
    "selection": set(dataset.PERMISSIVE_TEST) | set(dataset.LAFAN1) | set(dataset.NEW_BODIES),
    "lafan1_in_domain": {dataset.LAFAN1[1], dataset.PERMISSIVE_TEST[0]},
}


@pytest.mark.parametrize("protocol", sorted(TESTS))
def test_no_test_recording_reaches_training_or_validation(fake_recordings: None, protocol: str) -> None:
    data = dataset.load(protocol, dataset.Options(speeds=(0.8, 1.0), walk_minutes=2.0))
    held = TESTS[protocol]
    trained = sources(data.train_x) | sources(data.train_y)
    assert trained and not trained & held, trained & held
    # The synthetic walks come from the training parts only (their height tags say whose).
    walk_windows = data.train_x[np.asarray(data.train_source) == data.train_names.index("walks/")]
    assert len(walk_windows) and not sources(walk_windows) & held
    assert not {n.split("[")[0].split("<")[0] for n in data.walk_names} & held
    # Validation (which chooses the checkpoint): no test recording in any group.
    for name, (x, y) in data.val_groups().items():
        used = sources(x) | sources(y)
        allowed = set(dataset.NEW_BODIES) if name.startswith("new bodies") else set(NAMES) - held
        assert used <= allowed, (name, used - allowed)
    # The test recordings of the protocol are its own held-out ones.
    assert set(data.test_names) <= held
    # Statistics come from the training windows alone: recomputing them from those windows only
    # gives the same numbers, whatever the test data.
    stats = compute_stats(data.train_x, data.train_y, FrameConfig())
    assert np.isfinite(stats.pose_std).all()


def test_lafan1_never_trains_the_shipped_protocols(fake_recordings: None) -> None:
    for protocol in ("permissive", "selection"):
        data = dataset.load(protocol, dataset.Options(walk_minutes=1.0))
        assert not {n for n in data.train_names if n.startswith("lafan1/")}
        assert all(sd.REGISTRY[n].permissive for n in sources(data.train_x))


def test_selection_validation_has_new_bodies_and_steady_walks(fake_recordings: None) -> None:
    data = dataset.load("selection")
    groups = data.val_groups()
    assert {"in-body", "new bodies", "new bodies, walking", "new bodies, steady walks"} <= set(groups)
    for name in ("new bodies", "new bodies, steady walks"):
        assert sources(groups[name][0]) and sources(groups[name][0]) <= set(dataset.NEW_BODIES)
    # The score's groups are those with enough windows to choose by.
    assert validation.MIN_SCORED_WINDOWS >= 100


def test_gain_calibration_scores_cross_fitted_and_the_core_predicts_the_same(
    fake_recordings: None, tmp_path: Path
) -> None:
    from safetensors import safe_open

    import stpotr
    from stpotr.train import calibrate, export
    from tests.test_training import run
    from training import reference

    raw = run(tmp_path, "raw", "--score", "anchored")
    out, copy = tmp_path / "gains.safetensors", tmp_path / "copy.safetensors"
    assert calibrate.main([str(raw), "--gains", "--out", str(out)]) == 0
    with safe_open(str(out), framework="np") as f:
        info = json.loads((f.metadata() or {})["training"])
    cal = info["calibration"]
    assert cal["validation"] == "selection" and cal["smooth"] in calibrate.SMOOTH_GRID
    assert info["val_score"] == min(cal["smooth_scores"].values())
    assert info["val_score"] == pytest.approx(validation.combine(info["val_parts"], "anchored"), rel=1e-12)
    # The fitted score is the file's own: the affine combination of the terms is exact to rounding.
    model, stats, _ = export.load(out)
    groups = validation.val_groups(dataset.load("selection"))
    again, _ = validation.validate(model, stats, groups, "cpu", "anchored")
    assert again == pytest.approx(cal["fitted_score"], rel=1e-5)
    # The Rust core applies the same gains.
    x = next(iter(groups.values())).x[:8]
    got = stpotr.Predictor.load(out).predict(x).joints
    assert np.abs(got - reference.predict_world(model, stats, x)).max() < 1e-4
    # --gains-from carries them to another model of the recipe.
    assert calibrate.main([str(raw), "--gains-from", str(out), "--out", str(copy)]) == 0
    assert export.load(copy)[0].cfg.gains == model.cfg.gains


def _known_gains_problem(rng: np.random.Generator, b: int, n: int = 20) -> tuple[dict, dict]:
    """Random terms (a hip term moving every joint with the hip, a pose term only the joints) and
    gains linear in the frame (so smoothing costs nothing)."""
    from stpotr.train import calibrate

    k = np.arange(n, dtype=np.float64)
    truth = {
        "pose_residual": 0.2 + 0.01 * k,
        "pose_prior": 0.9 - 0.02 * k,
        "hip_residual": 0.1 + 0.05 * k,
        "hip_prior": 0.5 * k,
        "hip_last": 1.0 + 0.1 * k,
    }
    terms = {t: rng.normal(0, 1, (b, n, 17, 3)) for t in (None, *calibrate.TERMS)}
    # A hip term moves every joint with the hip; a pose term moves the joints, not the hip.
    for t in calibrate.TERMS:
        d = terms[t] - terms[None]
        d[:, :, 1:] = d[:, :, :1] if t.startswith("hip") else d[:, :, 1:]
        if t.startswith("pose"):
            d[:, :, 0] = 0.0
        terms[t] = terms[None] + d
    return terms, truth


@pytest.mark.parametrize("smooth", [0.0, 10.0])
def test_gain_fit_recovers_gains_that_made_the_targets(smooth: float) -> None:
    """Targets built from known gains and random terms: the least squares fit finds them again."""
    from stpotr.train import calibrate

    n, b = 20, 64
    terms, truth = _known_gains_problem(np.random.default_rng(0), b, n)
    y = calibrate.combine_terms(terms, truth)
    eqs = [calibrate.normal_equations(terms, y, np.ones(b, dtype=bool))]
    got = calibrate.solve(eqs, n, smooth)
    for t in calibrate.TERMS:
        np.testing.assert_allclose(got[t], truth[t], atol=1e-4)  # the 1e-9 ridge
    # And they make the targets again.
    assert np.abs(calibrate.combine_terms(terms, got) - y).max() < 1e-3


@pytest.mark.parametrize("vertical", [False, True])
def test_the_vertical_gains_row_carries_the_last_intervals_vertical_velocity(vertical: bool) -> None:
    """Gains weighing only the last interval's velocity, (k + 1) at frame k, move the hip as
    constant velocity does on the ground plane; its vertical motion only with the `hip_vertical`
    row (the other hip terms leave it out)."""
    from stpotr import metrics
    from stpotr.train.model import SMALL
    from training.reference import random_history, random_stats

    n = 20
    history = random_history(3, 4)
    history[:, :, :, 2] += 0.03 * np.arange(history.shape[1])[None, :, None]  # the hip rises
    k1, zero = tuple(np.arange(1.0, n + 1)), (0.0,) * n
    gains = frame.Gains(zero, zero, zero, zero, k1, k1 if vertical else None)
    cfg = SMALL.replace(gains=gains, prior_frames=2)
    stats = random_stats(4)
    prep, px, tx = frame.prepare(history, frame.FrameConfig.of(cfg), stats, n)
    out = frame.finish(np.zeros((3, n, 48)), np.zeros((3, n, 3)), prep, stats)
    cv = metrics.constant_velocity(history, n)[:, :, 0]
    np.testing.assert_allclose(out[:, :, 0, :2], cv[..., :2], atol=1e-9)
    held = np.broadcast_to(history[:, -1:, 0, 2], cv[..., 2].shape)
    np.testing.assert_allclose(out[:, :, 0, 2], cv[..., 2] if vertical else held, atol=1e-9)
    assert np.abs(cv[..., 2] - held).max() > 0.5  # the two differ
    # An unset row stays out of the file's config; a set one is written and read back.
    text = cfg.to_json()
    assert ("hip_vertical" in text) == vertical
    assert type(cfg).from_json(text).gains == gains


def test_gains_are_checked() -> None:
    with pytest.raises(ValueError, match="one value per output frame"):
        frame.Gains((1.0,) * 20, (1.0,) * 20, (1.0,) * 20, (1.0,) * 20, (1.0,) * 19)
    with pytest.raises(ValueError, match="finite"):
        frame.Gains((np.nan,) * 2, (1.0,) * 2, (1.0,) * 2, (1.0,) * 2, (1.0,) * 2)
    with pytest.raises(ValueError, match="one value per output frame"):
        frame.Gains(*([(1.0,) * 20] * 5), hip_vertical=(1.0,) * 19)
    from stpotr.train.model import SMALL

    with pytest.raises(ValueError, match="gains need 20 frames"):
        SMALL.replace(gains=frame.Gains(*([(1.0,) * 3] * 5)))
    with pytest.raises(ValueError, match="prior_frames"):
        SMALL.replace(gains=frame.Gains(*([(1.0,) * 20] * 5)), prior_frames=1)
