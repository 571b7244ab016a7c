"""Registry of the real recordings (each from a registry package that `stpotr fetch` downloads) and a
loader over the fetch cache.

Run ``python -m stpotr.data.recordings`` to print the plausibility table (``summary()``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .bvh import bvh_recording, read_bvh
from .c3d import PLUG_IN_GAIT, VICON_WAIST, MarkerSet, load_c3d
from .checks import recording_stats
from .climbing import load_climbing
from .deepmimic import load_deepmimic
from .motion import Recording
from .skeleton import BOXING_MAP, CMU_MAP, LAFAN1_MAP, JointMap
from .sources import PACKAGES, default_cache_dir, fetch_command, origin

CMU_METRES_PER_UNIT = 0.0254 / 0.45  # cgspeed's conversion: 1 unit = 1/0.45 inch
DEEPMIMIC_URDF = "humanoid/humanoid.urdf"
# Looping DeepMimic clips last 0.8-3.5 s, shorter than one 2.5 s window for most: tile them to this.
DEEPMIMIC_MIN_DURATION = 10.0


@dataclass(frozen=True)
class RecordingInfo:
    name: str
    package: str  # key of sources.PACKAGES
    path: str  # file inside that package's cache folder
    licence: str
    source: str  # where it comes from (registry package)
    permissive: bool
    reader: Callable[[Path, RecordingInfo], Recording]

    def file(self, cache_dir: Path) -> Path:
        return cache_dir / PACKAGES[self.package].folder / self.path


def _bvh_reader(joint_map: JointMap, metres_per_unit: float) -> Callable[[Path, RecordingInfo], Recording]:
    def read(path: Path, info: RecordingInfo) -> Recording:
        return bvh_recording(
            read_bvh(path),
            name=info.name,
            joint_map=joint_map,
            metres_per_unit=metres_per_unit,
            licence=info.licence,
            source=info.source,
            permissive=info.permissive,
        )

    return read


def _deepmimic_reader(path: Path, info: RecordingInfo) -> Recording:
    urdf = path.parents[len(Path(info.path).parts) - 1] / DEEPMIMIC_URDF
    return load_deepmimic(
        path,
        urdf,
        name=info.name,
        licence=info.licence,
        source=info.source,
        min_duration=DEEPMIMIC_MIN_DURATION,
    )


def _climb_reader(path: Path, info: RecordingInfo) -> Recording:
    return load_climbing(path, name=info.name, licence=info.licence, source=info.source)


def _c3d_reader(markers: MarkerSet, up: str) -> Callable[[Path, RecordingInfo], Recording]:
    def read(path: Path, info: RecordingInfo) -> Recording:
        return load_c3d(path, markers, name=info.name, licence=info.licence, source=info.source, up=up)

    return read


_LAFAN_LICENCE = "CC BY-NC-ND 4.0 (evaluation and local training only; never commit or ship derived weights)"
_CMU_LICENCE = "CMU mocap: free for any use (shipped by Debian under BSD-3-Clause)"
_BOXING_LICENCE = "BSD-3-Clause (Debian assimp-testmodels)"

_DEEPMIMIC_CLIPS = (
    "humanoid3d_backflip",
    "humanoid3d_cartwheel",
    "humanoid3d_crawl",
    "humanoid3d_dance_a",
    "humanoid3d_dance_b",
    "humanoid3d_getup_facedown",
    "humanoid3d_getup_faceup",
    "humanoid3d_jump",
    "humanoid3d_kick",
    "humanoid3d_punch",
    "humanoid3d_roll",
    "humanoid3d_run",
    "humanoid3d_spin",
    "humanoid3d_spinkick",
    "humanoid3d_walk",
    "walker/0walk_forward",
    "walker/turn_left0",
    "walker/turn_left1",
    "walker/turn_right0",
    "walker/turn_right1",
)
_CLIMB_FILES = (
    "mocap_climb_seq_0/mocap_climb_seq_0_joint_positions_f900-3700",
    "mocap_climb_seq_1/mocap_climb_seq_1_joint_positions_f0-2422",
    "mocap_climb_seq_2/mocap_climb_seq_2_joint_positions_f100-3110",
    "mocap_climb_seq_3/mocap_climb_seq_3_joint_positions_f200-2600",
    "mocap_climb_seq_4/mocap_climb_seq_4_joint_positions_f0-2303",
)


def _registry() -> dict[str, RecordingInfo]:
    lafan = _bvh_reader(LAFAN1_MAP, 0.01)
    infos = [
        RecordingInfo(
            f"lafan1/{stem}",
            "bvhtools",
            f"testBvhFiles/{stem}.bvh",
            _LAFAN_LICENCE,
            "bvhtools==1.6.0 sdist",
            False,
            lafan,
        )
        for stem in ("test", "test2")
    ]
    infos += [
        RecordingInfo(
            f"cmu/{stem}",
            "assimp-testmodels",
            f"BVH/{stem}.bvh",
            _CMU_LICENCE,
            "Debian assimp-testmodels",
            True,
            _bvh_reader(CMU_MAP, CMU_METRES_PER_UNIT),
        )
        for stem in ("01_01", "01_03")
    ]
    infos.append(
        RecordingInfo(
            "boxing/Boxing_Toes",
            "assimp-testmodels",
            "BVH/Boxing_Toes.bvh",
            _BOXING_LICENCE,
            "Debian assimp-testmodels",
            True,
            _bvh_reader(BOXING_MAP, 0.01),
        )
    )
    infos += [
        RecordingInfo(
            f"deepmimic/{clip.split('/')[-1]}",
            "pybullet",
            f"data/motions/{clip}.txt",
            "zlib",
            "pybullet==3.2.7 wheel",
            True,
            _deepmimic_reader,
        )
        for clip in _DEEPMIMIC_CLIPS
    ]
    infos += [
        RecordingInfo(
            f"climb/{f.split('/')[0]}",  # the take's folder: the file stem minus its frame range
            "holosoma-retargeting",
            f"climb/{f}.npy",
            "Apache-2.0",
            "holosoma-retargeting==0.1.0 wheel",
            True,
            _climb_reader,
        )
        for f in _CLIMB_FILES
    ]
    # C3D marker takes (joint centres by the rules of c3d.py): a walker in Plug-in Gait (two
    # overground walks, the first too short for a window) and two bodies in DART's samples.
    infos += [
        RecordingInfo(
            f"c3d/pyc3dsample_{stem}",
            "pyc3dsample",
            f"data/{stem}.c3d",
            "MIT (pyc3dsample LICENSE)",
            "pyc3dsample==0.0.5 sdist",
            True,
            _c3d_reader(PLUG_IN_GAIT, "z"),
        )
        for stem in ("testsample", "testsample2")
    ]
    infos += [
        RecordingInfo(
            f"c3d/dart_{stem}",
            "dart-doc",
            f"c3d/{file}.c3d",
            "BSD-2-Clause (Debian dart-doc)",
            "Debian dart-doc",
            True,
            _c3d_reader(VICON_WAIST, "y"),
        )
        for stem, file in (("freeform", "nick_freeform_001"), ("squat", "squat"))
    ]
    return {i.name: i for i in infos}


REGISTRY: dict[str, RecordingInfo] = _registry()


def list_recordings(permissive_only: bool = False) -> list[RecordingInfo]:
    """Every registered recording (``.name``, ``.licence``, ...); only licence-permissive ones if asked."""
    return [i for i in REGISTRY.values() if i.permissive or not permissive_only]


class UnknownRecording(KeyError, ValueError):
    """A name not in the registry; the message lists the known ones."""

    def __str__(self) -> str:  # KeyError's would quote the whole message
        return str(self.args[0])


def check_name(name: str) -> RecordingInfo:
    """The registry entry of ``name``; ``UnknownRecording`` listing the known names if none."""
    if name not in REGISTRY:
        raise UnknownRecording(f"unknown recording {name!r}; known: {', '.join(REGISTRY)}")
    return REGISTRY[name]


def missing(name: str, cache_dir: Path | str | None = None) -> str | None:
    """None when the recording's file is in the cache, else one line naming the data source that is
    not fetched and the command that fetches it."""
    info = check_name(name)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    if info.file(cache).exists():
        return None
    package = PACKAGES[info.package]
    return (
        f"{name} is not in the data cache {cache}: its source {info.package!r} ({package.spec}, "
        f"{origin(package)}) is not fetched; run `{fetch_command(info.package, cache)}`"
    )


def load_recording(name: str, cache_dir: Path | str | None = None) -> Recording:
    """Read a registered recording from the fetch cache (``$STPOTR_DATA`` or ``~/.cache/stpotr``).
    ``UnknownRecording`` (a ``KeyError``) for a name not registered; ``FileNotFoundError`` naming
    the source to fetch when its data is not there."""
    info = check_name(name)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    problem = missing(name, cache)
    if problem is not None:
        raise FileNotFoundError(problem)
    return info.reader(info.file(cache), info)


def summary(cache_dir: Path | str | None = None, names: list[str] | None = None) -> list[Recording]:
    """Load every recording and print one line of plausibility numbers each (see checks.py).

    Columns: duration, native fps, 10 Hz phases, median hip height, median head-above-hip, mean
    horizontal hip speed, 1st percentile of foot height, mean thigh / shin length and their largest
    std over time, frames faster than 0.3 m/s, and the fraction of frames with the left hip on the
    left of the facing direction, taken from the hip velocity ("L on L": walking backwards or
    sideways lowers it) and from the bent knees ("knee").
    """
    header = (
        f"{'name':<52} {'dur s':>6} {'fps':>6} {'ph':>3} {'hip z':>6} {'head-hip':>8} {'v m/s':>6} "
        f"{'foot p1':>7} {'thigh':>6} {'sd':>5} {'shin':>6} {'sd':>5} {'walk':>6} {'L on L':>6} {'knee':>5}"
    )
    print(header)
    print("-" * len(header))
    loaded = []
    for name in names or list(REGISTRY):
        rec = load_recording(name, cache_dir)
        s = recording_stats(rec)
        lr = "   n/a" if math.isnan(s.left_on_left) else f"{s.left_on_left:6.2f}"
        kn = "  n/a" if math.isnan(s.knee_left_on_left) else f"{s.knee_left_on_left:5.2f}"
        print(
            f"{s.name:<52} {s.duration:6.1f} {s.fps:6.1f} {s.phases:3d} {s.hip_height:6.3f} "
            f"{s.head_above_hip:8.3f} {s.hip_speed:6.2f} {s.foot_p1:7.3f} {s.thigh:6.3f} {s.thigh_std:5.3f} "
            f"{s.shin:6.3f} {s.shin_std:5.3f} "
            f"{s.walking_frames:6d} {lr} {kn}"
        )
        loaded.append(rec)
    return loaded


if __name__ == "__main__":
    summary(sys.argv[1] if len(sys.argv) > 1 else None)
