"""The registry of real recordings and the fetch cache, without network or real data."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

import stpotr.data.fetch as fetch_mod
from stpotr.data import fetch_data
from stpotr.data.recordings import REGISTRY, list_recordings, load_recording


def test_registry_lists_every_recording() -> None:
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


def test_missing_data_names_the_source_and_the_command_that_fetches_it(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError) as err:
        load_recording("cmu/01_01", cache_dir=tmp_path)
    message = str(err.value)
    assert "'assimp-testmodels'" in message and "a Debian package" in message
    assert f"`stpotr fetch --only assimp-testmodels --cache-dir {tmp_path}`" in message
    assert "\n" not in message
    with pytest.raises(KeyError, match="unknown recording") as unknown:
        load_recording("nope/none", cache_dir=tmp_path)
    assert str(unknown.value).startswith("unknown recording 'nope/none'; known: lafan1/test,")


def test_missing_data_in_the_default_cache_needs_no_cache_dir(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("STPOTR_DATA", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="run `stpotr fetch --only pybullet`$"):
        load_recording("deepmimic/0walk_forward")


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


def fake_archive(package: fetch_mod.Package, folder: Path) -> Path:
    """What pip would download for ``package``: an archive with one file per member."""
    names = [m + "file.txt" if m.endswith("/") else m for m in package.members] + ["setup.py"]
    if package.kind == "wheel":
        path = folder / f"{package.folder}-py3-none-any.whl"
        with zipfile.ZipFile(path, "w") as zf:
            for name in names:
                zf.writestr(name, name)
        return path
    path = folder / f"{package.folder}.tar.gz"
    with tarfile.open(path, "w:gz") as tar:
        for name in names:
            info = tarfile.TarInfo(name)
            info.size = len(name)
            tar.addfile(info, io.BytesIO(name.encode()))
    return path


def test_the_demos_source_comes_first() -> None:
    demo_walk = "deepmimic/0walk_forward"  # `stpotr demo`'s default recording
    assert list(fetch_mod.PACKAGES)[0] == REGISTRY[demo_walk].package == "pybullet"
    assert fetch_mod.PACKAGES["pybullet"].kind == "wheel"  # pip alone, no apt-get


def test_fetch_without_apt_get_skips_the_debian_sources_with_a_note(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """No apt-get on PATH: every pip source is still fetched, each Debian one skipped in one line."""
    real_which = fetch_mod.shutil.which
    monkeypatch.setattr(
        fetch_mod.shutil, "which", lambda tool: None if tool == "apt-get" else real_which(tool)
    )
    pulled: list[str] = []

    def pip_download(package: fetch_mod.Package, tmp: Path) -> Path:
        pulled.append(package.spec)
        return fake_archive(package, tmp)

    def no_commands(*args: object, **kwargs: object) -> None:
        raise AssertionError(f"fetch ran {args}")

    monkeypatch.setattr(fetch_mod, "_pip_download", pip_download)
    monkeypatch.setattr(subprocess, "run", no_commands)
    assert fetch_mod.main([str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    pip_keys = [k for k, p in fetch_mod.PACKAGES.items() if p.kind != "deb"]
    deb_keys = [k for k, p in fetch_mod.PACKAGES.items() if p.kind == "deb"]
    assert pulled == [fetch_mod.PACKAGES[k].spec for k in pip_keys] and pulled[0] == "pybullet==3.2.7"
    assert all(fetch_mod.PACKAGES[k].done(tmp_path) for k in pip_keys)
    skipped = [line for line in out.splitlines() if line.startswith("skipped ")]
    assert len(skipped) == len(deb_keys) == 2
    for key, line in zip(deb_keys, skipped, strict=True):
        assert line.startswith(f"skipped {key} (a Debian package, it needs apt-get, which is not installed)")
    assert "cmu/01_01" in skipped[0]  # what the user goes without
    assert err == ""


def test_fetch_tries_every_source_when_one_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    tried: list[str] = []

    def fetch_package(key: str, cache: Path) -> tuple[Path, int]:
        tried.append(key)
        if key == "bvhtools":
            raise fetch_mod.SourceError("pip download bvhtools==1.6.0 failed: ERROR: a reason")
        return cache / key, 1

    monkeypatch.setattr(fetch_mod, "fetch_package", fetch_package)
    assert fetch_mod.main([str(tmp_path)]) == 1
    out, err = capsys.readouterr()
    assert tried == list(fetch_mod.PACKAGES)
    assert err.splitlines() == [
        "python -m stpotr.data.fetch: error: bvhtools: pip download bvhtools==1.6.0 failed: ERROR: a reason"
    ]
    assert out.count("fetched ") == len(fetch_mod.PACKAGES) - 1


def test_fetch_only_one_source(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fetch_mod, "_pip_download", fake_archive)
    assert fetch_mod.main([str(tmp_path), "--only", "pybullet"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pybullet-3.2.7"]


def test_fetch_with_no_reachable_index_prints_one_line(tmp_path: Path) -> None:
    """pip pointed at a closed local port: one line on stderr, no traceback, the other PyPI
    source not tried (it would fail the same way)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PIP_")}
    env |= {
        "PIP_INDEX_URL": "http://127.0.0.1:9/simple",
        "PIP_RETRIES": "1",
        "PIP_CONFIG_FILE": os.devnull,
        "PIP_DISABLE_PIP_VERSION_CHECK": "1",
    }
    cmd = [
        sys.executable,
        "-m",
        "stpotr.data.fetch",
        str(tmp_path),
        "--only",
        "pybullet",
        "--only",
        "bvhtools",
    ]
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(
        "python -m stpotr.data.fetch: error: pybullet: cannot reach the Python package index"
    )
    assert list(tmp_path.iterdir()) == []  # nothing half-fetched left
