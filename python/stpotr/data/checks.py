"""Plausibility numbers for a recording: units, up axis, floor and left/right in one look."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .motion import Recording
from .resample import phase_count
from .skeleton import FOOT_JOINTS, HEAD, HIP, LHIP, RHIP

WALKING_SPEED = 0.3  # m/s: slower hip motion gives too noisy a facing direction


@dataclass(frozen=True)
class RecordingStats:
    name: str
    duration: float  # s
    fps: float
    phases: int  # 10 Hz phase sequences
    hip_height: float  # median z of the hip, m
    head_above_hip: float  # median z(head) - z(hip), m
    hip_speed: float  # mean horizontal hip speed (smoothed over 0.5 s), m/s
    foot_p1: float  # 1st percentile of the foot joints' z (floor check), m
    thigh: float  # mean hip-knee length over both legs, m
    thigh_std: float  # its largest std over time (a rigid bone: ~0)
    shin: float
    shin_std: float
    walking_frames: int  # frames whose horizontal hip speed exceeds WALKING_SPEED
    left_on_left: float  # fraction of walking frames with the left hip on the left; nan if none
    knee_left_on_left: float  # the same with the facing taken from the bent knees (walking backwards-proof)


def _bone(joints: np.ndarray, a: int, b: int) -> np.ndarray:
    out: np.ndarray = np.linalg.norm(joints[:, a] - joints[:, b], axis=-1)
    return out


def recording_stats(rec: Recording) -> RecordingStats:
    j = rec.joints
    hip = j[:, HIP]
    # Central difference over +-0.25 s: mocap jitter would swamp a frame-to-frame velocity.
    k = max(1, round(0.25 * rec.fps))
    vel = np.zeros((j.shape[0], 2))
    if j.shape[0] > 2 * k:
        vel[k:-k] = (hip[2 * k :, :2] - hip[: -2 * k, :2]) * rec.fps / (2 * k)
    speed = np.linalg.norm(vel, axis=-1)
    # Facing +x with z up puts the left hip at +y: (velocity x hip line)_z > 0.
    side = j[:, LHIP, :2] - j[:, RHIP, :2]
    cross = vel[:, 0] * side[:, 1] - vel[:, 1] * side[:, 0]
    walking = speed > WALKING_SPEED
    # Knees bend forward: the knee's offset from the hip-ankle midpoint points where the body faces.
    knee_fwd = sum(
        j[:, kn, :2] - 0.5 * (j[:, hp, :2] + j[:, an, :2]) for hp, kn, an in ((1, 2, 3), (4, 5, 6))
    )
    bent = np.linalg.norm(knee_fwd, axis=-1) > 0.05
    knee_cross = knee_fwd[:, 0] * side[:, 1] - knee_fwd[:, 1] * side[:, 0]
    thighs = np.stack([_bone(j, RHIP, 2), _bone(j, LHIP, 5)])
    shins = np.stack([_bone(j, 2, 3), _bone(j, 5, 6)])
    return RecordingStats(
        name=rec.name,
        duration=rec.duration,
        fps=rec.fps,
        phases=phase_count(rec.fps),
        hip_height=float(np.median(hip[:, 2])),
        head_above_hip=float(np.median(j[:, HEAD, 2] - hip[:, 2])),
        hip_speed=float(speed[k:-k].mean()) if j.shape[0] > 2 * k else 0.0,
        foot_p1=float(np.percentile(j[:, list(FOOT_JOINTS), 2], 1.0)),
        thigh=float(thighs.mean()),
        thigh_std=float(thighs.std(axis=1).max()),
        shin=float(shins.mean()),
        shin_std=float(shins.std(axis=1).max()),
        walking_frames=int(walking.sum()),
        left_on_left=float((cross[walking] > 0).mean()) if walking.any() else float("nan"),
        knee_left_on_left=float((knee_cross[bent] > 0).mean()) if bent.any() else float("nan"),
    )
