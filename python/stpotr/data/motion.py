"""The canonical recording type every reader produces."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .skeleton import NUM_JOINTS


@dataclass(frozen=True, eq=False)
class Recording:
    """One take: 17 joints (skeleton.JOINT_NAMES order), metres, right-handed z-up world, floor z = 0."""

    name: str
    fps: float  # native frame rate of ``joints``
    joints: np.ndarray  # (T, 17, 3) float64
    licence: str
    source: str
    permissive: bool  # False where the licence forbids training shipped weights on it

    def __post_init__(self) -> None:
        if self.joints.ndim != 3 or self.joints.shape[1:] != (NUM_JOINTS, 3):
            raise ValueError(f"{self.name}: joints must be (T, {NUM_JOINTS}, 3), got {self.joints.shape}")
        if self.joints.dtype != np.float64:
            raise ValueError(f"{self.name}: joints must be float64, got {self.joints.dtype}")
        if not self.fps > 0:
            raise ValueError(f"{self.name}: fps must be positive, got {self.fps}")

    @property
    def num_frames(self) -> int:
        return int(self.joints.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps
