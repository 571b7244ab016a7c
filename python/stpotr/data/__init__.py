"""Motion data readers: every source becomes a ``Recording`` of 17 joints (Human3.6M order), metres,
right-handed z-up world frame, floor at z = 0. numpy and the standard library only.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .bvh import Bvh, BvhJoint, bvh_recording, forward_kinematics, parse_bvh, read_bvh
    from .checks import RecordingStats, recording_stats
    from .climbing import CLIMB_JOINT_NAMES, load_climbing
    from .deepmimic import load_deepmimic, read_humanoid_urdf, tile_loop
    from .fetch import default_cache_dir
    from .fetch import fetch as fetch_data
    from .folder import read_folder
    from .h36m import H36M_TEST_SUBJECTS, H36M_TRAIN_SUBJECTS, load_h36m, split_h36m
    from .motion import Recording
    from .recordings import REGISTRY, RecordingInfo, list_recordings, load_recording, summary
    from .resample import TARGET_FPS, at_frames, phase_count, resample_phases
    from .skeleton import (
        BONE_GROUPS,
        JOINT_NAMES,
        MIRROR_PAIRS,
        NUM_JOINTS,
        PARENTS,
        group_scale,
        mirror,
        scale_bones,
        shift_to_floor,
        y_up_to_z_up,
    )
    from .windows import make_windows, recording_windows, split_segments

# Lazy, so that `python -m stpotr.data.fetch` does not import its own module twice.
# ``stpotr.data.fetch`` is the module (the import system binds that name once it is imported), so the
# download function is ``stpotr.data.fetch.fetch``, also exported here as ``fetch_data``.
_RENAMED: dict[str, tuple[str, str]] = {"fetch_data": ("fetch", "fetch")}
_LAZY: dict[str, str] = {
    "BONE_GROUPS": "skeleton",
    "Bvh": "bvh",
    "BvhJoint": "bvh",
    "CLIMB_JOINT_NAMES": "climbing",
    "H36M_TEST_SUBJECTS": "h36m",
    "H36M_TRAIN_SUBJECTS": "h36m",
    "JOINT_NAMES": "skeleton",
    "MIRROR_PAIRS": "skeleton",
    "NUM_JOINTS": "skeleton",
    "PARENTS": "skeleton",
    "REGISTRY": "recordings",
    "Recording": "motion",
    "RecordingInfo": "recordings",
    "RecordingStats": "checks",
    "TARGET_FPS": "resample",
    "bvh_recording": "bvh",
    "default_cache_dir": "fetch",
    "forward_kinematics": "bvh",
    "group_scale": "skeleton",
    "list_recordings": "recordings",
    "load_climbing": "climbing",
    "load_deepmimic": "deepmimic",
    "load_h36m": "h36m",
    "load_recording": "recordings",
    "make_windows": "windows",
    "mirror": "skeleton",
    "parse_bvh": "bvh",
    "phase_count": "resample",
    "at_frames": "resample",
    "read_bvh": "bvh",
    "read_folder": "folder",
    "read_humanoid_urdf": "deepmimic",
    "recording_stats": "checks",
    "recording_windows": "windows",
    "resample_phases": "resample",
    "scale_bones": "skeleton",
    "shift_to_floor": "skeleton",
    "split_h36m": "h36m",
    "split_segments": "windows",
    "summary": "recordings",
    "tile_loop": "deepmimic",
    "y_up_to_z_up": "skeleton",
}

__all__ = [
    "BONE_GROUPS",
    "CLIMB_JOINT_NAMES",
    "H36M_TEST_SUBJECTS",
    "H36M_TRAIN_SUBJECTS",
    "JOINT_NAMES",
    "MIRROR_PAIRS",
    "NUM_JOINTS",
    "PARENTS",
    "REGISTRY",
    "TARGET_FPS",
    "Bvh",
    "BvhJoint",
    "Recording",
    "RecordingInfo",
    "RecordingStats",
    "at_frames",
    "bvh_recording",
    "default_cache_dir",
    "fetch_data",
    "forward_kinematics",
    "group_scale",
    "list_recordings",
    "load_climbing",
    "load_deepmimic",
    "load_h36m",
    "load_recording",
    "make_windows",
    "mirror",
    "parse_bvh",
    "phase_count",
    "read_bvh",
    "read_folder",
    "read_humanoid_urdf",
    "recording_stats",
    "recording_windows",
    "resample_phases",
    "scale_bones",
    "shift_to_floor",
    "split_h36m",
    "split_segments",
    "summary",
    "tile_loop",
    "y_up_to_z_up",
]


def __getattr__(name: str) -> Any:
    module, attr = _RENAMED.get(name, (_LAZY.get(name, ""), name))
    if not module:
        raise AttributeError(f"module 'stpotr.data' has no attribute {name!r}")
    return getattr(importlib.import_module(f".{module}", __name__), attr)
