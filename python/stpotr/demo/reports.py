"""A study as JSON and as Markdown tables."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np
import numpy.typing as npt

from .methods import CLAIRVOYANT
from .study import FACING_AT, Study

Array = npt.NDArray[np.float64]


def _plain(value: Any) -> Any:
    """A config field as JSON: the core's follow-ahead types by their fields."""
    return value.as_dict() if hasattr(value, "as_dict") else value


def study_json(study: Study) -> dict[str, Any]:
    return {
        "label": study.label,
        "config": {f.name: _plain(getattr(study.config, f.name)) for f in fields(study.config)},
        "totals": study.totals(),
        "episodes": [
            {"scenario": e.scenario, "start": e.start, "method": e.method, "ended": e.ended, **e.summary()}
            for e in study.episodes
        ],
    }


def markdown_table(study: Study) -> str:
    """Table 3 of the paper, our way: reward per (scenario, start) and method, then totals."""
    methods = list(dict.fromkeys(e.method for e in study.episodes))
    rows = list(dict.fromkeys((e.scenario, e.start) for e in study.episodes))
    by = {(e.scenario, e.start, e.method): e for e in study.episodes}
    lines = [
        f"### {study.label}",
        "",
        "| scenario | start | " + " | ".join(methods) + " |",
        "|---|---|" + "---:|" * len(methods),
    ]
    for sc, st in rows:
        cells = []
        for m in methods:
            e = by.get((sc, st, m))
            cells.append("" if e is None else f"{e.total:.1f}" + (" (C)" if e.collided else ""))
        lines.append(f"| {sc} | {st} | " + " | ".join(cells) + " |")
    tot = study.totals()
    for key, fmt, name in [
        ("reward", "{:.1f}", "**total reward**"),
        ("collisions", "{:.0f}", "collisions"),
        ("time_in_zone", "{:.2f}", "time in zone"),
        ("distance_mean", "{:.2f}", "mean distance (m)"),
        ("bearing_abs_mean", "{:.1f}", "mean abs bearing (deg)"),
    ]:
        lines.append(f"| {name} | | " + " | ".join(fmt.format(tot[m][key]) for m in methods) + " |")
    facing = [
        " / ".join(f"{tot[m][f'facing_error_{h}']:.1f}" for h in FACING_AT) if m != CLAIRVOYANT else ""
        for m in methods
    ]
    lines.append("| facing error 0.5 / 1 / 2 s (deg) | | " + " | ".join(facing) + " |")
    return "\n".join(lines)


def episode_details(study: Study) -> str:
    """Per-episode mean +- std of distance and bearing, collisions, time in the zone."""
    lines = [
        "| scenario | start | method | reward | distance (m) | abs bearing (deg) | in zone | collided |",
        "|---|---|---|---:|---:|---:|---:|---|",
    ]
    for e in study.episodes:
        s = e.summary()
        lines.append(
            f"| {e.scenario} | {e.start} | {e.method} | {s['reward']:.1f} | "
            f"{s['distance_mean']:.2f} +- {s['distance_std']:.2f} | "
            f"{s['bearing_abs_mean']:.1f} +- {s['bearing_abs_std']:.1f} | {s['time_in_zone']:.2f} | "
            f"{'yes' if e.collided else 'no'} |"
        )
    return "\n".join(lines)
