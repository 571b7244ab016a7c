"""A BVH reader and forward kinematics (numpy, vectorised over frames).

Conventions, stated once:
- rotation channels are in degrees and compose in the order the file lists them, as intrinsic
  rotations: ``Zrotation Xrotation Yrotation`` gives R = Rz @ Rx @ Ry;
- a joint's local translation is its OFFSET, except for the axes it has a position channel for,
  where the channel value replaces the offset (LAFAN1's root OFFSET equals its first frame's
  position, so adding the two would count it twice);
- global position = parent position + parent rotation @ local translation.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .motion import Recording
from .skeleton import JointMap, shift_to_floor, y_up_to_z_up

_AXES = {"X": 0, "Y": 1, "Z": 2}
_CHANNELS = {f"{a}{kind}" for a in "XYZ" for kind in ("position", "rotation")}


@dataclass(frozen=True, eq=False)
class BvhJoint:
    name: str
    parent: int  # index into Bvh.joints, -1 for the root
    offset: np.ndarray  # (3,) in file units
    channels: tuple[str, ...]
    end_site: np.ndarray | None  # (3,) offset of an End Site child, if any


@dataclass(frozen=True, eq=False)
class Bvh:
    joints: tuple[BvhJoint, ...]
    frame_time: float
    motion: np.ndarray  # (T, total channels) float64

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def fps(self) -> float:
        """1 / Frame Time, snapped to a whole rate within 0.05% (files round it: 0.033333, .0083333)."""
        fps = 1.0 / self.frame_time
        whole = round(fps)
        return float(whole) if whole > 0 and abs(fps - whole) < 5e-4 * whole else fps

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])


class _Tokens:
    def __init__(self, text: str, source: str) -> None:
        self.items = text.split()
        self.pos = 0
        self.source = source

    def error(self, message: str) -> ValueError:
        return ValueError(f"BVH {self.source}: {message} (at token {self.pos})")

    def next(self, what: str) -> str:
        if self.pos >= len(self.items):
            raise self.error(f"unexpected end of file, expected {what}")
        tok = self.items[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str) -> None:
        tok = self.next(repr(word))
        if tok != word:
            raise self.error(f"expected {word!r}, found {tok!r}")

    def number(self, what: str) -> float:
        tok = self.next(what)
        try:
            return float(tok)
        except ValueError:
            raise self.error(f"expected a number for {what}, found {tok!r}") from None


def _parse_offset(tok: _Tokens, joint: str) -> np.ndarray:
    tok.expect("OFFSET")
    return np.array([tok.number(f"OFFSET of {joint}") for _ in range(3)])


def _parse_joint(tok: _Tokens, name: str, parent: int, joints: list[BvhJoint]) -> None:
    tok.expect("{")
    offset = _parse_offset(tok, name)
    tok.expect("CHANNELS")
    count_tok = tok.next(f"channel count of {name}")
    if not count_tok.isdigit():
        raise tok.error(f"channel count of {name} must be an integer, found {count_tok!r}")
    channels = tuple(tok.next(f"channel of {name}") for _ in range(int(count_tok)))
    bad = [c for c in channels if c not in _CHANNELS]
    if bad:
        raise tok.error(f"joint {name} has unknown channel(s) {bad}")
    if len(set(channels)) != len(channels):
        raise tok.error(f"joint {name} repeats a channel: {channels}")
    index = len(joints)
    # End Site is filled in below; dataclass is frozen, so build the joint once we know it.
    joints.append(BvhJoint(name, parent, offset, channels, None))
    end_site: np.ndarray | None = None
    while True:
        word = tok.next(f"JOINT, End Site or '}}' in {name}")
        if word == "}":
            break
        if word == "JOINT":
            _parse_joint(tok, tok.next("joint name"), index, joints)
        elif word == "End":
            tok.expect("Site")
            tok.expect("{")
            end_site = _parse_offset(tok, f"End Site of {name}")
            tok.expect("}")
        else:
            raise tok.error(f"expected JOINT, End Site or '}}' in joint {name}, found {word!r}")
    joints[index] = BvhJoint(name, parent, offset, channels, end_site)


def parse_bvh(text: str, source: str = "<string>") -> Bvh:
    """Parse BVH text. Raises ValueError naming the problem when the file is malformed."""
    tok = _Tokens(text, source)
    tok.expect("HIERARCHY")
    tok.expect("ROOT")
    joints: list[BvhJoint] = []
    _parse_joint(tok, tok.next("root name"), -1, joints)
    tok.expect("MOTION")
    tok.expect("Frames:")
    frames_tok = tok.next("frame count")
    if not frames_tok.isdigit():
        raise tok.error(f"frame count must be an integer, found {frames_tok!r}")
    n_frames = int(frames_tok)
    tok.expect("Frame")
    tok.expect("Time:")
    frame_time = tok.number("Frame Time")
    if not frame_time > 0:
        raise tok.error(f"Frame Time must be positive, found {frame_time}")
    n_channels = sum(len(j.channels) for j in joints)
    values = tok.items[tok.pos :]
    if n_channels == 0:
        raise ValueError(f"BVH {source}: no joint has any channel")
    if len(values) < n_frames * n_channels or len(values) % n_channels:
        raise ValueError(
            f"BVH {source}: MOTION has {len(values)} values, expected {n_frames} frames x "
            f"{n_channels} channels = {n_frames * n_channels}"
        )
    # Whole extra rows beyond the declared count are dropped: Boxing_Toes.bvh declares 3069 frames
    # and holds 3070, and "Frames:" is what the file states.
    values = values[: n_frames * n_channels]
    try:
        motion = np.array(values, dtype=np.float64).reshape(n_frames, n_channels)
    except ValueError:
        raise ValueError(f"BVH {source}: MOTION data contains a value that is not a number") from None
    if not np.isfinite(motion).all():
        raise ValueError(f"BVH {source}: MOTION data contains NaN or infinite values")
    names = [j.name for j in joints]
    if len(set(names)) != len(names):
        raise ValueError(f"BVH {source}: duplicate joint names")
    return Bvh(tuple(joints), frame_time, motion)


def read_bvh(path: str | Path) -> Bvh:
    path = Path(path)
    return parse_bvh(path.read_text(encoding="utf-8", errors="replace"), source=str(path))


def axis_rotation(axis: int, degrees: np.ndarray) -> np.ndarray:
    """Rotation matrices (T, 3, 3) about axis 0/1/2 by angles in degrees (right-hand rule)."""
    a = np.radians(np.asarray(degrees, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    i, j = [k for k in range(3) if k != axis]
    if axis == 1:  # the cyclic pair after y is (z, x), not the sorted (x, z)
        i, j = j, i
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def forward_kinematics(bvh: Bvh) -> np.ndarray:
    """Global joint positions (T, J, 3) in file units, joints in file order."""
    n = bvh.num_frames
    motion = bvh.motion
    pos = np.zeros((n, len(bvh.joints), 3))
    rot = np.zeros((n, len(bvh.joints), 3, 3))
    col = 0
    for k, joint in enumerate(bvh.joints):
        local_t = np.broadcast_to(joint.offset, (n, 3)).copy()
        local_r = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        for ch in joint.channels:
            axis = _AXES[ch[0]]
            if ch.endswith("position"):
                local_t[:, axis] = motion[:, col]
            else:
                local_r = local_r @ axis_rotation(axis, motion[:, col])
            col += 1
        if joint.parent < 0:
            pos[:, k] = local_t
            rot[:, k] = local_r
        else:
            p_rot = rot[:, joint.parent]
            pos[:, k] = pos[:, joint.parent] + np.einsum("tij,tj->ti", p_rot, local_t)
            rot[:, k] = p_rot @ local_r
    return pos


def bvh_recording(
    bvh: Bvh,
    *,
    name: str,
    joint_map: JointMap,
    metres_per_unit: float,
    licence: str,
    source: str,
    permissive: bool = True,
    y_up: bool = True,
    shift_floor: bool = False,
) -> Recording:
    """Map a parsed BVH to the 17 canonical joints, in metres, z-up.

    ``shift_floor`` moves z so that the feet's 1st height percentile is 0 (skeleton.shift_to_floor),
    for takes without a floor. The registered BVH takes all have one at y = 0 (toes' 1st
    percentile within -2..+6 cm of it, ankles 5-10 cm above), so they keep it, like DeepMimic's
    and the climbing takes' floors; shifting would put the ankles, not the soles, on the floor.
    """
    positions = joint_map.extract(forward_kinematics(bvh), bvh.names) * metres_per_unit
    if y_up:
        positions = y_up_to_z_up(positions)
    return Recording(
        name=name,
        fps=bvh.fps,
        joints=shift_to_floor(positions) if shift_floor else positions,
        licence=licence,
        source=source,
        permissive=permissive,
    )
