from __future__ import annotations

import numpy as np

from stpotr import metrics


def test_baselines_are_exact_on_their_own_motion() -> None:
    rng = np.random.default_rng(0)
    start, vel = rng.normal(size=(17, 3)), rng.normal(size=(17, 3)) * 0.1
    t = np.arange(25, dtype=np.float64)[:, None, None]
    motion = start + t * vel
    x, y = motion[:5], motion[5:]
    cv = metrics.summarise(metrics.constant_velocity(x[None]), y[None])
    assert cv["trajectory_ade"] < 1e-12 and cv["pose_ade"] < 1e-12
    still = np.repeat(start[None], 25, axis=0)
    zv = metrics.summarise(metrics.zero_velocity(still[None, :5]), still[None, 5:])
    assert zv["trajectory_fde"] == 0 and zv["pose_mpjpe_ade"] == 0


def test_error_definitions() -> None:
    true = np.zeros((1, 20, 17, 3))
    pred = true.copy()
    pred[..., 0, 0] += 1.0  # hip moved 1 m in x: trajectory error 1, every pose joint off by 1 in x
    e = metrics.summarise(pred, true)
    assert np.isclose(e["trajectory_ade"], 1.0) and np.isclose(e["trajectory_at_2s"], 1.0)
    assert np.isclose(e["pose_mpjpe_ade"], 1.0)
    assert np.isclose(e["pose_ade"], 4.0)  # the 48-value norm: sqrt(16) = 4x the per-joint error
