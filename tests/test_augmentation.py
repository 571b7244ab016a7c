"""The training recipe's per-batch augmentation (python/stpotr/train/augmentation.py)."""

from __future__ import annotations

import numpy as np

from stpotr.train import augmentation, frame
from training.reference import random_history


def windows(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Histories (8, 5, 17, 3) walking in random directions and their futures (8, 20, 17, 3)."""
    both = random_history(8, seed, 25)
    return both[:, :5].copy(), both[:, 5:].copy()


def test_swap_styles_moves_a_donor_body_along_the_windows_own_hip_path() -> None:
    x, y = windows(3)
    rng = np.random.default_rng(0)
    sx, sy = augmentation.swap_styles(x, y, rng, share=1.0)
    joints, swapped = np.concatenate([x, y], 1), np.concatenate([sx, sy], 1)
    # The hip path, past and future, is the window's own.
    np.testing.assert_array_equal(swapped[:, :, 0], joints[:, :, 0])
    # Every body is some window's (the donors the same draws pick), turned to this window's heading.
    again = np.random.default_rng(0)
    again.random(len(x))
    donor = again.integers(0, len(x), len(x))
    _, cs = frame.transform(x, True)
    _, cs_swapped = frame.transform(sx, True)
    np.testing.assert_allclose(cs_swapped, cs, atol=1e-9)  # the heading is the window's
    for i, d in enumerate(donor):
        rel = swapped[i] - swapped[i, :, :1]
        own = joints[d] - joints[d, :, :1]
        # Rotation about z keeps each joint's height over the hip and its distance from it.
        np.testing.assert_allclose(rel[..., 2], own[..., 2], atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(rel, axis=-1), np.linalg.norm(own, axis=-1), atol=1e-12)
    assert any(d != i for i, d in enumerate(donor))


def test_swap_styles_leaves_the_other_windows_and_the_inputs_alone() -> None:
    x, y = windows(4)
    x0, y0 = x.copy(), y.copy()
    sx, sy = augmentation.swap_styles(x, y, np.random.default_rng(1), share=0.0)
    assert sx is x and sy is y
    sx, sy = augmentation.swap_styles(x, y, np.random.default_rng(1), share=0.5)
    np.testing.assert_array_equal(x, x0)  # the inputs are not written to
    np.testing.assert_array_equal(y, y0)
    changed = ~np.all(np.concatenate([sx, sy], 1) == np.concatenate([x, y], 1), axis=(1, 2, 3))
    picked = np.random.default_rng(1).random(len(x)) < 0.5
    assert changed.sum() <= picked.sum() and not changed[~picked].any()
