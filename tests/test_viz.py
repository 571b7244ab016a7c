"""Pictures a person reads without the code: what each mark and number is, axes with units."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stpotr import demo
from stpotr.demo import viz
from stpotr.skeleton import DT
from stpotr.train.dataset import synthetic_walk

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def study() -> demo.Study:
    """Two paths (rows) and two robot starts (columns); no model needed."""
    walk = synthetic_walk(np.random.default_rng(7), 7.0)
    scenarios = [
        demo.synthetic_scenario(walk, "walk-a"),
        demo.synthetic_scenario(walk[::-1].copy(), "walk-b"),
    ]
    return demo.run_study(
        scenarios, ("no-prediction", "oracle"), ("left", "front"), label="a study", show_progress=False
    )


def texts(legend: Any) -> list[str]:
    return [t.get_text() for t in legend.get_texts()]


def test_the_legends_say_reward_and_explain_the_marks(study: demo.Study) -> None:
    fig = viz.top_views(study)
    panels = fig.axes
    assert len(panels) == 4
    for ax in panels:
        legend = ax.get_legend()
        assert legend.get_title().get_text() == "total reward"
        shown = texts(legend)
        assert len(shown) == 2 and all(": " in t for t in shown)
    by = {(e.scenario, e.start, e.method): e for e in study.episodes}
    assert f"oracle: {by['walk-a', 'left', 'oracle'].total:.0f}" in texts(panels[0].get_legend())
    key = " | ".join(texts(fig.legends[0]))
    for mark in ("the person's path", "the person at the first control step", "robot start", "every 2 s"):
        assert mark in key, key
    assert "joined to the person" in key
    assert "reward" in fig._suptitle.get_text() and fig._suptitle.get_text().startswith("a study")


def test_one_title_per_column_and_one_label_per_row(study: demo.Study) -> None:
    fig = viz.top_views(study)
    top, bottom = fig.axes[:2], fig.axes[2:]
    assert [ax.get_title() for ax in top] == ["robot starts left", "robot starts front"]
    assert [ax.get_title() for ax in bottom] == ["", ""]  # not repeated on every panel
    assert [ax.get_ylabel() for ax in fig.axes] == ["walk-a\ny (m)", "y (m)", "walk-b\ny (m)", "y (m)"]
    assert all(ax.get_xlabel() == "x (m)" for ax in fig.axes)


def test_robot_and_person_are_joined_at_the_same_instants_every_2_s(study: demo.Study) -> None:
    from matplotlib.collections import LineCollection

    fig = viz.top_views(study)
    every = round(viz.TIME_MARK_S / DT)
    assert every == 20
    ax = fig.axes[0]  # walk-a, robot starts left
    joins = [c for c in ax.collections if isinstance(c, LineCollection)]
    episodes = [e for e in study.episodes if (e.scenario, e.start) == ("walk-a", "left")]
    assert len(joins) == len(episodes) == 2
    for lines, e in zip(joins, episodes, strict=True):
        robot, human = np.asarray(e.robot)[:, :2], np.asarray(e.human)[:, :2]
        same = np.arange(0, len(robot), every)
        assert len(same) >= 3
        segments = np.asarray(lines.get_segments())
        np.testing.assert_allclose(segments[:, 0], robot[same])
        np.testing.assert_allclose(segments[:, 1], human[same])


def test_the_png_is_written(study: demo.Study, tmp_path: Path) -> None:
    png = viz.plot_study(study, tmp_path / "top.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_accuracy_plots_label_their_axes_with_units(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    from training import evaluate

    kept: list[Any] = []
    monkeypatch.setattr(plt, "close", kept.append)
    curve = list(np.linspace(0.05, 0.5, 20))
    per_frame = {"trajectory": curve, "pose": curve, "pose_mpjpe": curve}
    results = {"set": {"stpotr": {"per_frame": per_frame}, "zero velocity": {"per_frame": per_frame}}}
    evaluate.plot_horizon(results, tmp_path / "h.png", {"stpotr": True, "zero velocity": True})
    (fig,) = kept
    assert fig._suptitle is not None and fig._suptitle.get_text()
    for ax in fig.axes:
        assert ax.get_xlabel() == "prediction horizon (s ahead of the last observed frame)"
        assert ax.get_ylabel().endswith("(m)") and "error" in ax.get_ylabel()
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "hip position error (m)",
        "pose error: norm of the 48 hip-relative values (m)",
        "mean per-joint position error (m)",
    ]
    assert fig.axes[0].get_legend().get_title().get_text() == "method"
