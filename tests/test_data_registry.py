"""The registry of real recordings and the fetch cache, without network or real data."""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

import stpotr.data.fetch as fetch_mod
from stpotr.data import fetch_data
from stpotr.data.recordings import REGISTRY, list_recordings, load_recording


def test_registry_lists_every_section_4_recording() -> None:
    names = [r.name for r in list_recordings()]
    assert len(names) == 2 + 2 + 1 + 20 + 5 + 4
    assert {"c3d/pyc3dsample_testsample2", "c3d/dart_freeform", "c3d/dart_squat"} <= set(names)
    for name in ("lafan1/test", "lafan1/test2", "cmu/01_01", "cmu/01_03", "boxing/Boxing_Toes"):
        assert name in names
    assert "deepmimic/humanoid3d_walk" in names and "deepmimic/turn_left0" in names
    assert sum(n.startswith("climb/") for n in names) == 5
    assert "climb/mocap_climb_seq_0" in names
    permissive = [r.name for r in list_recordings(permissive_only=True)]
    assert all(r.permissive for r in list_recordings(permissive_only=True))
    assert set(names) - set(permissive) == {"lafan1/test", "lafan1/test2"}
    assert "CC BY-NC-ND" in REGISTRY["lafan1/test"].licence


def test_missing_data_tells_the_user_to_fetch(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="stpotr.data.fetch"):
        load_recording("cmu/01_01", cache_dir=tmp_path)
    with pytest.raises(KeyError, match="unknown recording"):
        load_recording("nope/none", cache_dir=tmp_path)


def test_load_recording_reads_from_the_cache_layout(tmp_path: Path) -> None:
    name = next(r.name for r in list_recordings() if r.name.startswith("climb/"))
    path = REGISTRY[name].file(tmp_path)
    path.parent.mkdir(parents=True)
    np.save(path, np.ones((30, 53, 3), dtype=np.float32))
    rec = load_recording(name, cache_dir=tmp_path)
    assert rec.name == name and rec.joints.shape == (30, 17, 3) and rec.licence == "Apache-2.0"


def test_fetch_skips_packages_already_there(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for package in fetch_mod.PACKAGES.values():
        (tmp_path / package.folder).mkdir()
        (tmp_path / package.folder / ".complete").write_text("x")

    def no_network(*args: object, **kwargs: object) -> None:
        raise AssertionError("fetch ran a command although everything was there")

    monkeypatch.setattr(subprocess, "run", no_network)
    assert fetch_data(tmp_path) == tmp_path
    assert fetch_mod.main([str(tmp_path)]) == 0


def test_fetch_extracts_only_the_needed_wheel_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    wheel = tmp_path / "pybullet-3.2.7-fake.whl"
    with zipfile.ZipFile(wheel, "w") as zf:
        zf.writestr("pybullet_data/data/motions/humanoid3d_walk.txt", "{}")
        zf.writestr("pybullet_data/humanoid/humanoid.urdf", "<robot/>")
        zf.writestr("pybullet_data/plane.urdf", "<robot/>")
        zf.writestr("pybullet.so", "binary")
    monkeypatch.setattr(fetch_mod, "_pip_download", lambda package, tmp: wheel)
    cache = tmp_path / "cache"
    dest, count = fetch_mod.fetch_package("pybullet", cache)
    assert count == 2
    assert (dest / "data/motions/humanoid3d_walk.txt").exists() and (dest / "humanoid/humanoid.urdf").exists()
    assert not (dest / "plane.urdf").exists() and not (dest / "pybullet.so").exists()
    assert fetch_mod.fetch_package("pybullet", cache) == (dest, 0)  # idempotent


def test_fetch_refuses_paths_leaving_the_cache(tmp_path: Path) -> None:
    package = fetch_mod.PACKAGES["pybullet"]
    with pytest.raises(ValueError, match="unsafe path"):
        fetch_mod._target(tmp_path, "pybullet_data/data/motions/../../../../etc/passwd", package)


def test_default_cache_is_outside_the_repo(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("STPOTR_DATA", str(tmp_path / "d"))
    assert fetch_mod.default_cache_dir() == tmp_path / "d"
    monkeypatch.delenv("STPOTR_DATA")
    assert fetch_mod.default_cache_dir() == Path.home() / ".cache" / "stpotr"
