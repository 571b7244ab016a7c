"""C3D marker recordings -> the 17 canonical joints, by documented marker rules.

A C3D file holds surface markers, not joints; each canonical joint is a rule over markers:

- **Hip, RHip, LHip**: the hip joint centres by Bell's regression (Bell, Pedersen & Brand 1990): in
  the pelvis frame (origin mid-ASIS, y to the left ASIS, x forward from mid-PSIS, z up) at
  (-0.19 W, +-0.36 W, -0.30 W), W the inter-ASIS distance; Hip is their midpoint.
- **knees, feet (ankles), shoulders, elbows, wrists**: the mean of the lateral and medial markers
  of the joint where the set has both, else the lateral one (see each ``MarkerSet``).
- **Spine**: mean of T10 and STRN (mid-trunk); **Thorax**: mean of C7 and CLAV (the neck base);
  **Head**: mean of the four head markers; **Neck**: midway between Thorax and Head.

Marker gaps are filled by linear interpolation in time (held at the ends); a marker missing in
every frame drops out of its mean. Readers: ``ezc3d`` (the ``data`` extra). Units come from the
file's POINT:UNITS; y-up sets are turned z-up, and the floor is put at the feet.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .motion import Recording
from .skeleton import NUM_JOINTS, shift_to_floor, y_up_to_z_up

# Bell et al. (1990): hip joint centre from mid-ASIS, in units of the inter-ASIS distance.
BELL_BACK, BELL_SIDE, BELL_DOWN = 0.19, 0.36, 0.30


@dataclass(frozen=True)
class MarkerSet:
    """Marker names of one lab's protocol; "{s}" is L or R."""

    name: str
    asis: str  # "{s}ASI"
    psis: str
    knee: tuple[str, ...]
    ankle: tuple[str, ...]
    shoulder: tuple[str, ...]
    elbow: tuple[str, ...]
    wrist: tuple[str, ...]
    spine: tuple[str, ...] = ("T10", "STRN")
    thorax: tuple[str, ...] = ("C7", "CLAV")
    head: tuple[str, ...] = ("LFHD", "RFHD", "LBHD", "RBHD")


# Vicon Plug-in Gait with medial knee and ankle markers (pyc3dsample).
PLUG_IN_GAIT = MarkerSet(
    "plug-in gait",
    asis="{s}ASI",
    psis="{s}PSI",
    knee=("{s}KNE", "{s}MEC"),
    ankle=("{s}ANK", "{s}MMA"),
    shoulder=("{s}SHO",),
    elbow=("{s}ELB",),
    wrist=("{s}WRA", "{s}WRB"),
)
# The Vicon full-body set of DART's samples: waist markers front/back for ASIS/PSIS, front and back
# shoulder, outer and inner elbow, wrist and knee; no medial ankle marker.
VICON_WAIST = MarkerSet(
    "vicon waist",
    asis="{s}FWT",
    psis="{s}BWT",
    knee=("{s}KNE", "{s}KNI"),
    ankle=("{s}ANK",),
    shoulder=("{s}FSH", "{s}BSH"),
    elbow=("{s}ELB", "{s}IEL"),
    wrist=("{s}OWR", "{s}IWR"),
)


def read_markers(path: str | Path) -> tuple[dict[str, np.ndarray], float, float]:
    """Markers of a C3D file: name (namespace prefix dropped) -> (T, 3) with NaN where missing,
    the frame rate and metres per file unit."""
    import ezc3d  # type: ignore[import-untyped]

    c = ezc3d.c3d(str(path))
    point = c["parameters"]["POINT"]
    labels = [str(n).split(":")[-1] for n in point["LABELS"]["value"]]
    rate = float(np.ravel(point["RATE"]["value"])[0])
    unit = str(np.ravel(point["UNITS"]["value"])[0]).strip().lower()
    scale = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}.get(unit)
    if scale is None:
        raise ValueError(f"{path}: unknown POINT:UNITS {unit!r}")
    xyz = np.asarray(c["data"]["points"][:3], dtype=np.float64)  # (3, markers, T)
    markers: dict[str, np.ndarray] = {}
    for i, name in enumerate(labels):
        if name not in markers:  # model outputs may repeat names; the first is the marker
            markers[name] = xyz[:, i, :].T.copy()
    return markers, rate, scale


def fill_gaps(track: np.ndarray) -> np.ndarray:
    """Linear interpolation over missing frames (NaN), held at the ends; all-NaN stays NaN."""
    out = track.copy()
    ok = np.isfinite(track).all(axis=-1)
    if ok.all() or not ok.any():
        return out
    t = np.arange(len(track))
    for k in range(track.shape[-1]):
        out[:, k] = np.interp(t, t[ok], track[ok, k])
    return out


def joints_from_markers(markers: dict[str, np.ndarray], ms: MarkerSet) -> np.ndarray:
    """The 17 canonical joints (T, 17, 3) in the file's frame and units, by the rules above."""
    filled = {k: fill_gaps(v) for k, v in markers.items()}

    def mean(names: tuple[str, ...], side: str = "") -> np.ndarray:
        tracks = [filled[n.format(s=side)] for n in names if n.format(s=side) in filled]
        tracks = [t for t in tracks if np.isfinite(t).all()]
        if not tracks:
            raise ValueError(f"{ms.name}: none of the markers {[n.format(s=side) for n in names]} is usable")
        return np.mean(tracks, axis=0)

    la, ra = mean((ms.asis,), "L"), mean((ms.asis,), "R")
    lp, rp = mean((ms.psis,), "L"), mean((ms.psis,), "R")
    mid_asis = (la + ra) / 2
    width = np.linalg.norm(la - ra, axis=-1, keepdims=True)
    y = (la - ra) / width
    fwd = mid_asis - (lp + rp) / 2
    x = fwd - (fwd * y).sum(-1, keepdims=True) * y
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    z = np.cross(x, y)

    def hip_centre(side: float) -> np.ndarray:
        return mid_asis + width * (-BELL_BACK * x + side * BELL_SIDE * y - BELL_DOWN * z)

    rhip, lhip = hip_centre(-1.0), hip_centre(1.0)
    thorax = mean(ms.thorax)
    head = mean(ms.head)
    out = np.stack(
        [
            (rhip + lhip) / 2,
            rhip,
            mean(ms.knee, "R"),
            mean(ms.ankle, "R"),
            lhip,
            mean(ms.knee, "L"),
            mean(ms.ankle, "L"),
            mean(ms.spine),
            thorax,
            (thorax + head) / 2,
            head,
            mean(ms.shoulder, "L"),
            mean(ms.elbow, "L"),
            mean(ms.wrist, "L"),
            mean(ms.shoulder, "R"),
            mean(ms.elbow, "R"),
            mean(ms.wrist, "R"),
        ],
        axis=1,
    )
    assert out.shape[1] == NUM_JOINTS
    return out


def load_c3d(
    path: str | Path,
    markers: MarkerSet,
    *,
    name: str,
    licence: str,
    source: str,
    up: str = "z",
) -> Recording:
    """A C3D recording as a ``Recording``; ``up`` is the file's vertical axis ("z" or "y")."""
    if up not in ("y", "z"):
        raise ValueError(f"up must be 'y' or 'z', got {up!r}")
    raw, fps, scale = read_markers(path)
    joints = joints_from_markers(raw, markers) * scale
    if up == "y":
        joints = y_up_to_z_up(joints)
    if not np.isfinite(joints).all():
        raise ValueError(f"{path}: joints are not finite after gap filling")
    return Recording(
        name=name,
        fps=fps,
        joints=shift_to_floor(joints),
        licence=licence,
        source=source,
        permissive=True,
    )
