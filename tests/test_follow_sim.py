"""stpotr.sim: the LBGP reward by hand, and short closed-loop episodes on a synthetic walker."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stpotr import Predictor, demo
from stpotr.demo import viz
from stpotr.train.dataset import synthetic_walk


@pytest.mark.parametrize(
    "d,theta,expected",
    [
        (1.5, 0.0, 0.5 * 0.5 + 0.5 + 0.25),  # 1.0: the best step
        (1.2, 10.0, 0.5 * 0.2 + 0.5 * 15 / 25 + 0.25),  # 0.65
        (1.5, 90.0, 0.25 - 0.25 * 90 / 180),  # 0.125: in range, wrong bearing
        (3.0, 0.0, -0.25 * 1.0 + 0.5),  # 0.25
        (0.8, 30.0, -0.2 - 0.25 * 30 / 180),
        (0.4, 0.0, -1.3 + 0.5),  # r = -1.3 below 0.5 m, then the bearing term: -0.8
        (0.2, 180.0, -1.0),  # clipped
        (2.0, -25.0, -0.25 * 25 / 180),  # d = 2.0 is not in range (strict) and adds 0
    ],
)
def test_lbgp_reward_by_hand(d: float, theta: float, expected: float) -> None:
    assert demo.lbgp_reward(d, theta) == pytest.approx(expected)


def walker_scenario(seed: int = 0) -> demo.Scenario:
    return demo.synthetic_scenario(synthetic_walk(np.random.default_rng(seed), 8.0), "synthetic")


@pytest.mark.parametrize("method", ["no-prediction", "constant-velocity", "oracle"])
def test_episode_end_to_end(method: str) -> None:
    sc = walker_scenario()
    cfg = demo.SimConfig()
    preds = demo.predictions(method, sc.joints, sc.joints, None)
    ep = demo.run_episode(sc, "front", method, cfg, preds, sc.joints)
    assert len(ep.rewards) == len(demo.control_steps(len(sc.joints)))
    assert not ep.collided
    s = ep.summary()
    assert np.isfinite(s["reward"]) and s["min_distance"] > 0.3
    assert all(-1.0 <= r <= 1.0 for r in ep.rewards)


def test_study_with_the_rust_model(random_small: Path) -> None:
    """STPOTR (random weights: plumbing only), noise on, every start; the table and JSON build."""
    predictor = Predictor.load(random_small)
    sc = walker_scenario(1)
    cfg = demo.SimConfig(noise=0.01)
    st = demo.run_study([sc], cfg=cfg, predictor=predictor, show_progress=False)
    assert len(st.episodes) == len(demo.STARTS) * len(demo.METHODS)
    table = demo.markdown_table(st)
    assert "total reward" in table and "stpotr" in table
    js = demo.study_json(st)
    assert set(js["totals"]) == set(demo.METHODS)
    again = demo.run_study([sc], cfg=cfg, predictor=predictor, show_progress=False)
    assert [e.rewards for e in again.episodes] == [e.rewards for e in st.episodes]  # deterministic


def test_the_study_is_drawn_as_a_top_view_and_a_rerun_recording(random_small: Path, tmp_path: Path) -> None:
    """The demo's drawings (the `viz` extra, which the test extra installs): a PNG and an .rrd that
    grows with what it holds."""
    assert viz.available() == {"png": True, "rrd": True}
    st = demo.run_study(
        [walker_scenario(2)],
        cfg=demo.SimConfig(),
        predictor=Predictor.load(random_small),
        show_progress=False,
    )
    png = viz.plot_study(st, tmp_path / "top.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    one = viz.write_rrd(st, tmp_path / "one.rrd")
    every = viz.write_rrd(st, tmp_path / "every.rrd", starts=demo.STARTS)
    assert one.read_bytes()[:4] == b"RRF2" and every.read_bytes()[:4] == b"RRF2"
    assert every.stat().st_size > 2 * one.stat().st_size > 0  # every start's episodes are in it


def test_steer_shapes_keep_the_body() -> None:
    walk = synthetic_walk(np.random.default_rng(2), 12.0)
    for shape in demo.SHAPES:
        bent = demo.steer(walk, 30.0, shape)
        rel_a = np.linalg.norm(walk - walk[:, :1], axis=-1)
        rel_b = np.linalg.norm(bent - bent[:, :1], axis=-1)
        np.testing.assert_allclose(rel_a, rel_b, atol=1e-9)  # a rigid turn of each frame about its hip
    u = demo.steer(walk, 30.0, "u-shape")
    d = u[-1, 0, :2] - u[-30, 0, :2]
    start = u[30, 0, :2] - u[0, 0, :2]
    assert np.dot(d, start) < 0  # walking back the other way


def test_bad_sim_input() -> None:
    with pytest.raises(ValueError):
        demo.observations(np.zeros((10, 17, 3)), -0.1, 0)
    with pytest.raises(ValueError):
        demo.wanted_heading("zigzag", np.zeros(3))
    with pytest.raises(ValueError):
        demo.start_state(np.zeros(2), 0.0, "above", 1.5)


def test_the_study_reports_each_methods_facing_error(random_small: Path) -> None:
    """The facing error beside the reward: none for the oracle (it is told the truth), the held
    facing observed now for no prediction, and what each predictor's hip line says otherwise."""
    from stpotr import metrics

    sc = walker_scenario(3)
    st = demo.run_study([sc], starts=["front"], cfg=demo.SimConfig(), predictor=Predictor.load(random_small),
                        show_progress=False)  # fmt: skip
    tot = st.totals()
    keys = [f"facing_error_{h}" for h in ("0.5s", "1s", "2s")]
    assert all(tot["oracle"][k] == 0.0 for k in keys)
    steps = list(demo.control_steps(len(sc.joints), st.window))
    true = np.stack([sc.joints[t + 1 : t + 1 + st.window[1]] for t in steps])
    held = metrics.hold_facing_error(sc.joints[steps][:, None], true)
    assert [tot["no-prediction"][k] for k in keys] == pytest.approx(held[:, [4, 9, 19]].mean(axis=0))
    for m in ("stpotr", "constant-velocity"):
        assert all(0.0 < tot[m][k] <= 180.0 for k in keys)
    assert "facing error 0.5 / 1 / 2 s (deg)" in demo.markdown_table(st)
