"""Walks the data does not have: real walking steered along random paths and re-timed (training only).

The permissive recordings hold about a minute of walking, from two bodies, mostly straight and
at one speed. `synthetic_walks` makes more from every walking body there is, deterministically
from a seed, by the same rule `stpotr demo` uses to bend its walk (`stpotr.demo.steer_along`):

- **re-timed**: the take is played at a rate that changes every 1.5-4 s (`hold`; stops 0, slow 0.5-0.8,
  normal 0.8-1.2, brisk 1.2-1.5x), with 0.4-1 s ramps between; a stop freezes the body and its hip;
- **stride**: the hip's steps are lengthened or shortened by 0.8-1.25x, so cadence and speed vary
  apart, as they do between people;
- **steered**: the body's facing follows a random path of straight stretches, arcs (0.15-0.8
  rad/s), sharp turns (1.5-3 rad/s for up to a second) and turns on the spot (during stops);
  the hip path is rebuilt from the take's own steps turned the same way.

Every source body is drawn equally often, whatever its length; loops (DeepMimic) are tiled, other
takes limit a walk to their own length. Output: 10 Hz `Recording`s, one per walk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stpotr import data as sd
from stpotr.demo.paths import body_heading, steer_along
from stpotr.skeleton import RATE

WALK_SECONDS = 20.0
MIN_SECONDS = 2.5  # a shorter walk (from a short take) holds no window: dropped
STEADY_TURN = 0.3  # rad/s: the sharpest curve of a steady walk
# The DeepMimic clips that are walks (their humanoid's only walking; 0walk_forward is a test take).
DEEPMIMIC_WALKS = (
    "deepmimic/humanoid3d_walk",
    "deepmimic/0walk_forward",
    "deepmimic/turn_left0",
    "deepmimic/turn_left1",
    "deepmimic/turn_right0",
    "deepmimic/turn_right1",
)
# A gait cycle whose end pose is farther from its start than this (mean joint distance, m) does
# not loop cleanly: its take is not used.
MAX_CYCLE_MISMATCH = 0.05
# Hip speed (m/s, smoothed over 0.5 s) and duration from which a stretch of a take is walking.
WALKING_SPEED, WALKING_SECONDS = 0.4, 1.5


@dataclass(frozen=True)
class WalkSource:
    """A stretch of real walking: (T, 17, 3) at ``fps``; ``loop``: tileable (DeepMimic)."""

    name: str
    body: str  # the same person's takes share a body
    joints: np.ndarray
    fps: float
    loop: bool


def gait_cycle(joints: np.ndarray, fps: float) -> tuple[int, int, float] | None:
    """The stretch [i, j] of 0.8-1.6 s whose end best matches its start (hip-relative poses, each
    frame turned to face +x, at i and j and 0.1 s after each), as (i, j, mean joint mismatch in
    m): one gait cycle, tileable like a DeepMimic loop. None if the take is shorter than a cycle."""
    rel = joints - joints[:, :1]
    across = joints[:, 4, :2] - joints[:, 1, :2]
    facing = np.arctan2(-across[:, 0], across[:, 1])
    c, s = np.cos(-facing)[:, None], np.sin(-facing)[:, None]
    body = np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1], rel[..., 2]], -1)
    lo, hi = int(0.8 * fps), int(1.6 * fps)
    lag = max(1, round(0.1 * fps))  # poses 0.1 s later must match too: the same motion, not a mirror
    best = None
    for i in range(0, len(joints) - lo - lag):
        j = np.arange(i + lo, min(i + hi, len(joints) - 1 - lag) + 1)
        if len(j) == 0:
            break
        err = (
            np.linalg.norm(body[j] - body[i], axis=-1).mean(axis=-1)
            + np.linalg.norm(body[j + lag] - body[i + lag], axis=-1).mean(axis=-1)
        ) / 2
        k = int(np.argmin(err))
        if best is None or err[k] < best[2]:
            best = (i, int(j[k]), float(err[k]))
    return best


def walking_stretches(rec: sd.Recording, body: str) -> list[WalkSource]:
    """The stretches of a take where the hip moves at walking speed for long enough."""
    hip = rec.joints[:, 0, :2]
    w = max(1, round(0.25 * rec.fps))
    speed = np.zeros(len(hip))
    if len(hip) > 2 * w:
        speed[w:-w] = np.linalg.norm(hip[2 * w :] - hip[: -2 * w], axis=-1) * rec.fps / (2 * w)
    moving = speed >= WALKING_SPEED
    out, start = [], None
    for i, m in enumerate([*moving, False]):
        if m and start is None:
            start = i
        elif not m and start is not None:
            if (i - start) / rec.fps >= WALKING_SECONDS:
                out.append(WalkSource(f"{rec.name}[{start}:{i}]", body, rec.joints[start:i], rec.fps, False))
            start = None
    return out


def body_of(name: str) -> str:
    """Who performs a recording: takes of one person share a body (the recording's source folder,
    but DART's two takes are two people and each LAFAN1 take has its own actors)."""
    folder, _, stem = name.partition("/")
    if folder == "c3d":
        return "c3d/" + (stem if stem.startswith("dart_") else stem.split("_")[0])
    return name if folder == "lafan1" else folder


def sources(names: list[str]) -> list[WalkSource]:
    """Walk sources of named recordings (see `sources_of`)."""
    return sources_of([sd.load_recording(n) for n in names])


def sources_of(recs: list[sd.Recording]) -> list[WalkSource]:
    """Walk sources: DeepMimic walker clips whole (loops), takes that walk throughout whole, others
    by walking stretch. Only DeepMimic's walks loop; its other clips (runs, dances) are not walks."""
    out: list[WalkSource] = []
    for rec in recs:
        name = rec.name
        body = body_of(name)
        if name.startswith("deepmimic/"):
            if name in DEEPMIMIC_WALKS:
                out.append(WalkSource(name, body, rec.joints, rec.fps, True))
            continue
        hip = rec.joints[:, 0, :2]
        mean_speed = np.linalg.norm(hip[-1] - hip[0]) / max(rec.duration, 1e-9)
        if mean_speed >= WALKING_SPEED and rec.duration >= WALKING_SECONDS:
            stretches = [WalkSource(name, body, rec.joints, rec.fps, False)]
        else:
            stretches = walking_stretches(rec, body)
        for st in stretches:  # each as its best gait cycle, looped, if it has a clean one
            cycle = gait_cycle(st.joints, st.fps)
            if cycle is not None and cycle[2] <= MAX_CYCLE_MISMATCH:
                i, j, _ = cycle
                out.append(WalkSource(f"{st.name}<cycle {i}:{j}>", body, st.joints[i : j + 1], st.fps, True))
    return out


HOLD = (1.5, 4.0)  # s: how long a speed (and a stride) is held, by default


def _profile(
    rng: np.random.Generator, n: int, fps: float, draw, ramp: tuple[float, float], hold_s: tuple[float, float]
) -> np.ndarray:
    """A piecewise-constant profile of `draw()` values held for `hold_s` seconds (uniform),
    joined by linear ramps."""
    knots_t, knots_v = [0.0], [draw()]
    t = 0.0
    while t < n / fps:
        hold = rng.uniform(*hold_s)
        r = rng.uniform(*ramp)
        knots_t += [t + hold, t + hold + r]
        knots_v += [knots_v[-1], draw()]
        t += hold + r
    return np.interp(np.arange(n) / fps, knots_t, knots_v)


def _rate(rng: np.random.Generator) -> float:
    kind = rng.choice(4, p=[0.12, 0.23, 0.45, 0.20])
    return float([0.0, rng.uniform(0.5, 0.8), rng.uniform(0.8, 1.2), rng.uniform(1.2, 1.5)][kind])


def _turn_rate(rng: np.random.Generator, stopped: bool) -> float:
    """rad/s of one stretch of the path."""
    sign = rng.choice([-1.0, 1.0])
    if stopped:  # turning on the spot, or standing
        return float(sign * rng.uniform(0.5, 2.0)) if rng.random() < 0.5 else 0.0
    kind = rng.choice(3, p=[0.4, 0.45, 0.15])
    return float(sign * [0.0, rng.uniform(0.15, 0.8), rng.uniform(1.5, 3.0)][kind])


def synthetic_walk(
    src: WalkSource,
    rng: np.random.Generator,
    seconds: float = WALK_SECONDS,
    steady: bool = False,
    hold: tuple[float, float] = HOLD,
) -> np.ndarray | None:
    """One steered, re-timed walk (T, 17, 3) at 10 Hz from a source; None if the source is too
    short. `steady`: played as recorded, steered along gentle curves only (up to STEADY_TURN)."""
    n = int(seconds * RATE)
    if steady:
        rate = np.ones(n)
    else:
        rate = _profile(rng, n, RATE, lambda: _rate(rng), (0.4, 1.0), hold)
    clock = np.concatenate([[0.0], np.cumsum(rate[:-1])]) / RATE  # source seconds at each output frame
    joints = src.joints
    need = int(math.ceil(clock[-1] * src.fps)) + 2
    if src.loop:
        joints = sd.tile_loop(joints, need)
    if len(joints) < need:  # a take: keep the part of the walk it covers
        keep = int(np.searchsorted(clock, (len(joints) - 2) / src.fps))
        if keep < MIN_SECONDS * RATE:
            return None
        n, rate, clock = keep, rate[:keep], clock[:keep]
    walk = sd.at_frames(joints, clock * src.fps, snap=0.0)
    own = body_heading(walk, RATE)
    # Turn rates per stretch (a stop can turn on the spot), integrated into the facing to follow.
    stopped = rate < 0.05
    turn = np.zeros(n)
    i = 0
    while i < n:
        length = int(rng.uniform(0.5, 3.0) * RATE)
        if steady:
            turn[i : i + length] = rng.uniform(-STEADY_TURN, STEADY_TURN)
            i += length
            continue
        turn[i : i + length] = _turn_rate(rng, bool(stopped[i]))
        if abs(turn[i]) >= 1.5 and not stopped[i]:  # sharp turns last up to a second
            turn[i + int(RATE) : i + length] = 0.0
        i += length
    heading = own[0] + np.concatenate([[0.0], np.cumsum(turn[:-1])]) / RATE
    stride = np.ones(n)
    if not steady:
        stride = _profile(rng, n, RATE, lambda: float(rng.uniform(0.8, 1.25)), (0.5, 1.0), hold)
    return steer_along(walk, RATE, heading, stride, own=own)


def synthetic_walks(
    srcs: list[WalkSource], minutes: float, seed: int, hold: tuple[float, float] = HOLD
) -> list[sd.Recording]:
    """About `minutes` of steered, re-timed walks at 10 Hz, every body drawn equally often; each
    speed held for `hold` seconds."""
    if not srcs:
        return []
    rng = np.random.default_rng([seed, 7919])
    bodies = sorted({s.body for s in srcs})
    out: list[sd.Recording] = []
    total, tries = 0.0, 0
    while total < minutes * 60.0 and tries < 100000:
        tries += 1
        body = bodies[int(rng.integers(len(bodies)))]
        pool = [s for s in srcs if s.body == body]
        src = pool[int(rng.integers(len(pool)))]
        walk = synthetic_walk(src, rng, hold=hold)
        if walk is None:
            continue
        total += len(walk) / RATE
        out.append(
            sd.Recording(
                name=f"walks/{len(out)}:{src.name}",
                fps=RATE,
                joints=np.ascontiguousarray(walk),
                licence="as its source",
                source=f"python/stpotr/train/walks.py from {src.name}",
                permissive=True,
            )
        )
    return out


def steady_walks(srcs: list[WalkSource], per_body: int, seed: int, seconds: float = 12.0) -> list[np.ndarray]:
    """`per_body` steady walks (10 Hz) of each body: the validation of what a follow-ahead robot
    meets most, a person walking on at their own pace along a gently curving path."""
    rng = np.random.default_rng([seed, 104729])
    out = []
    for body in sorted({s.body for s in srcs}):
        pool = [s for s in srcs if s.body == body]
        for k in range(per_body):
            walk = synthetic_walk(pool[k % len(pool)], rng, seconds, steady=True)
            if walk is not None:
                out.append(walk)
    return out
