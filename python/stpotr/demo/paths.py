"""Human paths from real motion capture: a real walk bent along the demo's straight, S and U
paths (`steer`), its body motion kept; and scenarios from any walk."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..skeleton import RATE

Array = npt.NDArray[np.float64]


SHAPES = ("straight", "s-shape", "u-shape")

# ---------------------------------------------------------------------------------------------
# Human paths from real motion capture


def body_heading(joints: Array, fps: float, window_s: float = 0.5) -> Array:
    """Unwrapped facing direction (the hip line turned forward), averaged over +-window_s so the
    gait's hip swing cancels; defined when standing too, unlike the travel direction."""
    across = joints[:, 4, :2] - joints[:, 1, :2]
    h = np.unwrap(np.arctan2(-across[:, 0], across[:, 1]))
    w = max(1, round(window_s * fps))
    padded = np.concatenate([np.full(w, h[0]), h, np.full(w, h[-1])])
    kernel = np.ones(2 * w + 1) / (2 * w + 1)
    return np.convolve(padded, kernel, mode="valid")


def _rotate_about_hip(frame: Array, angle: float, new_hip_xy: Array) -> Array:
    c, s = math.cos(angle), math.sin(angle)
    rel = frame[:, :2] - frame[0, :2]
    out = frame.copy()
    out[:, 0] = new_hip_xy[0] + c * rel[:, 0] - s * rel[:, 1]
    out[:, 1] = new_hip_xy[1] + s * rel[:, 0] + c * rel[:, 1]
    return out


def wanted_heading(shape: str, t: Array) -> Array:
    """The path's heading (rad) over time (s), relative to its start."""
    if shape == "straight":
        return np.zeros_like(t)
    if shape == "s-shape":
        # Straight for 2 s, then one full sine period of +-55 degrees over 10 s: left, then right.
        u = np.clip((t - 2.0) / 10.0, 0.0, 1.0)
        return np.radians(55.0) * np.sin(2 * np.pi * u)
    if shape == "u-shape":
        # Straight for 3 s, a smooth 180-degree left turn over 6 s, then straight back.
        u = np.clip((t - 3.0) / 6.0, 0.0, 1.0)
        return np.pi * u * u * (3 - 2 * u)
    raise ValueError(f"shape must be one of {SHAPES}, got {shape!r}")


def steer(joints: Array, fps: float, shape: str) -> Array:
    """Bend a walk along ``shape``: each frame re-rotated about its hip, the hip path rebuilt from the
    walk's own steps turned by the same angle (see the module docstring)."""
    own = body_heading(joints, fps)
    t = np.arange(len(joints)) / fps
    # The take's mean heading over its first second is the path's start direction.
    start = float(np.mean(own[: max(1, round(fps))]))
    return steer_along(joints, fps, start + wanted_heading(shape, t), own=own)


def steer_along(
    joints: Array, fps: float, heading: Array, step_scale: Array | None = None, own: Array | None = None
) -> Array:
    """The walk with its body facing ``heading`` (rad, per frame): each frame re-rotated about its
    hip by the difference to its own facing, the hip path rebuilt from the walk's own steps turned
    the same way and, with ``step_scale`` (per frame), lengthened or shortened."""
    hip = joints[:, 0]
    own = body_heading(joints, fps) if own is None else own
    delta = heading - own
    scale = np.ones(len(joints)) if step_scale is None else step_scale
    out = np.empty_like(joints)
    pos = hip[0, :2].copy()
    for i in range(len(joints)):
        if i > 0:
            step = (hip[i, :2] - hip[i - 1, :2]) * scale[i - 1]
            c, s = math.cos(delta[i - 1]), math.sin(delta[i - 1])
            pos = pos + np.array([c * step[0] - s * step[1], s * step[0] + c * step[1]])
        out[i] = _rotate_about_hip(joints[i], float(delta[i]), pos)
    return out


@dataclass(frozen=True)
class Scenario:
    """A human path at 10 Hz: ``joints`` (T, 17, 3), world frame; ``others``: bystanders' joints
    on the same clock (each (T, 17, 3)), kept clear of but not followed."""

    name: str
    joints: Array
    source: str
    others: tuple[Array, ...] = ()


# The playback speed factors `walking_base` takes (1: the take's own speed).
PLAYBACK_RANGE = (0.1, 10.0)


def walking_base(
    recording: str = "deepmimic/0walk_forward", seconds: float = 18.0, playback: float = 0.6
) -> tuple[Array, float, str]:
    """A real walk of at least ``seconds`` (sim time) and its effective frame rate.

    Looping clips (DeepMimic) are tiled with their own cycle offset. ``playback`` < 1 plays the
    take slower: the permissive walking (DeepMimic's walker) goes 1 m/s, faster than a TurtleBot2's
    0.8 m/s, so by default it is played at 0.6x (0.6 m/s, LBGP's human speed): real poses, slower
    cadence.
    """
    from .. import data

    low, high = PLAYBACK_RANGE
    if not (low <= playback <= high):
        raise ValueError(f"playback must be between {low:g} and {high:g}, got {playback}")
    if not (seconds > 0 and math.isfinite(seconds)):
        raise ValueError(f"seconds must be a finite number > 0, got {seconds}")
    rec = data.load_recording(recording)
    fps = rec.fps * playback
    need = int(math.ceil(seconds * fps)) + 1
    joints = rec.joints
    if recording.startswith("deepmimic/"):
        joints = data.tile_loop(joints, need)
    if len(joints) < need:
        raise ValueError(
            f"{recording} lasts {len(joints) / fps:.1f} s at playback {playback:g}, shorter than the "
            f"{seconds:g} s asked for"
        )
    return joints[:need], fps, f"{recording} ({rec.licence}) at {playback:g}x playback"


def scenario_from_walk(walk: Array, fps: float, shape: str, source: str) -> Scenario:
    from ..data import resample_phases

    bent = steer(walk, fps, shape)
    joints = resample_phases(bent, fps, RATE)[0] if fps != RATE else bent
    return Scenario(shape, np.ascontiguousarray(joints, dtype=np.float64), f"{source}, steered {shape}")


def real_scenarios(
    recording: str = "deepmimic/0walk_forward", seconds: float = 18.0, playback: float = 0.6
) -> list[Scenario]:
    """Straight, S and U paths steered from a real recording's walking (needs ``stpotr fetch``)."""
    walk, fps, source = walking_base(recording, seconds, playback)
    return [scenario_from_walk(walk, fps, shape, source) for shape in SHAPES]


def synthetic_scenario(joints: Array, name: str = "synthetic", fps: float = 30.0) -> Scenario:
    """A scenario from any (T, 17, 3) walk (e.g. ``stpotr.train.dataset.synthetic_walk``), for tests."""
    from ..data import resample_phases

    j = resample_phases(np.asarray(joints, dtype=np.float64), fps, RATE)[0] if fps != RATE else joints
    return Scenario(name, np.ascontiguousarray(j, dtype=np.float64), "synthetic")
