from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import stpotr
from stpotr.train import export
from stpotr.train.model import SMALL
from training.reference import random_history, random_model, random_stats


@pytest.fixture(scope="session")
def random_small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A random-weights `small` model file (fast to make, exercises every tensor)."""
    path = tmp_path_factory.mktemp("weights") / "random_small.safetensors"
    export.save(random_model(SMALL, 0), random_stats(0), path, {"purpose": "tests"})
    return path


@pytest.fixture()
def history() -> np.ndarray:
    """Histories for the bundled default: as many frames as it reads."""
    return random_history(6, 123, stpotr.Predictor.load().history_frames)
