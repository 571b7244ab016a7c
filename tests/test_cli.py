"""`stpotr eval` end to end on a synthetic recording (CI has no downloaded data)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import stpotr.data
from stpotr import cli, metrics
from stpotr.data import Recording
from training.dataset import synthetic_walk


def test_eval_scores_model_and_baselines(
    tmp_path: Path, random_small: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    joints = synthetic_walk(np.random.default_rng(3), 6.0)
    rec = Recording("synthetic/walk", 30.0, joints, "none", "test", True)
    monkeypatch.setattr(stpotr.data, "load_recording", lambda name: rec)
    out = tmp_path / "eval.json"
    args = ["eval", "--weights", str(random_small), "--recording", "synthetic/walk", "--json", str(out)]
    assert cli.main(args) == 0
    printed = capsys.readouterr().out
    assert "synthetic/walk" in printed and "zero velocity" in printed
    results = json.loads(out.read_text())["synthetic/walk"]
    x, y = stpotr.data.make_windows(stpotr.data.resample_phases(joints, 30.0, 10.0), 5, 20, stride=1)
    walking = metrics.walking(x)
    assert 0 < walking.sum() < len(x)  # both slices are non-trivial here
    assert set(results) == {"all", "walking"}
    for name, keep in (("all", np.ones(len(x), dtype=bool)), ("walking", walking)):
        res = results[name]
        assert set(res) == {"stpotr", "zero velocity", "constant velocity", "fitted velocity", "_windows"}
        assert res["_windows"]["count"] == keep.sum()
        expected = metrics.summarise(metrics.fitted_velocity(x[keep]), y[keep])
        assert res["fitted velocity"]["trajectory_ade"] == pytest.approx(expected["trajectory_ade"])
        assert all(np.isfinite(v) for v in res["stpotr"].values())
    # 6 s at 30 fps -> 3 phases of 60 frames -> 36 windows each.
    assert results["all"]["_windows"]["count"] == 3 * (60 - 25 + 1)
    # At 16 bits the model's row moves by the weights' rounding, the baselines not at all.
    out16 = tmp_path / "eval16.json"
    assert cli.main([*args[:-1], str(out16), "--precision", "f16"]) == 0
    res16 = json.loads(out16.read_text())["synthetic/walk"]["all"]
    assert res16["zero velocity"] == results["all"]["zero velocity"]
    ade, ade16 = results["all"]["stpotr"]["trajectory_ade"], res16["stpotr"]["trajectory_ade"]
    assert ade16 != ade and ade16 == pytest.approx(ade, rel=1e-2)


def test_eval_without_recording_or_test_split_fails_clearly(
    random_small: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["eval", "--weights", str(random_small)]) == 2
    assert "--recording" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["eval", "--weights", "/nonexistent.safetensors", "--recording", "climb/mocap_climb_seq_0"],
            "cannot read weights",
        ),
        (["demo", "--quick", "--threads", "0"], "threads must be"),
        (["demo", "--quick", "--playback", "-1"], "playback must be"),
    ],
)
def test_what_a_user_can_fix_is_one_line_not_a_traceback(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"stpotr {argv[0]}: error: ") and message in err and "Traceback" not in err
