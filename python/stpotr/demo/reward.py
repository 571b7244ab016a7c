"""LBGP's follow-ahead reward as the studies score it (Nikdel et al., ICRA 2021), and when an
episode ends: a collision, or the robot too far away."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from .. import follow

Array = npt.NDArray[np.float64]


COLLISION_DISTANCE = 0.3  # m: LBGP's collision distance
END_DISTANCE = 5.0  # m: the episode ends when the robot is farther than this
COLLISION_PENALTY = -0.5
NEAR_MISS_DISTANCE = 0.5  # m: closer than this is a near miss (reported, not penalised)

# ---------------------------------------------------------------------------------------------
# The reward


def lbgp_reward(d: float, theta_deg: float) -> float:
    """LBGP's per-step reward (d in m, theta in degrees):
    the core's, which the controller's cost weighs too."""
    return follow.lbgp_reward(d, theta_deg)


def in_zone(d: float, theta_deg: float) -> bool:
    """LBGP's bonus zone: 1-2 m away and within 25 degrees of the wanted bearing."""
    return follow.in_zone(d, theta_deg)


def wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def distance_bearing(dx: float, dy: float, heading: float, offset_deg: float) -> tuple[float, float]:
    """The robot's distance (m) from the human at offset (dx, dy) and its bearing (deg) from the
    wanted one (`offset_deg` from the human's heading, rad): what the reward scores."""
    return math.hypot(dx, dy), wrap_deg(math.degrees(math.atan2(dy, dx) - heading) - offset_deg)
