"""The `stpotr` command as a new user meets it: `stpotr eval` end to end on a synthetic recording
(CI has no downloaded data), one-line errors checked before any long work, help, version, atomic
result files."""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import stpotr
import stpotr.data
from stpotr import atomic, cli, demo, metrics, scoring
from stpotr.data import Recording
from stpotr.data import fetch as fetch_mod
from stpotr.demo import viz
from stpotr.train.dataset import synthetic_walk

ROOT = Path(__file__).resolve().parents[1]
DEMO_DATA = fetch_mod.PACKAGES["pybullet"]
have_demo_data = pytest.mark.skipif(
    not DEMO_DATA.done(fetch_mod.default_cache_dir()), reason="the demo's walk is not fetched (stpotr fetch)"
)


def stpotr_cmd(
    *args: str, timeout: float = 120, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    """`stpotr ARGS` in a fresh interpreter (exit status and stderr as a user sees them)."""
    return subprocess.run(
        [sys.executable, "-m", "stpotr", *args], capture_output=True, text=True, timeout=timeout, env=env
    )


def test_eval_scores_model_and_baselines(
    tmp_path: Path, random_small: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    joints = synthetic_walk(np.random.default_rng(3), 6.0)
    rec = Recording("synthetic/walk", 30.0, joints, "none", "test", True)
    monkeypatch.setattr(stpotr.data, "load_recording", lambda name: rec)
    monkeypatch.setattr(cli, "_check_names", lambda names: None)  # not a registered name
    monkeypatch.setattr(cli, "_check_data", lambda names: None)
    out = tmp_path / "eval.json"
    args = ["eval", "--weights", str(random_small), "--recording", "synthetic/walk", "--json", str(out)]
    assert cli.main(args) == 0
    printed = capsys.readouterr().out
    assert "synthetic/walk" in printed and "zero velocity" in printed
    results = json.loads(out.read_text())["synthetic/walk"]
    x, y = stpotr.data.make_windows(stpotr.data.resample_phases(joints, 30.0, 10.0), 5, 20, stride=1)
    walking, turning = metrics.walking(x), metrics.turning(x, y)
    assert 0 < walking.sum() < len(x) and 0 < turning.sum() < len(x)  # every slice is non-trivial here
    assert list(results) == ["all", "walking", "turning"]
    for name, keep in (("all", np.ones(len(x), dtype=bool)), ("walking", walking), ("turning", turning)):
        res = results[name]
        assert set(res) == {
            "stpotr",
            "zero velocity",
            "constant velocity",
            "fitted velocity",
            metrics.HOLD,
            "_windows",
        }
        assert res["_windows"]["count"] == keep.sum()
        expected = metrics.summarise(metrics.fitted_velocity(x[keep]), y[keep])
        assert res["fitted velocity"]["trajectory_ade"] == pytest.approx(expected["trajectory_ade"])
        assert res["fitted velocity"]["facing_at_1s"] == pytest.approx(expected["facing_at_1s"])
        assert all(np.isfinite(v) for v in res["stpotr"].values())
        # The hold-heading reference: facing numbers only, zero velocity's facing.
        hold = res[metrics.HOLD]
        assert set(hold) == {k for k in res["zero velocity"] if k.startswith("facing")}
        assert hold == {k: pytest.approx(res["zero velocity"][k]) for k in hold}
    # The printed tables: the facing columns for every method, the reference's only facing.
    assert "### synthetic/walk, turning windows" in printed
    header = next(line for line in printed.splitlines() if line.startswith("| method |"))
    assert header.endswith("| facing_at_0.5s | facing_at_1s | facing_at_2s |")
    for line in printed.splitlines():
        if line.startswith(f"| {metrics.HOLD} |"):
            assert line.count("| - ") == 5 and not line.rstrip(" |").endswith("-")
        elif line.startswith("| stpotr |"):
            assert len(line.split("|")) == len(header.split("|")) and "-" not in line.split("|")[-2]
    # 6 s at 30 fps -> 3 phases of 60 frames -> 36 windows each.
    assert results["all"]["_windows"]["count"] == 3 * (60 - 25 + 1)
    # At 16 bits the model's row moves by the weights' rounding, the baselines not at all.
    out16 = tmp_path / "eval16.json"
    assert cli.main([*args[:-1], str(out16), "--precision", "f16"]) == 0
    res16 = json.loads(out16.read_text())["synthetic/walk"]["all"]
    assert res16["zero velocity"] == results["all"]["zero velocity"]
    ade, ade16 = results["all"]["stpotr"]["trajectory_ade"], res16["stpotr"]["trajectory_ade"]
    assert ade16 != ade and ade16 == pytest.approx(ade, rel=1e-2)


def test_eval_without_recording_or_test_split_fails_clearly(
    random_small: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["eval", "--weights", str(random_small)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("stpotr eval: error: no --recording given") and err.count("\n") == 1


@pytest.fixture()
def no_long_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """The demo's data counts as fetched, and anything that reads it or simulates fails the test:
    the errors below must come before."""

    def long_work(*args: object, **kwargs: object) -> None:
        raise AssertionError("the long work started before the options were checked")

    monkeypatch.setattr(cli, "_check_data", lambda names: None)
    monkeypatch.setattr(demo, "real_scenarios", long_work)
    monkeypatch.setattr(demo, "run_study", long_work)
    monkeypatch.setattr(stpotr.data, "load_recording", long_work)


KNOWN = "known: lafan1/test, lafan1/test2, cmu/01_01"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["eval", "--weights", "/nonexistent.safetensors", "--recording", "climb/mocap_climb_seq_0"],
            "cannot read weights",
        ),
        (["eval", "--recording", "nosuch"], f"unknown recording 'nosuch'; {KNOWN}"),
        (["eval", "--recording", "cmu/01_01", "--threads", "0"], "--threads must be an integer from 1 to "),
        (["demo", "--quick", "--recording", "nosuch"], f"unknown recording 'nosuch'; {KNOWN}"),
        (["demo", "--quick", "--seconds", "0.5"], "--seconds must be at least 2.9 for this model"),
        (["demo", "--quick", "--seconds", "2.8"], "--seconds must be at least 2.9 for this model"),
        (
            ["demo", "--quick", "--seconds", "-5"],
            "--seconds must be a number > 0 and at most 300 (s), got -5",
        ),
        (["demo", "--quick", "--seconds", "0"], "--seconds must be a number > 0 and at most 300"),
        (["demo", "--quick", "--seconds", "inf"], "--seconds must be a number > 0 and at most 300"),
        (["demo", "--quick", "--seconds", "nan"], "--seconds must be a number > 0 and at most 300"),
        (["demo", "--quick", "--seconds", "1e9"], "--seconds must be a number > 0 and at most 300"),
        (["demo", "--quick", "--seconds", "300.1"], "--seconds must be a number > 0 and at most 300"),
        (["demo", "--quick", "--noise", "-0.01"], "--noise must be a finite number >= 0 (m)"),
        (["demo", "--quick", "--noise", "inf"], "--noise must be a finite number >= 0 (m)"),
        (["demo", "--quick", "--noise", "nan"], "--noise must be a finite number >= 0 (m)"),
        (["demo", "--quick", "--playback", "-1"], "--playback must be a speed factor from 0.1 to 10"),
        (["demo", "--quick", "--playback", "0"], "--playback must be a speed factor from 0.1 to 10"),
        (["demo", "--quick", "--playback", "inf"], "--playback must be a speed factor from 0.1 to 10"),
        (["demo", "--quick", "--playback", "nan"], "--playback must be a speed factor from 0.1 to 10"),
        (["demo", "--quick", "--threads", "0"], "--threads must be an integer from 1 to "),
        (["demo", "--quick", "--threads", "100000"], "--threads must be an integer from 1 to "),
        (["demo", "--quick", "--seed", "-1"], "--seed must be an integer >= 0, got -1"),
        (["demo", "--quick", "--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_what_a_user_can_fix_is_one_line_not_a_traceback(
    argv: list[str], message: str, tmp_path: Path, no_long_work: None, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = [*argv, "--out", str(out)] if argv[0] == "demo" else argv
    assert cli.main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"stpotr {argv[0]}: error: ") and message in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (out / "follow.json").exists()


def test_the_shortest_path_is_one_whole_episode(tmp_path: Path, synthetic_demo: None) -> None:
    """2.9 s for the bundled model (10 observed + 20 predicted frames, less one): one control step
    with the whole history and the whole true future. It runs; a frame less has no step."""
    predictor = stpotr.Predictor.load()
    window = (predictor.history_frames, predictor.n_out)
    assert window == (10, 20) and demo.shortest_seconds(window) == 2.9
    assert len(demo.control_steps(30, window)) == 1 and len(demo.control_steps(29, window)) == 0
    assert cli.main(["demo", "--quick", "--seconds", "2.9", "--out", str(tmp_path / "out")]) == 0
    short = demo.synthetic_scenario(synthetic_walk(np.random.default_rng(4), 3.0), "short").joints[:29]
    with pytest.raises(ValueError, match="no control step: it needs at least 30 .10 observed . 20 predicted"):
        demo.predictions("oracle", short, short, predictor)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["demo", "--recording", "nosuch"], f"unknown recording 'nosuch'; {KNOWN}"),
        (["demo", "--seconds", "-5"], "--seconds must be a number > 0 and at most 300"),
        (["demo", "--seconds", "inf"], "--seconds must be a number > 0 and at most 300"),
        (["demo", "--seconds", "1e9"], "--seconds must be a number > 0 and at most 300"),
        (["demo", "--seconds", "abc"], "argument --seconds: invalid float value: 'abc'"),
        (["fetch", "--only", "nosuch"], "argument --only: invalid choice: 'nosuch'"),
        (["eval", "--recording", "nosuch"], f"unknown recording 'nosuch'; {KNOWN}"),
    ],
)
def test_user_errors_exit_1_with_one_line_from_the_command(
    argv: list[str], message: str, tmp_path: Path
) -> None:
    result = stpotr_cmd(*argv, *(["--out", str(tmp_path / "out")] if argv[0] == "demo" else []), timeout=60)
    assert result.returncode == 1
    assert result.stderr.startswith(f"stpotr {argv[0]}: error: ") and message in result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert result.stdout == "" and not (tmp_path / "out").exists()


def test_ros_without_rospy_is_one_line() -> None:
    """No rospy on this Python's path nor Debian's: the node's install hint, not a traceback."""
    code = (
        "import sys\nsys.modules['rospy'] = None\n"  # an import of rospy now fails
        "import stpotr.ros.node as node\nnode.DEBIAN_DIST = '/nonexistent'\n"
        "from stpotr import cli\nraise SystemExit(cli.main(['ros']))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert result.stderr.startswith("stpotr ros: error: the ROS node needs ROS 1's rospy: on Debian, apt-get")
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr


def test_an_unwritable_out_is_found_before_the_run(
    tmp_path: Path, no_long_work: None, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    for argv, folder in (
        (["demo", "--quick", "--out", str(blocker / "out")], blocker / "out"),
        (["demo", "--quick", "--out", str(tmp_path / "ok"), "--rrd", str(blocker / "x.rrd")], blocker),
        (["eval", "--recording", "cmu/01_01", "--json", str(blocker / "eval.json")], blocker),
    ):
        assert cli.main(argv) == 1
        err = capsys.readouterr().err
        assert (
            err == f"stpotr {argv[0]}: error: cannot write to {folder}/: {blocker} is a file, not a folder\n"
        )


def test_missing_data_says_which_source_and_the_command(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("STPOTR_DATA", str(tmp_path / "empty-cache"))
    monkeypatch.setattr(demo, "run_study", lambda *a, **k: pytest.fail("simulated without data"))
    assert cli.main(["demo", "--quick", "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("stpotr demo: error: deepmimic/0walk_forward is not in the data cache ")
    assert "its source 'pybullet' (pybullet==3.2.7, from PyPI)" in err
    assert err.endswith("run `stpotr fetch --only pybullet`\n")
    assert cli.main(["eval", "--recording", "cmu/01_01"]) == 1
    assert capsys.readouterr().err.endswith("run `stpotr fetch --only assimp-testmodels`\n")


def test_fetch_only_one_source(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`stpotr fetch --only pybullet`: the demo's walk and nothing else (pip's download faked)."""

    def wheel(package: fetch_mod.Package, folder: Path) -> Path:
        import zipfile

        path = folder / "pybullet-3.2.7-py3-none-any.whl"
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("pybullet_data/data/motions/0walk_forward.txt", "{}")
            zf.writestr("pybullet_data/humanoid/humanoid.urdf", "<robot/>")
        return path

    monkeypatch.setattr(fetch_mod, "_pip_download", wheel)
    monkeypatch.setattr(fetch_mod, "_apt_download", lambda *a: pytest.fail("fetched a Debian package"))
    assert cli.main(["fetch", "--cache-dir", str(tmp_path), "--only", "pybullet"]) == 0
    assert [p.name for p in tmp_path.iterdir()] == ["pybullet-3.2.7"]
    assert capsys.readouterr().out.startswith("fetched pybullet (pybullet==3.2.7): 2 files -> ")


def test_every_option_has_help_and_the_defaults_show(capsys: pytest.CaptureFixture[str]) -> None:
    ap = cli.parser()
    subs = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subs.choices.items():
        for action in sub._actions:
            assert action.help, f"stpotr {name} {action.option_strings} has no help"
    with pytest.raises(SystemExit) as done:
        cli.main(["demo", "--help"])
    assert done.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    for shown in (
        "--threads THREADS prediction threads",
        "(default: 1)",
        "--seed SEED seed of the observation noise",
        "--no-png do not draw the PNG top views",
        "(default: 18.0)",
        "(default: 0.01)",
        "(default: deepmimic/0walk_forward)",
        "(default: stpotr-demo)",
        "playback speed factor of the walk, 0.1 to 10 (1: as recorded",
    ):
        assert shown in text, shown
    assert "(default: None)" not in text and "(default: False)" not in text


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        cli.main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out == f"stpotr {stpotr.__version__}\n"
    assert stpotr.__version__ == "0.1.0"  # pyproject.toml's


def test_dir_lists_the_public_api_only() -> None:
    assert dir(stpotr) == sorted(stpotr.__all__)
    assert not {"Any", "TYPE_CHECKING", "annotations", "_LAZY", "importlib"} & set(dir(stpotr))
    for name in stpotr.__all__:
        assert getattr(stpotr, name) is not None
    assert set(stpotr._LAZY) | {"__version__"} == set(stpotr.__all__)


# ---- result files: written whole, a run's set replaced together --------------------------------


class Interrupt:
    """Ctrl-C (KeyboardInterrupt) at the k-th call of any wrapped function."""

    def __init__(self, k: int) -> None:
        self.k, self.calls, self.where = k, 0, ""

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapped(*args: Any, **kwargs: Any) -> Any:
            self.calls += 1
            if self.calls == self.k:
                self.where = name
                raise KeyboardInterrupt
            return fn(*args, **kwargs)

        return wrapped


def fake_drawing(kind: str) -> Callable[..., Path]:
    """A stand-in for a PNG or .rrd: its content depends on the study (so on the run)."""

    def draw(study: demo.Study, path: str | Path, *args: object, **kwargs: object) -> Path:
        Path(path).write_bytes(f"{kind} of {study.config.seed} {study.config.noise}".encode())
        return Path(path)

    return draw


def snapshot(folder: Path) -> dict[str, bytes]:
    names = sorted(p.name for p in folder.iterdir()) if folder.exists() else []
    assert not [n for n in names if atomic.TEMP_MARK in n], names  # no temporary file left
    return {n: (folder / n).read_bytes() for n in names}


@pytest.fixture()
def synthetic_demo(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """`stpotr demo` on a synthetic walker (no data needed), each run's studies computed once, fast
    stand-ins for the drawings."""
    walk = synthetic_walk(np.random.default_rng(5), 5.0)
    scenario = demo.synthetic_scenario(walk, "synthetic")
    monkeypatch.setattr(demo, "real_scenarios", lambda recording, seconds, playback: [scenario])
    monkeypatch.setattr(cli, "_check_data", lambda names: None)
    real = cli._demo_studies
    memo: dict[tuple[int, float], Any] = {}

    def studies(args: argparse.Namespace, predictor: Any) -> Any:
        key = (args.seed, args.noise)
        if key not in memo:
            memo[key] = real(args, predictor)
        return memo[key]

    monkeypatch.setattr(cli, "_demo_studies", studies)
    monkeypatch.setattr(viz, "available", lambda: {"png": True, "rrd": True})
    monkeypatch.setattr(viz, "plot_study", fake_drawing("png"))
    monkeypatch.setattr(viz, "write_rrd", fake_drawing("rrd"))
    yield


@pytest.mark.parametrize("previous_run", [True, False])
def test_an_interrupted_demo_leaves_the_previous_set_or_the_new_one(
    previous_run: bool, tmp_path: Path, synthetic_demo: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C at every write, fsync, keep and rename of the run's files (follow.md, follow.json,
    the PNG, the .rrd), in turn: the folder holds the previous run's files or the new run's,
    each whole, never some of each; no temporary file is left."""
    out = tmp_path / "out"

    def demo(seed: int) -> int:
        return cli.main(["demo", "--quick", "--seconds", "3", "--out", str(out), "--seed", str(seed)])

    assert demo(1) == 0
    new = snapshot(out)
    assert set(new) == {"follow.md", "follow.json", "follow_topview.png", "follow.rrd"}
    previous: dict[str, bytes] = {}
    if previous_run:
        assert demo(0) == 0
        previous = snapshot(out)
        assert all(previous[n] != new[n] for n in new if n != "follow.md") and set(previous) == set(new)
    else:
        for path in out.iterdir():
            path.unlink()
    where = []
    for k in range(1, 200):
        interrupt = Interrupt(k)
        with monkeypatch.context() as m:
            for name in ("_write", "_fsync_file", "_keep", "_replace"):
                m.setattr(atomic, name, interrupt.wrap(name, getattr(atomic, name)))
            m.setattr(viz, "plot_study", interrupt.wrap("plot_study", viz.plot_study))
            m.setattr(viz, "write_rrd", interrupt.wrap("write_rrd", viz.write_rrd))
            rc = demo(1)
        state = snapshot(out)
        if not interrupt.where:  # fewer calls than k: it ran to the end
            assert rc == 0 and state == new
            break
        assert rc == 130
        assert state == previous, f"interrupted in call {k} ({interrupt.where}): a mix of runs"
        where.append(interrupt.where)
    else:
        pytest.fail("the demo never completed")
    # Interrupted while drawing, writing and fsyncing, and between the renames of the set.
    assert {"plot_study", "write_rrd", "_write", "_fsync_file", "_replace"} <= set(where)
    assert where.count("_replace") == 4 and ("_keep" in where) == previous_run


def test_an_interrupted_eval_keeps_the_previous_json(
    tmp_path: Path, random_small: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    joints = synthetic_walk(np.random.default_rng(3), 4.0)
    rec = Recording("synthetic/walk", 30.0, joints, "none", "test", True)
    monkeypatch.setattr(stpotr.data, "load_recording", lambda name: rec)
    monkeypatch.setattr(cli, "_check_names", lambda names: None)
    monkeypatch.setattr(cli, "_check_data", lambda names: None)
    out = tmp_path / "eval.json"
    out.write_text('{"previous": "run"}')

    def interrupted(src: Path, dst: Path) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic, "_replace", interrupted)
    args = ["eval", "--weights", str(random_small), "--recording", "synthetic/walk", "--json", str(out)]
    assert cli.main(args) == 130
    assert out.read_text() == '{"previous": "run"}' and snapshot(tmp_path) == {"eval.json": out.read_bytes()}
    monkeypatch.undo()
    monkeypatch.setattr(stpotr.data, "load_recording", lambda name: rec)
    monkeypatch.setattr(cli, "_check_names", lambda names: None)
    monkeypatch.setattr(cli, "_check_data", lambda names: None)
    assert cli.main(args) == 0
    assert set(json.loads(out.read_text())) == {"synthetic/walk"}


def test_atomic_write_file_replaces_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "r.json"
    atomic.write_file(target, "old")

    def disk_full(path: Path, data: bytes) -> None:
        with open(path, "wb") as fh:
            fh.write(data[:3])  # a partial write, then the error
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic, "_write", disk_full)
    with pytest.raises(OSError, match="No space left"):
        atomic.write_file(target, "new content")
    assert target.read_text() == "old" and snapshot(tmp_path) == {"r.json": b"old"}
    monkeypatch.undo()
    atomic.write_file(target, "new content")
    assert target.read_text() == "new content"
    assert target.stat().st_mode & 0o777 == 0o666 & ~current_umask()  # as open() would make it


def test_atomic_writes_never_replace_what_is_not_a_regular_file(tmp_path: Path) -> None:
    """Renaming over /dev/null (an --out a user might give) would replace the device."""
    folder = tmp_path / "a_folder"
    folder.mkdir()
    for target in (Path("/dev/null"), folder):
        with pytest.raises(OSError, match="not a regular file"):
            atomic.write_file(target, "data")
        with pytest.raises(OSError, match="not a regular file"), atomic.FileSet() as files:
            files.add_text(target, "data")
    assert Path("/dev/null").is_char_device() and folder.is_dir() and list(tmp_path.iterdir()) == [folder]


def test_ctrl_c_waits_for_the_renames() -> None:
    """A real SIGINT during a commit's renames is held until they are done, then raised."""
    import signal
    import threading

    done = []
    # Python's own Ctrl-C handler, as in a terminal (a shell starts background jobs with SIGINT
    # ignored, and the held signal then rightly raises nothing).
    outer = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            with atomic._sigint_held():
                # To this thread: a process-wide signal may be taken by another thread (the
                # worker pool's), whose handler then runs after the block on a busy machine.
                signal.pthread_kill(threading.get_ident(), signal.SIGINT)
                done.append("renamed")  # still running: the signal waited
        assert done == ["renamed"]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, outer)


def current_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@have_demo_data
def test_the_demo_writes_its_files_under_their_names(tmp_path: Path) -> None:
    """The real drawings too (matplotlib, rerun): in place under their own names, readable by
    others, the JSON naming every study; no spec citation in what it writes."""
    out = tmp_path / "out"
    result = stpotr_cmd("demo", "--quick", "--seconds", "2.9", "--out", str(out), timeout=300)
    assert result.returncode == 0, result.stderr
    files = snapshot(out)
    assert set(files) == {"follow.md", "follow.json", "follow_topview.png", "follow.rrd"}
    assert files["follow_topview.png"][:8] == b"\x89PNG\r\n\x1a\n" and files["follow.rrd"][:4] == b"RRF2"
    assert all((out / n).stat().st_mode & 0o044 for n in files)  # not private to the user
    assert list(json.loads(files["follow.json"])["studies"]) == ["follow"]
    md = files["follow.md"].decode()
    assert "![follow](follow_topview.png)" in md and "SPEC" not in md
    assert "\r" not in result.stderr  # not a terminal: plain lines


def test_generated_text_cites_no_spec(tmp_path: Path, synthetic_demo: None) -> None:
    """What the demo writes, and the code and results it comes from, cite no document a reader
    of the repository does not have."""
    out = tmp_path / "out"
    assert cli.main(["demo", "--quick", "--seconds", "3", "--out", str(out)]) == 0
    md = (out / "follow.md").read_text()
    assert "SPEC" not in md and "section 5" not in md
    cited = [
        f"{path.relative_to(ROOT)}:{n}"
        for folder in ("python", "training", "docs/results")
        for path in sorted((ROOT / folder).rglob("*"))
        if path.suffix in (".py", ".md", ".json", ".pyi")
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1)
        if "SPEC section" in line or "SPEC defect" in line or "SPEC is" in line
    ]
    assert cited == []


def _bvh_of_another_skeleton(path: Path) -> None:
    """A BVH whose only joint is named `Pelvis`: no known joint map."""
    path.write_text(
        "HIERARCHY\nROOT Pelvis\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Xrotation Yrotation\n End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 2\n"
        "Frame Time: 0.033333\n0 0 0 0 0 0\n0 0 0 0 0 0\n"
    )


def _walks(folder: Path, names: Sequence[str], seconds: float, seed: int) -> None:
    """Synthetic walks at 30 fps as npz recordings named `names` in `folder` (made if missing)."""
    folder.mkdir(exist_ok=True)
    rng = np.random.default_rng(seed)
    for name in names:
        np.savez(folder / f"{name}.npz", joints=synthetic_walk(rng, seconds), fps=30.0)


def _junk(folder: Path) -> None:
    """One file of each kind a folder of recordings must refuse by name."""
    rng = np.random.default_rng(3)
    np.savez(folder / "half_second.npz", joints=synthetic_walk(rng, 0.5), fps=30.0)
    broken = synthetic_walk(rng, 5.0)
    broken[3:, 5] = np.nan
    np.savez(folder / "nan_markers.npz", joints=broken, fps=30.0)
    _bvh_of_another_skeleton(folder / "other_skeleton.bvh")


def test_eval_on_a_folder_compares_with_the_bundled_default_and_names_what_it_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _walks(tmp_path, ["walk0", "walk1"], 8.0, seed=0)
    _junk(tmp_path)
    out = tmp_path / "eval.json"
    # The bundled default against itself: no second row, no verdict.
    assert cli.main(["eval", "--data", str(tmp_path), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["used"] == ["walk0.npz", "walk1.npz"] and len(result["refused"]) == 3
    assert list(result["methods"]) == ["this model", "constant velocity", metrics.BLEND, metrics.HOLD]
    for why in (
        "half_second.npz: too short",
        "nan_markers.npz: joints must be finite",
        "other_skeleton.bvh: ",
    ):
        assert why in text
    # Another file: the bundled default beside it, and whether it did better.
    other = ROOT / "tests" / "fixtures" / "shipped.safetensors"
    assert cli.main(["eval", "--data", str(tmp_path), "--weights", str(other)]) == 0
    text = capsys.readouterr().out
    assert "| bundled default |" in text and "This model is" in text and "than the bundled default" in text
    mine = stpotr.Predictor.load(other)
    x, y, _, _ = scoring.folder_windows(str(tmp_path), 10, 20)
    hip = np.linalg.norm(mine.predict(x).joints[:, -1, 0] - y[:, -1, 0], axis=-1).mean()
    row = next(line for line in text.splitlines() if line.startswith("| this model |"))
    assert row.split("|")[2].strip() == f"{hip:.3f}"


@pytest.mark.parametrize("what", ["junk", "empty", "missing"])
def test_eval_on_a_folder_with_nothing_usable_is_one_line(tmp_path: Path, what: str) -> None:
    folder = tmp_path / "recordings"
    if what != "missing":
        folder.mkdir()
    if what == "junk":
        _junk(folder)
    result = stpotr_cmd("eval", "--data", str(folder), timeout=60)
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.startswith("stpotr eval: error: ") and result.stderr.count("\n") == 1
    expected = {
        "junk": "nothing usable in 3 file(s): half_second.npz: too short",
        "empty": "holds no .bvh, .c3d, .npz file",
        "missing": "does not exist",
    }[what]
    assert expected in result.stderr and "Traceback" not in result.stderr


def test_finetune_on_a_folder_of_bvh_c3d_and_npz_writes_a_model_and_says_whether_it_paid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """End to end, as a user runs it: four walks in three formats (and junk), a few steps."""
    from test_data_bvh import lafan_like_bvh
    from test_data_c3d_walks import PIG, write_c3d

    data = tmp_path / "recordings"
    _walks(data, ["a_walk0", "a_walk1"], 25.0, seed=1)
    (data / "b_walk.bvh").write_text(lafan_like_bvh(750, 3.0))  # 25 s at 0.9 m/s
    write_c3d(data / "c_walk.c3d", PIG, frames=2500)  # 25 s at 1 m/s
    _junk(data)
    out, table = tmp_path / "mine.safetensors", tmp_path / "table.json"
    argv = ["finetune", str(data), "--out", str(out), "--steps", "4", "--json", str(table)]
    assert cli.main([*argv, "--run-dir", str(tmp_path / "run")]) == 0
    text = capsys.readouterr().out
    result = json.loads(table.read_text())
    assert result["used"] == ["c_walk.c3d"]  # the last by name, held out whole
    assert "held out whole: c_walk (1 of 4 recordings)" in text
    assert list(result["methods"]) == [
        "this model",
        "bundled default",
        "constant velocity",
        metrics.BLEND,
        metrics.HOLD,
    ]
    assert "This model is" in text and "than the bundled default" in text
    for why in ("half_second.npz: too short", "nan_markers.npz: joints must be finite", "other_skeleton.bvh"):
        assert why in text
    mine = stpotr.Predictor.load(out)  # a file like any other: the core's checks passed
    info = json.loads(mine.metadata["training"])
    done = info["finetune"]
    assert done["recipe"]["steps"] == 4 and done["scores"] == result["methods"]
    assert [f["file"] for f in done["data"]["files"]] == [
        "a_walk0.npz",
        "a_walk1.npz",
        "b_walk.bvh",
        "c_walk.c3d",
    ]
    assert all(f["bytes"] == (data / f["file"]).stat().st_size for f in done["data"]["files"])
    assert info["command"].startswith("stpotr finetune") and "stpotr-finetune-" not in json.dumps(info)
    assert mine.config.get("gains") is not None  # refit, not the bundled default's
    hist = np.stack([synthetic_walk(np.random.default_rng(7), 1.0)[::3][:10]])
    assert np.isfinite(mine.predict(hist).joints).all()


@pytest.mark.parametrize("what", ["junk", "one_short", "empty", "missing"])
def test_finetune_with_nothing_usable_is_one_line(tmp_path: Path, what: str) -> None:
    folder = tmp_path / "recordings"
    if what != "missing":
        folder.mkdir()
    if what in ("junk", "one_short"):
        _junk(folder)
    if what == "one_short":  # usable, but its last 15 % holds no window
        np.savez(folder / "walk.npz", joints=synthetic_walk(np.random.default_rng(0), 8.0), fps=30.0)
    result = stpotr_cmd("finetune", str(folder), "--out", str(tmp_path / "m.safetensors"), timeout=120)
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.startswith("stpotr finetune: error: ") and result.stderr.count("\n") == 1
    expected = {
        "junk": "nothing usable in 3 file(s)",
        "one_short": "held-out part is shorter than one",
        "empty": "holds no .bvh, .c3d, .npz file",
        "missing": "does not exist",
    }[what]
    assert expected in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "m.safetensors").exists()


def test_finetune_interrupted_leaves_the_file_that_was_there(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from stpotr.train import train

    data = tmp_path / "recordings"
    _walks(data, ["walk0", "walk1"], 25.0, seed=2)
    out = tmp_path / "mine.safetensors"
    out.write_bytes(b"the last good file")

    def interrupted(argv: list[str]) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(train, "main", interrupted)
    assert cli.main(["finetune", str(data), "--out", str(out), "--run-dir", str(tmp_path / "run")]) == 130
    assert out.read_bytes() == b"the last good file"
    assert "--resume continues" in capsys.readouterr().err


def test_finetune_keeps_two_takes_of_the_same_name_apart(tmp_path: Path) -> None:
    """`walk.bvh` and `walk.c3d` are two recordings named `user/walk`: both are trained on."""
    from stpotr.data.motion import Recording
    from stpotr.train import finetune

    rng = np.random.default_rng(4)
    recs = [Recording("user/walk", 30.0, synthetic_walk(rng, 5.0), "x", "y", False) for _ in range(2)]
    finetune._write(recs, tmp_path / "train")
    assert len(stpotr.data.read_folder(tmp_path / "train")) == 2


def test_eval_says_how_sure_where_the_weights_carry_a_spread(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = Recording(
        "synthetic/walk", 30.0, synthetic_walk(np.random.default_rng(5), 8.0), "none", "test", True
    )
    monkeypatch.setattr(stpotr.data, "load_recording", lambda name: rec)
    monkeypatch.setattr(cli, "_check_names", lambda names: None)
    monkeypatch.setattr(cli, "_check_data", lambda names: None)
    out = tmp_path / "eval.json"
    assert cli.main(["eval", "--recording", "synthetic/walk", "--json", str(out)]) == 0  # the bundled default
    printed = capsys.readouterr().out
    assert "How sure, stpotr: the hip inside its 90% ellipse" in printed
    spread = json.loads(out.read_text())["synthetic/walk"]["all"]["_spread"]
    assert set(spread) == {"stpotr", "constant velocity"}
    assert all(0.0 <= c["hip_in_90"] <= 1.0 and math.isfinite(c["hip_nll"]) for c in spread.values())
