"""The follow-ahead study on validation people: models of different history act on the same steps."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import stpotr
from stpotr import demo
from stpotr.train import dataset, export
from stpotr.train.model import SMALL
from training import follow_validation
from training.make_fixtures import FRAME_GAINS, GAINS
from training.reference import random_history, random_model, random_stats


def test_models_of_different_history_are_scored_on_the_same_steps(random_small: Path, tmp_path: Path) -> None:
    gains = dataclasses.replace(GAINS, hip_history=(0.5,) * 20)
    cfg = SMALL.replace(**{**FRAME_GAINS, "history": 10, "gains": gains})
    ten = export.save(random_model(cfg, 3), random_stats(3), tmp_path / "ten.safetensors")
    five = stpotr.Predictor.load(random_small)
    aligned = follow_validation.Aligned(five, 10)
    x = random_history(2, 9, 10)
    assert aligned.history_frames == 10
    assert np.array_equal(aligned.predict(x).joints, five.predict(x[:, 5:]).joints)
    with pytest.raises(ValueError, match="fewer"):
        follow_validation.Aligned(stpotr.Predictor.load(ten), 5)
    walk = dataset.synthetic_walk(np.random.default_rng(0), 10.0)
    scenes = [demo.synthetic_scenario(walk)]
    totals = follow_validation.study({"five": five, "ten": stpotr.Predictor.load(ten)}, scenes)
    assert list(totals) == ["0", "0.01"]
    for by_model in totals.values():
        # Constant velocity reads the same windows for both: the same reward to the bit.
        assert by_model["five"]["constant-velocity"] == by_model["ten"]["constant-velocity"]
        assert by_model["five"]["stpotr"]["episodes"] == 4


def test_the_slow_robots_settings_stay_out_of_the_score() -> None:
    """`--slow`'s settings are reported apart: the candidates' score is the other settings'."""
    row = {"reward": 10.0, "collisions": 1.0, "time_in_zone": 0.5, "near_misses": 2.0}
    row["bystander_near_misses"] = 0.0
    methods = {m: dict(row) for m in (*follow_validation.CROWD_METHODS, demo.CLAIRVOYANT)}
    slow = {**methods, "stpotr": {**row, "reward": -500.0}}
    results = {"V0": {"walks 0 cm": methods, f"{follow_validation.SLOW} 0 cm": slow}}
    table = follow_validation.controller_table(results)
    assert "| V0 | 10.0 |" in table and follow_validation.SLOW not in table
    apart = follow_validation.slow_table(results)
    assert "| V0 | slow walks 0 cm | -500.0 (1 C) |" in apart
    assert "| V0 | walks 0 cm |" not in apart
