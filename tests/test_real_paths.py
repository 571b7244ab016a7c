"""Follow-ahead on recorded paths (`stpotr.demo.real_paths`): episodes, metrics and the loss split."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import stpotr
from stpotr import demo
from stpotr.demo import real_paths
from stpotr.train.dataset import synthetic_walk


def straight_walk(speed: float, seconds: float = 6.0) -> np.ndarray:
    """A rigid body walking along +x at `speed` m/s, 10 Hz."""
    rng = np.random.default_rng(0)
    body = rng.normal(0, 0.2, (17, 3)) + np.array([0.0, 0.0, 1.0])
    body[1], body[4] = body[0] + [0.0, -0.1, 0.0], body[0] + [0.0, 0.1, 0.0]  # right, left hip
    t = np.arange(round(seconds * 10)) / 10.0
    return body[None] + np.stack([speed * t, 0 * t, 0 * t], -1)[:, None, :]


def test_walking_share_counts_the_frames_that_walk() -> None:
    assert real_paths.walking_share(straight_walk(1.0)) == 1.0
    assert real_paths.walking_share(straight_walk(0.2)) == 0.0
    half = np.concatenate([straight_walk(0.0, 3.0), straight_walk(1.0, 3.0)])
    assert 0.3 < real_paths.walking_share(half) < 0.6


@pytest.fixture(scope="module")
def study() -> demo.Study:
    walk = demo.synthetic_scenario(synthetic_walk(np.random.default_rng(4), 8.0), "synthetic#0")
    cfg = replace(demo.SimConfig(), limits=real_paths.FAST_BASE)
    return demo.run_study(
        [walk], real_paths.METHODS, ("front", "left"), cfg, stpotr.Predictor.load(), show_progress=False
    )


def test_a_perfect_robot_on_the_true_future_earns_the_most_reward(study: demo.Study) -> None:
    scenario = next(iter(study.scenarios.values()))
    ideal, steps = real_paths.perfect_tracking_reward(scenario, "oracle", study, 19)
    assert steps == len(demo.control_steps(len(scenario.joints), study.window)) - 19
    # Always the goal's 1.6 m ahead, on the heading: near the reward's maximum (0.95 of 1 per
    # step) but where the walker's heading turns between the goal's making and now.
    assert ideal > 0.9 * steps
    literal, _ = real_paths.perfect_tracking_reward(scenario, "constant-velocity", study, 19)
    assert literal < ideal


def test_the_loss_split_adds_up(study: demo.Study) -> None:
    s = real_paths.loss_split(study)
    assert s["controller_loss"] + s["prediction_loss_through_controller"] == pytest.approx(
        s["ideal"] - s["stpotr"]
    )
    assert s["prediction_loss_literally"] == pytest.approx(s["ideal"] - s["stpotr_executed_literally"])
    # Each controller episode's reward from step 19 on, summed: the split's STPOTR total.
    eps = [e for e in study.episodes if e.method == "stpotr"]
    assert s["stpotr"] == pytest.approx(
        sum(sum(e.rewards[19:]) + (demo.COLLISION_PENALTY if e.collided else 0.0) for e in eps)
    )


def test_episode_metrics_and_what_may_be_drawn(study: demo.Study) -> None:
    for e in study.episodes:
        s = e.summary()
        assert s["distance_p10"] <= s["distance_p50"] <= s["distance_p90"]
        assert 0.0 <= s["behind"] <= 1.0 and s["near_misses"] == float(np.sum(np.asarray(e.distance) < 0.5))
        assert len(e.behind) == len(e.distance)
    assert real_paths.drawable(study).episodes == []  # "synthetic" is not a permissive recording
    renamed = replace(study, scenarios={"deepmimic/x#0": next(iter(study.scenarios.values()))})
    renamed = replace(renamed, episodes=[replace(e, scenario="deepmimic/x#0") for e in study.episodes])
    assert len(real_paths.drawable(renamed).episodes) == len(study.episodes)


def test_the_real_study_needs_walking() -> None:
    with pytest.raises(ValueError, match="no episode"):
        real_paths.run(stpotr.Predictor.load(), recordings=(), noises=(0.0,))


def test_a_bystander_crosses_where_the_followed_person_will_be() -> None:
    followed = straight_walk(1.0, 12.0)
    other = straight_walk(1.2, 12.0) + [5.0, 3.0, 0.0]
    at, ahead = 40, 12
    crossed = real_paths.crossing(followed, other, at, 1.0, ahead)
    assert crossed.shape == followed.shape
    # At the crossing frame it stands where the followed person is `ahead` frames later ...
    assert np.allclose(crossed[at, 0, :2], followed[at + ahead, 0, :2])
    # ... walking across their path (+x) from their right (-y) to their left, at its own speed.
    step = crossed[at + 1, 0, :2] - crossed[at, 0, :2]
    assert step[0] == pytest.approx(0.0, abs=1e-9) and step[1] == pytest.approx(0.12)
    # The body is moved rigidly: its bones keep their lengths.
    assert np.allclose(
        np.linalg.norm(crossed[at] - crossed[at, :1], axis=-1),
        np.linalg.norm(other[0] - other[0, :1], axis=-1),
    )
    with pytest.raises(ValueError, match="count"):
        real_paths.with_bystanders([demo.Scenario("a", followed, "")], 3, (10, 20))


def test_bystanders_are_kept_clear_of_and_counted() -> None:
    walks = [
        demo.synthetic_scenario(synthetic_walk(np.random.default_rng(i), 16.0), f"synthetic#{i}")
        for i in (4, 5)
    ]
    predictor = stpotr.Predictor.load()
    crowd = real_paths.with_bystanders(walks, 2, demo.window_of(predictor))
    assert all(len(sc.others) == 2 for sc in crowd)
    cfg = replace(demo.SimConfig(), limits=real_paths.FAST_BASE)
    study = demo.run_study(crowd, ("stpotr", "oracle"), ("front",), cfg, predictor, show_progress=False)
    for e in study.episodes:
        assert len(e.bystander) == len(e.distance) and not e.collided
        assert e.summary()["bystander_near_misses"] == float(np.sum(np.asarray(e.bystander) < 0.5))
    assert study.totals()["oracle"]["bystander_near_misses"] >= 0.0


def test_the_clairvoyant_bound_earns_at_least_what_the_controller_does_with_the_true_future(
    study: demo.Study,
) -> None:
    by = {(e.start, e.method): e for e in study.episodes}
    for start in ("front", "left"):
        bound = by[(start, demo.CLAIRVOYANT)]
        assert bound.total >= by[(start, "oracle")].total and not bound.collided
        # Its commands are the drive's own: each reachable from the one before.
        drive = stpotr.follow.DiffDrive(study.config.limits)
        previous = stpotr.follow.Command()
        for c in bound.commands:
            assert drive.limit(previous, c).as_tuple() == c
            previous = stpotr.follow.Command(*c)


@pytest.mark.parametrize(
    "change",
    [
        {"hips": np.zeros((9, 2))},
        {"headings": np.full(10, np.nan)},
        {"others": [np.zeros((10, 3))]},
        {"init": np.full((10, 2), np.inf)},
        {"start": (np.nan, 0.0, 0.0)},
    ],
)
def test_the_clairvoyant_bound_refuses_bad_input(change: dict) -> None:
    from stpotr._core import clairvoyant_bound

    args = {
        "drive": stpotr.follow.DiffDrive(),
        "start": (0.0, 0.0, 0.0),
        "hips": np.zeros((10, 2)),
        "headings": np.zeros(10),
        "others": [],
        "init": np.zeros((10, 2)),
        **change,
    }
    with pytest.raises(ValueError):
        clairvoyant_bound(**args, bearing_deg=0.0, collision=0.3, end=5.0, penalty=-0.5)


def test_the_clairvoyant_reference_sees_the_true_future_further(study: demo.Study) -> None:
    scenario = next(iter(study.scenarios.values()))
    seen = study.predictions[(scenario.name, demo.CLAIRVOYANT)]
    assert seen is not None and seen.shape[1] == study.config.clairvoyant.horizon
    t = demo.control_steps(len(scenario.joints), study.window).start
    assert np.array_equal(seen[0], demo.future(scenario.joints, t, study.config.clairvoyant.horizon))
    totals = study.totals()
    # The bound starts from the controller's episodes with the true future and never falls below them.
    assert totals[demo.CLAIRVOYANT]["reward"] >= totals["oracle"]["reward"]
    assert 0.0 <= study.wins() <= 1.0
