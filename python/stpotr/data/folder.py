"""Your own recordings: a folder (or a file) of BVH, C3D or npz takes as `Recording`s.

    from stpotr.data import read_folder
    recs = read_folder("my_mocap/")   # every *.bvh, *.c3d, *.npz in it, sorted by name

- **BVH**: the skeleton is recognised by its joint names (LAFAN1 / Mixamo-style, CMU cgspeed,
  Boxing; see skeleton.py); y up. Units from the thighs: the scale among m, cm, mm, inch and
  CMU's units that makes the mean thigh 0.30-0.60 m.
- **C3D**: markers by Plug-in Gait (LASI...) or the Vicon waist set (LFWT...), see c3d.py; the up
  axis is the one the head markers are highest along (z or y).
- **npz**: `joints` (T, 17, 3) in the canonical order (stpotr.data.JOINT_NAMES), metres, z up;
  `fps` (a number).

Names are `user/<file stem>`; recordings are marked non-permissive (their licence is yours to
know), so nothing trained on them is mistaken for a shippable model.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from .bvh import bvh_recording, read_bvh
from .motion import Recording
from .skeleton import BOXING_MAP, CMU_MAP, LAFAN1_MAP, NUM_JOINTS, JointMap

SUFFIXES = (".bvh", ".c3d", ".npz")
# BVH units to metres, tried in this order; the first that gives a plausible thigh wins.
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}
THIGH_M = (0.30, 0.60)


Units = Literal["auto", "m", "cm", "mm", "inch", "cmu"]
Up = Literal["auto", "z", "y"]


def read_folder(
    path: str | Path, licence: str = "the user's own", units: Units = "auto", up: Up = "auto"
) -> list[Recording]:
    """Every recording in a folder (non-recursive), or the one file `path` names."""
    return [read_file(f, licence, units, up) for f in files_of(path)]


def usable(
    path: str | Path, n_in: int, n_out: int, units: Units = "auto", up: Up = "auto"
) -> tuple[list[Recording], list[Path], list[str]]:
    """The recordings of `path` (`files_of`) holding at least one whole `n_in` + `n_out` window
    without a missing joint, their files, and for each file refused one line why. A folder with
    nothing usable is a ValueError saying what was found and why it was refused."""
    from .windows import recording_windows

    files = files_of(path)
    recs, used, refused = [], [], []
    span = (n_in + n_out - 1) / 10.0
    for f in files:
        try:
            rec = read_file(f, units=units, up=up)
        except (OSError, ValueError) as err:
            why = str(err).removeprefix(f"{f}: ").splitlines()[0]
            refused.append(f"{f.name}: {why}")
            continue
        x, y = recording_windows([rec], n_in, n_out)
        if len(x) == 0:
            refused.append(f"{f.name}: too short ({rec.duration:.1f} s; a window is {span:g} s)")
        elif not (np.isfinite(x).all(axis=(1, 2, 3)) & np.isfinite(y).all(axis=(1, 2, 3))).any():
            refused.append(f"{f.name}: no window without a missing joint")
        else:
            recs.append(rec)
            used.append(f)
    if not recs:
        raise ValueError(f"{path}: nothing usable in {len(files)} file(s): {'; '.join(refused)}")
    return recs, used, refused


def files_of(path: str | Path) -> list[Path]:
    """The recording files of a folder (non-recursive, sorted by name), or the one file `path`
    names; FileNotFoundError when there is none."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in SUFFIXES)
        if not files:
            raise FileNotFoundError(f"{path} holds no {', '.join(SUFFIXES)} file")
        return files
    if path.is_file():
        return [path]
    raise FileNotFoundError(f"{path} does not exist")


def read_file(
    path: Path, licence: str = "the user's own", units: Units = "auto", up: Up = "auto"
) -> Recording:
    """One recording; `units` (BVH) and `up` (C3D) override what is detected."""
    suffix = path.suffix.lower()
    name, source = f"user/{path.stem}", str(path)
    if suffix == ".bvh":
        bvh = read_bvh(path)
        joint_map = _bvh_map(bvh.names, path)
        rec = bvh_recording(
            bvh, name=name, joint_map=joint_map, metres_per_unit=1.0, licence=licence, source=source
        )
        scale = _bvh_scale(rec.joints, path) if units == "auto" else UNITS[units]
        return Recording(name, rec.fps, rec.joints * scale, licence, source, False)
    if suffix == ".c3d":
        from .c3d import PLUG_IN_GAIT, VICON_WAIST, load_c3d, read_markers

        markers, _, _ = read_markers(path)
        ms = PLUG_IN_GAIT if "LASI" in markers else VICON_WAIST if "LFWT" in markers else None
        if ms is None:
            raise ValueError(f"{path}: neither Plug-in Gait (LASI) nor Vicon waist (LFWT) markers")
        head = np.nanmean(markers.get("LFHD", np.full((1, 3), np.nan)), axis=0)
        seen_up = "y" if np.isfinite(head).all() and head[1] > head[2] else "z"
        rec = load_c3d(
            path, ms, name=name, licence=licence, source=source, up=seen_up if up == "auto" else up
        )
        return Recording(name, rec.fps, rec.joints, licence, source, False)
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            if "joints" not in z or "fps" not in z:
                raise ValueError(f"{path}: an npz recording needs `joints` (T, 17, 3) and `fps`")
            joints = np.asarray(z["joints"], dtype=np.float64)
            fps = float(z["fps"])
        if joints.ndim != 3 or joints.shape[1:] != (NUM_JOINTS, 3) or not np.isfinite(joints).all():
            raise ValueError(f"{path}: joints must be finite (T, {NUM_JOINTS}, 3), got {joints.shape}")
        return Recording(name, fps, joints, licence, source, False)
    raise ValueError(f"{path}: not one of {SUFFIXES}")


def _bvh_map(names: list[str] | tuple[str, ...], path: Path) -> JointMap:
    for joint_map in (LAFAN1_MAP, CMU_MAP, BOXING_MAP):
        try:
            joint_map.indices(names)
        except ValueError:
            continue
        return joint_map
    raise ValueError(
        f"{path}: its skeleton matches no known joint map (LAFAN1, CMU, Boxing); joints: {list(names)}"
    )


def _bvh_scale(joints: np.ndarray, path: Path) -> float:
    thigh = float(np.linalg.norm(joints[:, [2, 5]] - joints[:, [1, 4]], axis=-1).mean())
    for scale in UNITS.values():
        if THIGH_M[0] <= thigh * scale <= THIGH_M[1]:
            return scale
    raise ValueError(f"{path}: thighs of {thigh:g} units fit none of the units {list(UNITS)}")
