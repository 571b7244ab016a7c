"""The accuracy harness end to end on a synthetic Human3.6M file of the real file's structure
(VideoPose3D `data_3d_h36m.npz`: positions_3d[subject][action] = (T, 32, 3) at 50 Hz), and the body
proportion tools it uses."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stpotr import data as sd
from stpotr import metrics
from stpotr.data import h36m
from stpotr.train import dataset, train
from training import evaluate

SUBJECTS = ("S1", "S5", "S6", "S7", "S8", "S9", "S11", "S2")  # S2: in neither split, must be ignored


def write_synthetic_h36m(path: Path) -> Path:
    rng = np.random.default_rng(7)
    table: dict[str, dict[str, np.ndarray]] = {}
    for subject in SUBJECTS:
        table[subject] = {}
        for action in ("Walking", "WalkDog 1"):
            walk = dataset.synthetic_walk(rng, seconds=20.0, fps=h36m.H36M_FPS)
            full = rng.normal(0, 0.01, (len(walk), 32, 3))  # the 15 joints dropped by the loader
            full[:, list(h36m.H36M_KEEP)] = walk
            table[subject][action] = full.astype(np.float32)
    np.savez(path, positions_3d=np.array(table, dtype=object))
    return path


@pytest.fixture(scope="module")
def h36m_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_h36m(tmp_path_factory.mktemp("h36m") / "data_3d_h36m.npz")


def test_h36m_protocol_splits_by_subject(h36m_file: Path) -> None:
    data = dataset.load("h36m", h36m_path=str(h36m_file))
    subjects = {n.split("/")[1] for n in data.train_names}
    assert subjects == {"S1", "S5", "S6", "S7", "S8"}
    assert {n.split("/")[1] for n in data.test_names} == {"S9", "S11"}
    assert len(data.val_x) > 0 and data.train_x.shape[1:] == (5, 17, 3) and data.train_y.shape[1] == 20
    [(name, test)] = dataset.test_sets("h36m", str(h36m_file))
    assert name == "h36m/S9+S11" and len(test) == 4


def test_evaluate_end_to_end_on_synthetic_h36m(h36m_file: Path, tmp_path: Path) -> None:
    weights = {}
    for model in ("stpotr", "mlp"):
        out = tmp_path / f"{model}.safetensors"
        fixed = [
            "--data",
            "h36m",
            "--h36m",
            str(h36m_file),
            "--steps",
            "12",
            "--batch",
            "16",
            "--warmup",
            "4",
        ]
        extra = ["--set", "d_pose=32", "ffn_pose=64", "gcn_pose=16", "enc_layers=1", "dec_layers=1"]
        train.main(
            [
                *fixed,
                "--eval-every",
                "6",
                "--threads",
                "1",
                "--model",
                model,
                "--out",
                str(out),
                "--run-dir",
                str(tmp_path / model),
                *(extra if model == "stpotr" else []),
            ]
        )
        weights[model] = out
    res_dir = tmp_path / "results"
    argv = [
        "--protocol",
        "h36m",
        "--h36m",
        str(h36m_file),
        "--out",
        str(res_dir),
        "--noise-study",
        "--bone-study",
        "--draw-any-licence",  # the synthetic stand-in is marked non-permissive like the real file
    ]
    argv += [f"--model=stpotr={weights['stpotr']}", f"--model=mlp={weights['mlp']}"]
    assert evaluate.main(argv) == 0
    payload = json.loads((res_dir / "accuracy_h36m.json").read_text())
    res = payload["sets"]["h36m/S9+S11"]
    assert set(res["main"]) == {
        "zero velocity",
        "constant velocity",
        "fitted velocity",
        "damped velocity (fitted)",
        "stpotr",
        "mlp",
    }
    # The harness's numbers are the metrics of the held-out windows, nothing else.
    x, y = sd.recording_windows(dataset.test_sets("h36m", str(h36m_file))[0][1], 5, 20)
    assert res["windows"] == len(x)
    walk = metrics.walking(x)
    assert res["walking_windows"] == int(walk.sum()) > 0
    assert res["walking"]["zero velocity"]["summary"] == metrics.summarise(
        metrics.zero_velocity(x[walk], 20), y[walk]
    )
    turn = metrics.turning(x, y)
    assert res["turning_windows"] == int(turn.sum())
    assert set(res["hold_heading"]) == {"main", "walking"} | ({"turning"} if turn.any() else set())
    assert res["hold_heading"]["main"] == metrics.hold_heading(x, y)
    if turn.any():
        assert res["turning"]["zero velocity"]["summary"] == metrics.summarise(
            metrics.zero_velocity(x[turn], 20), y[turn]
        )
    expected = metrics.summarise(metrics.constant_velocity(x, 20), y)
    for key, value in expected.items():
        assert res["main"]["constant velocity"]["summary"][key] == pytest.approx(value, rel=1e-12)
    assert res["noise"]["0"]["stpotr"]["summary"] == res["main"]["stpotr"]["summary"]
    noisy = res["noise"]["0.05"]["constant velocity"]["summary"]["trajectory_fde"]
    assert noisy > 1.5 * expected["trajectory_fde"]
    assert res["bones"]["as recorded"]["mlp"]["summary"] == res["main"]["mlp"]["summary"]
    zero_pose = {k: v["zero velocity"]["summary"]["pose_ade"] for k, v in res["bones"].items()}
    assert zero_pose["all x0.85"] < zero_pose["as recorded"] < zero_pose["all x1.15"]
    for key in ("trajectory_at_0.5s", "pose_at_2s", "pose_mpjpe_ade", "trajectory_fde"):
        assert np.isfinite(res["main"]["stpotr"]["summary"][key])
    md = (res_dir / "accuracy_h36m.md").read_text()
    assert "| stpotr |" in md and "noise robustness" in md and "body proportions" in md
    assert "| facing @0.5s | facing @1s | facing @2s |" in md and f"| {metrics.HOLD} | - |" in md
    for png in ("accuracy_h36m_horizon.png", "accuracy_h36m_skeletons.png"):
        assert (res_dir / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Without the flag no drawing of licence-restricted poses is written.
    other = tmp_path / "plain"
    plain = [a for a in argv if a != "--draw-any-licence"]
    plain[plain.index("--out") + 1] = str(other)
    assert evaluate.main(plain) == 0
    assert not (other / "accuracy_h36m_skeletons.png").exists()
    assert "No skeleton figure" in (other / "accuracy_h36m.md").read_text()


def test_missing_h36m_file_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("STPOTR_H36M", raising=False)
    with pytest.raises(FileNotFoundError, match="data_3d_h36m.npz"):
        dataset.load("h36m")
    with pytest.raises(FileNotFoundError, match="licence-gated"):
        dataset.load("h36m", h36m_path=str(tmp_path / "nope.npz"))


def test_scale_bones_changes_lengths_not_directions() -> None:
    rng = np.random.default_rng(0)
    joints = rng.normal(0, 0.3, (4, 17, 3))
    factors = rng.uniform(0.7, 1.3, 17)
    out = sd.scale_bones(joints, factors)
    parents = list(sd.PARENTS[1:])
    before = joints[:, 1:] - joints[:, parents]
    after = out[:, 1:] - out[:, parents]
    np.testing.assert_allclose(after, before * factors[1:, None], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(out[:, 0], joints[:, 0])
    np.testing.assert_allclose(sd.scale_bones(joints, 1.0), joints, atol=1e-15)
    legs = sd.group_scale("legs", 1.2)
    assert legs[[2, 3, 5, 6]].tolist() == [1.2] * 4 and legs.sum() == pytest.approx(17 + 4 * 0.2)
    with pytest.raises(ValueError, match="bone group"):
        sd.group_scale("arms", 1.1)
    with pytest.raises(ValueError, match="17, 3"):
        sd.scale_bones(np.zeros((3, 16, 3)), 1.0)


def test_a_calibrated_model_says_how_in_its_source() -> None:
    """The tables name what `python/stpotr/train/calibrate.py` did to a network, not only its training."""
    from training.evaluate import calibrated

    gains = {"gains": {"hip_last": [1.0]}}
    assert calibrated({}, {}) == ""
    assert calibrated({"init": "bundled"}, {}) == ""  # nothing to keep
    assert "`--init bundled` kept" in calibrated({"init": "bundled"}, gains)
    fitted = {"calibration": {"gains": "least squares per output frame", "validation": "user:/a/b/mine.bvh"}}
    assert calibrated(fitted, gains) == "; per-frame gains fitted on the `user:mine.bvh` validation"
    copied = {"calibration": {"gains_from": "runs/sel3/R4a_gains.safetensors"}}
    assert calibrated(copied, gains) == "; per-frame gains of `R4a_gains.safetensors`"
    assert calibrated({"calibration": {"pose_residual_scale": 0.4}}, {}) == "; pose residual scale 0.4"


def test_methods_of_different_history_share_the_longest_windows() -> None:
    """The windows hold the longest n_in of the methods; each model reads its own last n_in, the
    simple baselines every frame."""
    seen: dict[str, int] = {}

    def method(name: str, n_in: int | None) -> evaluate.Method:
        def predict(x: np.ndarray) -> np.ndarray:
            seen[name] = x.shape[1]
            return metrics.zero_velocity(x)

        return evaluate.Method(name, predict, "test", history_frames=n_in)

    methods = [method("five", 5), method("ten", 10), method("baseline", None)]
    assert evaluate.history_of(methods) == 10 and evaluate.history_of(methods[2:]) == 5
    walk = dataset.synthetic_walk(np.random.default_rng(0), 6.0)
    x, y = evaluate.windows([sd.Recording("w", 30.0, walk, "test", "test", True)], 10)
    assert x.shape[1] == 10
    evaluate.score(methods, x, y)
    assert seen == {"five": 5, "ten": 10, "baseline": 10}
