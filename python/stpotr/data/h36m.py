"""Human3.6M from VideoPose3D's ``data_3d_h36m.npz`` (licence-gated; the user supplies the file).

The file holds ``positions_3d``: a pickled dict subject -> action -> float32 (T, 32, 3), world frame,
metres, 50 Hz. The world frame is taken as it is: z up with the floor near z = 0, right-handed
(Human3.6M's global frame, in which the cameras' extrinsics are given). We could not check the
signs on the real file here; on a right-handed z-up frame the left hip (original index 6) lies at
+y of the right hip (index 1) when facing +x, which ``summary``-style checks confirm or refute.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .motion import Recording

H36M_FPS = 50.0
H36M_KEEP: tuple[int, ...] = (0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27)
H36M_TRAIN_SUBJECTS: tuple[str, ...] = ("S1", "S5", "S6", "S7", "S8")
H36M_TEST_SUBJECTS: tuple[str, ...] = ("S9", "S11")
H36M_LICENCE = "Human3.6M licence (non-commercial research only)"


def load_h36m(path: str | Path, subjects: tuple[str, ...] | list[str] | None = None) -> list[Recording]:
    """Every (subject, action) of the file as a Recording named ``h36m/<subject>/<action>``.

    ``permissive`` is False: the licence forbids shipping weights trained on it.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"{path} not found: Human3.6M is licence-gated, obtain data_3d_h36m.npz yourself"
        )
    with np.load(path, allow_pickle=True) as npz:
        if "positions_3d" not in npz.files:
            raise ValueError(f"{path}: no 'positions_3d' key (has {npz.files})")
        table = npz["positions_3d"].item()
    if not isinstance(table, dict):
        raise ValueError(f"{path}: positions_3d is not a dict of subjects")
    recordings: list[Recording] = []
    for subject in sorted(table):
        if subjects is not None and subject not in subjects:
            continue
        actions = table[subject]
        for action in sorted(actions):
            data = np.asarray(actions[action])
            if data.ndim != 3 or data.shape[1:] != (32, 3):
                raise ValueError(f"{path}: {subject}/{action} must be (T, 32, 3), got {data.shape}")
            recordings.append(
                Recording(
                    name=f"h36m/{subject}/{action}",
                    fps=H36M_FPS,
                    joints=data[:, list(H36M_KEEP)].astype(np.float64),
                    licence=H36M_LICENCE,
                    source="VideoPose3D data_3d_h36m.npz",
                    permissive=False,
                )
            )
    return recordings


def h36m_subject(recording: Recording) -> str:
    parts = recording.name.split("/")
    if len(parts) < 3 or parts[0] != "h36m":
        raise ValueError(f"{recording.name!r} is not a Human3.6M recording name (h36m/<subject>/<action>)")
    return parts[1]


def split_h36m(recordings: list[Recording]) -> tuple[list[Recording], list[Recording]]:
    """The paper's split by subject: train S1 S5 S6 S7 S8, test S9 S11 (other subjects are dropped)."""
    train = [r for r in recordings if h36m_subject(r) in H36M_TRAIN_SUBJECTS]
    test = [r for r in recordings if h36m_subject(r) in H36M_TEST_SUBJECTS]
    return train, test
