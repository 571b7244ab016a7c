"""A whole study: every (scenario, start, method) episode of one configuration, and its totals."""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from ..metrics import facing_error, hold_facing_error
from ..skeleton import N_IN, N_OUT, frame_ahead
from .episodes import STARTS, Episode, SimConfig, clairvoyant_bound, run_episode, true_headings
from .methods import (
    CLAIRVOYANT,
    METHODS,
    Window,
    control_steps,
    observations,
    predictions,
    window_of,
)
from .paths import Scenario

Array = npt.NDArray[np.float64]

T = TypeVar("T")

# The predicted frame of each horizon the facing error is reported at (frames 0.1 s apart).
FACING_AT = {f"{s:g}s": frame_ahead(s) for s in (0.5, 1.0, 2.0)}


# ---------------------------------------------------------------------------------------------
# A whole study


def progress(items: Sequence[T], desc: str = "") -> Iterator[T]:
    """A progress bar on stderr that fits the terminal, plain lines without one (`stpotr.progress`)."""
    from ..progress import progress as bar_over

    yield from bar_over(items, desc)


@dataclass
class Study:
    """Every (scenario, start, method) episode of one configuration."""

    label: str
    config: SimConfig
    episodes: list[Episode]
    predictions: dict[tuple[str, str], Array | None]  # (scenario, method) -> predicted joints
    scenarios: dict[str, Scenario] = field(default_factory=dict)
    observed: dict[str, Array] = field(default_factory=dict)  # scenario -> observed joints
    window: Window = (N_IN, N_OUT)  # the model's (n_in, n_out)

    def wins(self, method: str = "oracle") -> float:
        """The share of (scenario, start) episodes in which `method` earns more than every
        predictor (the methods other than it and the clairvoyant bound)."""
        rivals = [m for m in dict.fromkeys(e.method for e in self.episodes) if m not in (method, CLAIRVOYANT)]
        by = {(e.scenario, e.start, e.method): e.total for e in self.episodes}
        keys = list(dict.fromkeys((e.scenario, e.start) for e in self.episodes))
        won = [all(by[(*k, method)] > by[(*k, r)] for r in rivals) for k in keys if (*k, method) in by]
        return float(np.mean(won)) if won else math.nan

    def facing_errors(self, method: str) -> dict[str, float]:
        """The mean angle (degrees) between the followed person's facing (hip line) that
        `method` predicted and the true one, at 0.5, 1 and 2 s, over every control step of
        every scenario (no prediction: the facing observed now, held); empty for the
        clairvoyant bound, which predicts nothing."""
        if method == CLAIRVOYANT:
            return {}
        errors = []
        for name, sc in self.scenarios.items():
            if (name, method) not in self.predictions:
                continue
            steps = list(control_steps(len(sc.joints), self.window))
            n_out = self.window[1]
            true = np.stack([sc.joints[t + 1 : t + 1 + n_out] for t in steps])
            pred = self.predictions[(name, method)]
            if pred is None:
                errors.append(hold_facing_error(self.observed[name][steps][:, None], true))
            else:
                errors.append(facing_error(pred[:, :n_out], true))
        if not errors:
            return {}
        e = np.concatenate(errors)
        return {f"facing_error_{h}": float(e[:, i].mean()) for h, i in FACING_AT.items()}

    def totals(self) -> dict[str, dict[str, float]]:
        out: dict[str, dict[str, float]] = {}
        for m in dict.fromkeys(e.method for e in self.episodes):
            eps = [e for e in self.episodes if e.method == m]
            s = [e.summary() for e in eps]
            d = np.concatenate([e.distance for e in eps])
            b = np.concatenate([e.bearing for e in eps])
            out[m] = {
                "reward": float(sum(e.total for e in eps)),
                "collisions": float(sum(e.collided for e in eps)),
                "episodes": float(len(eps)),
                "distance_mean": float(np.mean([x["distance_mean"] for x in s])),
                "bearing_abs_mean": float(np.mean([x["bearing_abs_mean"] for x in s])),
                "time_in_zone": float(np.mean([x["time_in_zone"] for x in s])),
                "infeasible_steps": float(sum(x["infeasible_steps"] for x in s)),
                "near_misses": float(sum(x["near_misses"] for x in s)),
                "bystander_near_misses": float(sum(x["bystander_near_misses"] for x in s)),
                "behind": float(np.mean([x["behind"] for x in s])),
                # Pooled over every step of every episode.
                **{f"distance_p{q}": float(np.percentile(d, q)) for q in (10, 50, 90)},
                **{f"bearing_abs_p{q}": float(np.percentile(np.abs(b), q)) for q in (50, 90)},
                **self.facing_errors(m),
            }
        return out


def run_study(
    scenarios: Sequence[Scenario],
    methods: Iterable[str] = METHODS,
    starts: Iterable[str] = STARTS,
    cfg: SimConfig | None = None,
    predictor: Any | None = None,
    label: str = "follow-ahead",
    show_progress: bool = True,
    reuse: dict[tuple[str, ...], Episode] | None = None,
) -> Study:
    """Every (scenario, start, method) episode. Bystanders (``Scenario.others``) are observed
    with their own noise and predicted by the same method as the person followed.

    The clairvoyant bound does not depend on the observation noise: given ``reuse`` (a dict
    shared between studies), its episodes are computed once per scenario, start, robot and
    controller and taken from there after."""
    cfg = cfg or SimConfig()
    methods, starts = list(methods), list(starts)
    controllers = {m: cfg.controller(m) for m in methods}
    window = window_of(predictor)
    episodes: list[Episode] = []
    preds: dict[tuple[str, str], Array | None] = {}
    jobs = [(s, st, m) for s in scenarios for st in starts for m in methods]
    cache: dict[str, tuple[Array, Array, list[Array]]] = {}
    others: dict[tuple[str, str], list[tuple[Array | None, Array]]] = {}
    # scenario -> the oracle's predictions of everyone (the clairvoyant bound's second start)
    true_futures: dict[str, tuple[Array | None, list[tuple[Array | None, Array]]]] = {}
    it: Iterable[tuple[Scenario, str, str]] = progress(jobs, label) if show_progress else jobs
    for scenario, start, method in it:
        if scenario.name not in cache:
            seed = cfg.seed + sum(map(ord, scenario.name))
            cache[scenario.name] = (
                observations(scenario.joints, cfg.noise, seed),
                true_headings(scenario.joints),
                [observations(o, cfg.noise, seed + 1000 * (i + 1)) for i, o in enumerate(scenario.others)],
            )
        observed, headings, observed_others = cache[scenario.name]
        key = (scenario.name, method)
        if key not in preds:
            frames = cfg.clairvoyant.horizon
            preds[key] = predictions(method, scenario.joints, observed, predictor, clairvoyant_frames=frames)
            others[key] = [
                (predictions(method, o, oo, predictor, clairvoyant_frames=frames), oo)
                for o, oo in zip(scenario.others, observed_others, strict=True)
            ]
        if method == CLAIRVOYANT:
            # It sees the people as they are (no observation noise), so one run serves every noise;
            # it depends on both controllers it starts from and what they are told of the people.
            sig = (
                scenario.name, start, repr(cfg.limits), repr(cfg.controller_config(cfg.clairvoyant)),
                repr(cfg.controller_config()), str(cfg.now_velocity_frames),
            )  # fmt: skip
            if reuse is not None and sig in reuse:
                episodes.append(reuse[sig])
                continue
            truths = [(p, o) for (p, _), o in zip(others[key], scenario.others, strict=True)]
            online = run_episode(
                scenario, start, method, cfg, preds[key], scenario.joints, controllers[method], headings,
                window, truths,
            )  # fmt: skip
            # The bound starts from it and from the default controller with the true future.
            if scenario.name not in true_futures:
                true_futures[scenario.name] = (
                    predictions("oracle", scenario.joints, scenario.joints, predictor),
                    [(predictions("oracle", o, o, predictor), o) for o in scenario.others],
                )
            oracle, told = true_futures[scenario.name]
            seen = run_episode(
                scenario, start, "oracle", cfg, oracle, scenario.joints, cfg.controller("oracle"), headings,
                window, told,
            )  # fmt: skip
            ep = clairvoyant_bound(scenario, start, cfg, [online, seen], headings, window)
            if reuse is not None:
                reuse[sig] = ep
            episodes.append(ep)
            continue
        episodes.append(
            run_episode(
                scenario,
                start,
                method,
                cfg,
                preds[key],
                observed,
                controllers[method],
                headings,
                window,
                others[key],
            )  # fmt: skip
        )
    observed_by_name = {name: obs for name, (obs, _, _) in cache.items()}
    return Study(label, cfg, episodes, preds, {s.name: s for s in scenarios}, observed_by_name, window)
