"""Climbing takes of holosoma-retargeting 0.1.0 (demo_data/climb/*/*_joint_positions_*.npy).

Each file is float32 (T, 53, 3): global joint positions in metres, z-up, floor at z = 0 (boxes
stand on it), 120 fps (the package's retargeting example keeps every 4th frame, to 30 fps).

Joint order: ``MOCAP_DEMO_JOINTS`` in holosoma_retargeting/config_types/data_type.py, the list the
package registers for its "mocap" format, which its climbing task requires. Checked numerically on
all 5 takes (recordings.summary()): thigh and shin lengths are constant over time to about a
millimetre, Head is above Hips, the named left hip is on the left of the walking direction.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .motion import Recording
from .skeleton import CLIMB_MAP

CLIMB_FPS = 120.0

# fmt: off
CLIMB_JOINT_NAMES: tuple[str, ...] = (
    "Hips", "Spine", "Spine1", "Neck", "Head",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
    *(f"LeftHand{f}{k}" for f in ("Thumb", "Index", "Middle", "Ring", "Pinky") for k in (1, 2, 3)),
    "RightShoulder", "RightArm", "RightForeArm", "RightHand",
    *(f"RightHand{f}{k}" for f in ("Thumb", "Index", "Middle", "Ring", "Pinky") for k in (1, 2, 3)),
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
    "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
    "LeftFootMod", "RightFootMod",
)
# fmt: on
assert len(CLIMB_JOINT_NAMES) == 53


def load_climbing(
    path: str | Path,
    *,
    name: str | None = None,
    licence: str = "Apache-2.0",
    source: str = "holosoma-retargeting==0.1.0",
    fps: float = CLIMB_FPS,
) -> Recording:
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise ValueError(f"climbing {path}: not a plain numeric .npy ({exc})") from None
    if data.ndim != 3 or data.shape[1:] != (len(CLIMB_JOINT_NAMES), 3):
        raise ValueError(f"climbing {path}: expected (T, {len(CLIMB_JOINT_NAMES)}, 3), got {data.shape}")
    if not np.isfinite(data).all():
        raise ValueError(f"climbing {path}: contains NaN or infinite values")
    joints = CLIMB_MAP.extract(data, CLIMB_JOINT_NAMES)
    return Recording(
        name=name or f"climb/{path.stem}",
        fps=fps,
        joints=joints,
        licence=licence,
        source=source,
        permissive=True,
    )
