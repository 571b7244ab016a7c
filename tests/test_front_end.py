"""The front end under faults: memory the system refuses, repeated stamps, any input rate, camera
transforms that are not rigid, arguments of the wrong kind, kernel paths that do not exist. Each
is a regression test of a case that once failed (the abort, rate and environment cases in
subprocesses with timeouts), plus property tests over rates, jitter and repeated stamps."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import stpotr
from stpotr import follow, skeletons
from stpotr.ros import FollowCore

N = stpotr.Predictor.load().history_frames


def run_python(
    code: str, timeout: float = 120.0, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    """`code` in a fresh interpreter; a hang is a failure after `timeout` seconds."""
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def body(t: float) -> np.ndarray:
    """(17, 3): a rigid body walking at 1.2 m/s along +x, its hip joints on either side."""
    rng = np.random.default_rng(0)
    b = rng.normal(scale=0.2, size=(17, 3)) + [0.0, 0.0, 1.0]
    b[0], b[1], b[4] = [0.0, 0.0, 0.9], [0.0, -0.12, 0.9], [0.0, 0.12, 0.9]
    return b + [1.2 * t, 0.0, 0.0]


def test_memory_the_system_refuses_is_a_memory_error_not_an_abort() -> None:
    # Under an address-space limit 1 GiB above what the process uses, each call needs more
    # (a batch of 300k histories, 3M frames): each raises MemoryError and the process goes on.
    result = run_python(
        """
        import resource
        import numpy as np
        import stpotr
        from stpotr import follow
        p = stpotr.Predictor.load()
        p.predict(np.zeros((p.history_frames, 17, 3)))  # the worker pool and its memory exist
        with open("/proc/self/status") as f:
            vm = next(int(l.split()[1]) * 1024 for l in f if l.startswith("VmSize"))
        resource.setrlimit(resource.RLIMIT_AS, (vm + (1 << 30), vm + (1 << 30)))
        frames = np.broadcast_to(np.zeros((17, 3)), (3_000_000, 17, 3))  # no memory of its own
        def batch(dtype):
            n = p.history_frames
            return np.broadcast_to(np.zeros((n, 17, 3), dtype), (300_000, n, 17, 3))
        cases = {
            "predict": lambda: p.predict(batch(np.float64)),
            "predict float32": lambda: p.predict(batch(np.float32)),
            "goal_pose": lambda: follow.goal_pose(frames),
            "heading": lambda: follow.heading(frames),
            "control": lambda: follow.Controller().control((0, 0, 0), frames),
        }
        for name, call in cases.items():
            try:
                call()
                print(name, "returned")
            except MemoryError:
                print(name, "MemoryError")
        assert np.isfinite(p.predict(np.zeros((p.history_frames, 17, 3))).joints).all()
        print("alive")
        """,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    lines = result.stdout.split("\n")
    for name in ("predict", "predict float32", "goal_pose", "heading", "control"):
        assert f"{name} MemoryError" in lines, result.stdout
    assert "alive" in lines


def test_a_camera_that_sends_each_frame_twice_is_followed() -> None:
    # A 15 Hz camera whose driver publishes every frame twice at 30 Hz: the repeat is dropped and
    # counted, nothing restarts, and predictions come as soon as the history is there.
    core = FollowCore()
    outs = []
    for k in range(90):
        t = 100.0 + (k // 2) / 15.0
        outs.append(core.on_skeleton(t, body(t - 100.0)))
    assert core.duplicates == 45 and core.restarts == 0 and core.tracker.restarts == 0
    ready_at = next(k for k, o in enumerate(outs) if o is not None)
    assert ready_at == 2 * int(np.ceil((N - 1) * 0.1 * 15))  # the first frame 0.9 s after the first
    assert all(o is not None for o in outs[ready_at::2])
    # Time that really goes back restarts, and says so.
    assert core.on_skeleton(50.0, body(0.0)) is None and core.restarts == 1


@pytest.mark.parametrize("stamp", ["1.0", 2**1100, True, None, float("nan")])
def test_a_bad_stamp_is_a_value_error(stamp: object) -> None:
    with pytest.raises(ValueError, match="t |stamp|finite"):
        stpotr.Tracker().push(stamp, body(0.0))  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        FollowCore().on_skeleton(stamp, body(0.0))  # type: ignore[arg-type]


def test_every_input_rate_becomes_ready() -> None:
    # The ring once held 902 frames: ready at 1001 Hz, never at 1002 Hz and above, 46-78 % of the
    # time at 1 kHz with +-0.1 ms jitter.
    result = run_python(
        """
        import numpy as np
        import stpotr
        joints = np.zeros((17, 3)) + [0.0, 0.0, 1.0]
        for rate, jitter in [(1001, 0), (1002, 0), (1010, 0), (2000, 0), (10000, 0), (1000, 1e-4)]:
            tr = stpotr.Tracker()
            rng = np.random.default_rng(0)
            ready = total = 0
            for k in range(int(2.5 * rate)):
                t = 5.0 + k / rate + rng.uniform(-jitter, jitter)
                tr.push(t, joints + [t, 0.0, 0.0])
                if t - 5.0 >= tr.span + 2e-4:
                    total += 1
                    ready += tr.ready
            h = tr.history()
            assert abs(h[0, 0, 0] - (tr.last_time - tr.span)) < 1e-9, (rate, h[0, 0, 0])
            print(rate, jitter, ready, total)
        """,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    for line in result.stdout.split("\n")[:-1]:
        rate, jitter, ready, total = line.split()
        assert ready == total, line


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    log_rate=st.floats(0.0, 4.0),
    jitter=st.floats(0.0, 0.45),
    repeat=st.floats(0.0, 0.5),
    seed=st.integers(0, 2**32 - 1),
)
def test_follow_core_is_ready_at_any_rate(log_rate: float, jitter: float, repeat: float, seed: int) -> None:
    # Rates from 1 Hz to 10 kHz, jitter up to 45 % of the period, stamps sent twice: once the
    # stream spans the history every new frame gives a prediction, and a repeat is dropped.
    rate = 10.0**log_rate
    period = 1.0 / rate
    config = stpotr.TrackerConfig(max_gap=max(0.3, 2.0 * period))  # no pause is a gap
    core = FollowCore(tracker=config)
    rng = np.random.default_rng(seed)
    span, t0, after = core.tracker.span, None, 0
    for k in range(int(np.ceil((span + 4 * period) * rate)) + 1):
        t = 1000.0 + (k + jitter * rng.uniform(-1, 1)) * period
        t0 = t if t0 is None else t0
        out = core.on_skeleton(t, body(t - 1000.0))
        if rng.uniform() < repeat:
            before = core.duplicates
            assert core.on_skeleton(t, body(t - 1000.0)) is None and core.duplicates == before + 1
        if t - t0 >= span + 1e-9:
            assert out is not None, f"{rate:.1f} Hz: no prediction {t - t0:.4f} s in"
            after += 1
            if after == 3:  # each prediction costs a forward pass: three make the point
                break
    assert after >= 1 and core.restarts == 0 and core.tracker.restarts == 0


@pytest.mark.parametrize(
    "matrix, says",
    [
        (np.zeros((4, 4)), "bottom row"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "mirror"),
        (np.diag([1000.0, 1000.0, 1000.0, 1.0]), "orthonormal"),
        (np.vstack([np.eye(4)[:3], [0.0, 0.0, 0.0, 0.0]]), "bottom row"),
        (np.vstack([np.eye(4)[:3], [0.0, 0.0, 0.1, 1.0]]), "bottom row"),
        (np.array([[1.0, 0.1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), "orthonormal"),
        (np.eye(3), "4 x 4"),
        ([["a"] * 4] * 4, "4 x 4"),
    ],
)
def test_a_camera_transform_must_be_rigid(matrix: np.ndarray, says: str) -> None:
    with pytest.raises(ValueError, match=says):
        skeletons.Adapter("coco17", world_from_camera=matrix)


def test_a_rigid_transform_is_taken_and_up_is_not_given_with_it() -> None:
    c, s = np.cos(0.7), np.sin(0.7)
    m = np.array([[c, -s, 0, 1.0], [s, c, 0, 2.0], [0, 0, 1, 0.5], [0, 0, 0, 1]])
    m32 = m.astype(np.float32)  # a transform through float32 is still rigid
    for given_m in (m, m32):
        a = skeletons.Adapter("coco17", world_from_camera=given_m)
        out, _ = a(np.zeros((17, 3)))
        np.testing.assert_allclose(out[0], [1.0, 2.0, 0.5], atol=1e-6)
    with pytest.raises(ValueError, match="either up or world_from_camera"):
        skeletons.Adapter("coco17", up="-y", world_from_camera=m)
    with pytest.raises(ValueError, match="either up or world_from_camera"):
        skeletons.Adapter("coco17", up="+z", world_from_camera=m)


def test_adapters_compare_and_hash_by_value() -> None:
    a, b = skeletons.Adapter("coco17"), skeletons.Adapter("coco17")
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    m = np.eye(4)
    m[0, 3] = 1.0
    c = skeletons.Adapter("coco17", world_from_camera=m)
    d = skeletons.Adapter("coco17", world_from_camera=m.tolist())
    assert c == d and hash(c) == hash(d) and c != a
    assert skeletons.Adapter("coco17", up="-y") != skeletons.Adapter("coco17", up="+y")


def test_a_tracker_takes_a_path_or_a_predictor_and_nothing_else(tmp_path: Path) -> None:
    path = stpotr.Predictor.load().path
    assert stpotr.Tracker(path).predictor.history_frames == N
    assert stpotr.Tracker(Path(path)).predictor.history_frames == N
    with pytest.raises(FileNotFoundError):
        stpotr.Tracker(tmp_path / "missing.safetensors")
    with pytest.raises(TypeError, match="Predictor, a weights file's path or None"):
        stpotr.Tracker(3)  # type: ignore[arg-type]


def test_a_copied_tracker_goes_on_alone() -> None:
    tr = stpotr.Tracker()
    for k in range(N):
        tr.push(0.1 * k, body(0.1 * k))
    for other in (copy.copy(tr), copy.deepcopy(tr)):
        # A tracker still, with its model: it predicts as the original does.
        assert type(other) is stpotr.Tracker and other.predictor is tr.predictor
        assert len(other) == len(tr) and other.ready
        np.testing.assert_array_equal(other.history(), tr.history())
        np.testing.assert_array_equal(other.predict().joints, tr.predict().joints)
        other.push(5.0, body(5.0))  # a gap: the copy restarts, the original does not notice
        assert len(other) == 1 and other.restarts == 1
        assert len(tr) == N and tr.restarts == 0 and tr.ready


def test_a_filled_hip_is_counted_and_a_drive_step_takes_a_drives_period() -> None:
    confidence = np.ones(17)
    confidence[0] = 0.0  # the hip from the hip joints
    assert stpotr.Tracker().push(0.0, body(0.0), confidence).filled == 1
    for dt in (0.0, 1e-5, -0.1, float("nan")):
        with pytest.raises(ValueError, match="dt"):
            follow.diff_drive_step((0.0, 0.0, 0.0), (1.0, 0.0), dt)
        with pytest.raises(ValueError, match="dt"):
            follow.DiffDrive(dt=dt)


def kernels_run(name: str | None, code: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "STPOTR_KERNELS"}
    if name is not None:
        env["STPOTR_KERNELS"] = name
    return run_python(code, env=env)


@pytest.mark.parametrize("name", ["avx3", "AVX2", "fast", "avx2 "])
def test_an_unknown_kernel_path_is_refused(name: str) -> None:
    r = kernels_run(
        name,
        """
        import numpy as np
        import stpotr
        from stpotr import _core
        for call in (_core.kernels, stpotr.Predictor.load):
            try:
                call()
                print("accepted")
            except ValueError as e:
                print("refused:", e)
        """,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("refused: STPOTR_KERNELS=") == 2, r.stdout


def test_every_kernel_name_is_taken_and_the_portable_path_is_deterministic(tmp_path: Path) -> None:
    # The names kernels() prints are taken as well as the short ones. The portable path of an
    # x86-64 build multiplies and adds separately: its bits differ from the SIMD paths', so what
    # holds is that it repeats itself exactly and stays within 1e-4 m of them.
    from training.reference import random_history

    np.save(tmp_path / "h.npy", random_history(5, 9, N))
    code = f"""
        import numpy as np, stpotr
        from stpotr import _core
        h = np.load({str(tmp_path / "h.npy")!r})
        out = {str(tmp_path)!r} + "/" + _core.kernels() + ".npy"
        np.save(out, stpotr.Predictor.load().predict(h).joints)
        print(_core.kernels())
        """
    names = {}
    for name in ("portable", "avx2", "avx2+fma", "avx512", "avx512f", None):
        r = kernels_run(name, code)
        assert r.returncode == 0, r.stderr
        names[name] = r.stdout.strip()
    assert names["portable"] == "portable"
    assert names["avx2"] == names["avx2+fma"] and names["avx512"] == names["avx512f"]
    first = np.load(tmp_path / "portable.npy")
    kernels_run("portable", code)
    assert np.load(tmp_path / "portable.npy").tobytes() == first.tobytes()
    best = np.load(tmp_path / f"{names[None]}.npy")
    assert np.abs(best - first).max() < 1e-4
