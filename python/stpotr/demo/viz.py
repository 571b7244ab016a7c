"""Pictures of the follow-ahead simulation: PNG top views (matplotlib) and a rerun recording.

Both libraries are optional (``pip install stpotr[viz]``): each function imports its own and
raises ``ImportError`` with the install hint when it is missing; ``available()`` says which are.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..skeleton import DT
from .study import Study

METHOD_COLOURS = {
    "stpotr": "#d62728",
    "no-prediction": "#7f7f7f",
    "constant-velocity": "#1f77b4",
    "oracle": "#2ca02c",
    "fitted-velocity": "#9467bd",
    "clairvoyant": "#000000",
}
TIME_MARK_S = 2.0  # a dot on every path every this many seconds, the same times on each


HINT = "install the optional extra: pip install 'stpotr[viz]'"


def available() -> dict[str, bool]:
    return {
        name: importlib.util.find_spec(mod) is not None
        for name, mod in [("png", "matplotlib"), ("rrd", "rerun")]
    }


def plot_study(study: Study, path: str | Path, title: str | None = None) -> Path:
    """One PNG of ``top_views``."""
    fig = top_views(study, title)  # first: it selects the backend, or says what to install
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90, format="png")
    plt.close(fig)
    return path


def top_views(study: Study, title: str | None = None) -> Any:
    """A matplotlib figure: a top view per (scenario, start) with the person's path and every
    method's robot path. Rows are the scenarios, columns the robot's starts; the figure's legend
    explains the marks, each panel's gives each method's total reward in that episode."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.collections import LineCollection
        from matplotlib.lines import Line2D
    except ImportError as err:
        raise ImportError(f"PNG top views need matplotlib: {HINT}") from err
    rows = list(dict.fromkeys(e.scenario for e in study.episodes))
    cols = list(dict.fromkeys(e.start for e in study.episodes))
    height = 4.0 * len(rows) + 1.2  # + the title and the figure's legend
    fig, axes = plt.subplots(len(rows), len(cols), figsize=(4.2 * len(cols), height), squeeze=False)
    every = max(1, round(TIME_MARK_S / DT))
    marks = f"every {TIME_MARK_S:g} s"
    bystanders = collisions = False
    for e in study.episodes:
        row, col = rows.index(e.scenario), cols.index(e.start)
        ax = axes[row][col]
        human = np.asarray(e.human)
        robot = np.asarray(e.robot)
        if not ax.lines:  # the person once per panel
            full = study.scenarios[e.scenario].joints[:, 0] if e.scenario in study.scenarios else human
            ax.plot(full[:, 0], full[:, 1], color="black", lw=2.5, alpha=0.25)
            ax.plot(human[0, 0], human[0, 1], "ko", ms=6)
            seen = human[::every]
            ax.plot(seen[:, 0], seen[:, 1], "k.", ms=5)
            for i, (x, y) in enumerate(seen[:, :2]):
                ax.annotate(f"{i * TIME_MARK_S:g}s", (x, y), fontsize=6, alpha=0.7)
            for o in study.scenarios[e.scenario].others if e.scenario in study.scenarios else ():
                crossing = o[e.first_frame : e.first_frame + len(human), 0]
                ax.plot(crossing[:, 0], crossing[:, 1], color="brown", lw=1.5, alpha=0.4)
                ax.plot(crossing[::every, 0], crossing[::every, 1], ".", color="brown", ms=4)
                bystanders = True
            # One title per column and one label per row, not a title on every panel.
            if row == 0:
                ax.set_title(f"robot starts {e.start}")
            ax.set_ylabel(f"{e.scenario}\ny (m)" if col == 0 else "y (m)")
        colour = METHOD_COLOURS.get(e.method)
        ax.plot(robot[:, 0], robot[:, 1], "-", color=colour, lw=1.3, label=f"{e.method}: {e.total:.0f}")
        # The robot and the person at the same instants, joined by a thin line.
        same = np.arange(0, min(len(robot), len(human)), every)
        ax.plot(robot[same, 0], robot[same, 1], ".", color=colour, ms=4)
        pairs = np.stack([robot[same, :2], human[same, :2]], axis=1)
        ax.add_collection(LineCollection(list(pairs), colors=colour or "black", linewidths=0.5, alpha=0.3))
        ax.plot(robot[0, 0], robot[0, 1], "s", color=colour, ms=4)
        if e.collided:
            ax.plot(robot[-1, 0], robot[-1, 1], "x", color=colour, ms=10, mew=2)
            collisions = True
    for ax in axes.flat:
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best", title="total reward", title_fontsize=7)
        ax.set_xlabel("x (m)")
    key = [
        Line2D([], [], color="black", lw=2.5, alpha=0.25, label="the person's path"),
        Line2D(
            [], [], color="black", marker="o", ls="none", ms=6, label="the person at the first control step"
        ),
        Line2D(
            [], [], color="0.4", marker="s", ls="none", ms=4, label="robot start (in its method's colour)"
        ),
        Line2D([], [], color="black", marker=".", ls="none", ms=5, label=f"the person {marks} (0s, 2s, ...)"),
        Line2D(
            [],
            [],
            color="0.4",
            marker=".",
            lw=0.5,
            alpha=0.6,
            ms=5,
            label=f"the robot {marks}, joined to the person",
        ),
    ]
    if collisions:
        key.append(Line2D([], [], color="0.4", marker="x", ls="none", ms=8, mew=2, label="collision"))
    if bystanders:
        key.append(Line2D([], [], color="brown", lw=1.5, alpha=0.4, label=f"bystander (dots {marks})"))
    fig.legend(handles=key, loc="lower center", ncol=min(len(key), 4), fontsize=8, frameon=False)
    fig.suptitle(
        f"{title or study.label}\ntop view; each panel's legend: the total reward of each method "
        "(LBGP's per-step reward summed over the episode)",
        fontsize=10,
    )
    fig.tight_layout(rect=(0.0, 0.7 / height, 1.0, 1.0))
    return fig


def _bones(joints: np.ndarray) -> list[np.ndarray]:
    from ..data import PARENTS

    return [np.stack([joints[p], joints[c]]) for c, p in enumerate(PARENTS) if p >= 0]


def _arrow(rr: Any, x: float, y: float, z: float, theta: float, length: float, rgb: tuple[int, ...]) -> Any:
    """A horizontal rerun arrow of `length` from (x, y, z) pointing along `theta`."""
    return rr.Arrows3D(
        vectors=[[length * math.cos(theta), length * math.sin(theta), 0]], origins=[[x, y, z]], colors=[rgb]
    )


def write_rrd(
    study: Study,
    path: str | Path,
    starts: Sequence[str] = ("front",),
    method: str = "stpotr",
    every_predicted: int = 4,
) -> Path:
    """A rerun recording over time (timeline ``sim_time``): per scenario and start, the true skeleton,
    the observed window, ``method``'s predicted skeletons over the next 2 s (every
    ``every_predicted``-th frame) and predicted hip path, the true future hip path, and every method's
    robot, path and goal."""
    try:
        import rerun as rr
    except ImportError as err:
        raise ImportError(f"the .rrd recording needs rerun-sdk: {HINT}") from err
    rec = rr.RecordingStream("stpotr_follow_ahead")
    by = {(e.scenario, e.start, e.method): e for e in study.episodes}
    for scenario_name, scenario in study.scenarios.items():
        truth = scenario.joints
        observed = study.observed.get(scenario_name, truth)
        for start in starts:
            eps = [e for (sc, st, _), e in by.items() if sc == scenario_name and st == start]
            if not eps:
                continue
            root = f"world/{scenario_name}/{start}"
            rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            rec.log(
                f"{root}/human/path",
                rr.LineStrips3D([truth[:, 0] * [1, 1, 0]], colors=[(90, 90, 90)], radii=0.01),
                static=True,
            )
            preds = study.predictions.get((scenario_name, method))
            n_steps = max(len(e.rewards) for e in eps)
            t0 = eps[0].first_frame
            for n in range(n_steps + 1):
                t = t0 + n
                rec.set_time("sim_time", duration=n * DT)
                rec.log(
                    f"{root}/human/truth",
                    rr.LineStrips3D(_bones(truth[t]), colors=[(20, 20, 20)], radii=0.012),
                )
                window = observed[max(0, t - study.window[0] + 1) : t + 1]
                rec.log(
                    f"{root}/human/observed",
                    rr.LineStrips3D(
                        [b for f in window for b in _bones(f)], colors=[(120, 120, 255)], radii=0.006
                    ),
                )
                future = truth[t + 1 : t + 21, 0]
                rec.log(
                    f"{root}/human/true_future",
                    rr.LineStrips3D([future], colors=[(40, 160, 40)], radii=0.015),
                )
                if preds is not None and n < len(preds):
                    p = preds[n]
                    rec.log(
                        f"{root}/human/predicted",
                        rr.LineStrips3D(
                            [b for f in p[every_predicted - 1 :: every_predicted] for b in _bones(f)],
                            colors=[(214, 39, 40, 120)],
                            radii=0.006,
                        ),
                    )
                    rec.log(
                        f"{root}/human/predicted_path",
                        rr.LineStrips3D([p[:, 0]], colors=[(214, 39, 40)], radii=0.015),
                    )
                for e in eps:
                    if n >= len(e.robot):
                        continue
                    colour = METHOD_COLOURS.get(e.method) or "#000000"
                    rgb = tuple(int(colour[i : i + 2], 16) for i in (1, 3, 5))
                    x, y, th = e.robot[n]
                    base = f"{root}/robot/{e.method}"
                    rec.log(f"{base}/body", rr.Points3D([[x, y, 0.1]], radii=0.2, colors=[rgb]))
                    rec.log(f"{base}/heading", _arrow(rr, x, y, 0.1, th, 0.4, rgb))
                    path_xy = np.asarray(e.robot[: n + 1])
                    path3 = np.column_stack([path_xy[:, 0], path_xy[:, 1], np.full(len(path_xy), 0.02)])
                    rec.log(f"{base}/path", rr.LineStrips3D([path3], colors=[rgb], radii=0.01))
                    if n < len(e.goals):
                        gx, gy, gth = e.goals[n]
                        rec.log(f"{base}/goal", _arrow(rr, gx, gy, 0.02, gth, 0.3, rgb))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec.save(str(path))
    rec.flush()  # the file complete (footer included) before it is moved into place
    rec.disconnect()
    return path


def describe(paths: Sequence[Any]) -> str:
    return ", ".join(str(p) for p in paths)
