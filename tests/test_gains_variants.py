"""Round O's gains variants (training/gains_variants.py): the gates read the observed hip as
their names say, and the extra terms are the parts of the terms they claim to be."""

from __future__ import annotations

import numpy as np

from stpotr.skeleton import RATE
from training import calibrate, gains_variants


def _walk(velocity: tuple[float, float], frames: int = 10, turn: float = 0.0) -> np.ndarray:
    """One history (1, frames, 17, 3) of a rigid body moving at `velocity` m/s, turning its path
    by `turn` rad per frame."""
    x = np.zeros((1, frames, 17, 3))
    heading, pos = 0.0, np.zeros(2)
    speed = float(np.hypot(*velocity))
    base = np.arctan2(velocity[1], velocity[0])
    for f in range(frames):
        x[0, f, :, :2] = pos
        pos = pos + speed / RATE * np.array([np.cos(base + heading), np.sin(base + heading)])
        heading += turn
    return x


def test_gates_open_for_steady_fast_straight_walking_and_close_for_standing() -> None:
    steady = _walk((1.2, 0.0))
    standing = _walk((0.0, 0.0))
    slow = _walk((0.25, 0.0))
    circling = _walk((1.2, 0.0), turn=0.6)
    g = gains_variants.GATES
    for name in g:
        assert g[name](steady)[0] > 0.99, name
    assert g["speed05"](slow)[0] == 0.5 and g["speed1"](slow)[0] == 0.25
    assert g["speed1"](standing)[0] == 0.0 and g["agree"](standing)[0] == 1.0
    assert g["straight"](circling)[0] < 0.5 and g["agree"](circling)[0] < 0.5


def test_extra_terms_are_the_parts_they_name() -> None:
    rng = np.random.default_rng(0)
    b, n = 4, 20
    x = rng.normal(0, 0.05, (b, 10, 17, 3)) + np.linspace(0, 1, 10)[None, :, None, None] * np.array(
        [1.0, 0.5, 0]
    )
    held = rng.normal(0, 1, (b, n, 17, 3))
    move = np.broadcast_to(rng.normal(0, 1, (b, n, 1, 3)), (b, n, 17, 3))  # a hip term moves every joint
    terms: calibrate.Terms = {None: held, "hip_residual": held + move}
    w = np.array([0.0, 0.25, 0.5, 1.0])
    np.testing.assert_allclose(
        gains_variants.gated(terms, w, "hip_residual") - held, w[:, None, None, None] * move
    )
    part = gains_variants.along(terms, x, "hip_residual") - held
    v = gains_variants._ground(x)[0]
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    # The part is parallel to the direction of travel, on the ground, and what is left is across it.
    cross = part[:, :, 0, 0] * u[:, None, 1] - part[:, :, 0, 1] * u[:, None, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)
    np.testing.assert_allclose(part[..., 2], 0.0)
    np.testing.assert_allclose(((move - part)[:, :, 0, :2] * u[:, None]).sum(-1), 0.0, atol=1e-12)
    assert np.abs(part).max() > 0.1
