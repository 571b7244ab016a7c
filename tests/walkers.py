"""People for the nodes' tests: rigid bodies walking along +x, in the model's 17 joints or the
Azure Kinect's 32."""

from __future__ import annotations

import numpy as np

from stpotr.skeleton import JOINT_NAMES
from stpotr.skeletons import FORMATS, RULES

KINECT = FORMATS["azure_kinect"]
# The Azure Kinect joint each model joint is read from; the rest sit at the neck.
_SOURCE = {RULES["azure_kinect"][j][0][0]: i for i, j in enumerate(JOINT_NAMES)}


def walker(t: float, y: float = 0.0, speed: float = 1.2, seed: int = 0) -> np.ndarray:
    """(17, 3): a rigid body at (speed * t, y) walking along +x, facing +x (left hip at +y)."""
    rng = np.random.default_rng(seed)
    body = rng.normal(scale=0.2, size=(17, 3)) + [0.0, 0.0, 1.0]
    body[1], body[4] = [0.0, -0.12, 0.9], [0.0, 0.12, 0.9]
    body[0] = [0.0, 0.0, 0.9]
    return body + [speed * t, y, 0.0]


def kinect(body: np.ndarray) -> np.ndarray:
    """(32, 3): `body` (17, 3) as the Azure Kinect's joints (the ones the model does not read at
    the neck), in the depth camera's axes (x right, y down, z forward: `up="-y"`)."""
    neck = JOINT_NAMES.index("Thorax")
    world = np.stack([body[_SOURCE.get(name, neck)] for name in KINECT])
    return np.stack([-world[:, 1], -world[:, 2], world[:, 0]], axis=1)
