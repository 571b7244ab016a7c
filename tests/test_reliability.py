"""What a long-running control loop can do to the library: each reproducer of the reliability
issue raises a clear exception or works correctly. Cases that would hang or kill the process on
a regression run in a subprocess with a timeout."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest
from safetensors.numpy import load_file, save_file

import stpotr
from stpotr import _core, follow
from stpotr.train import export
from training.reference import random_history

BUNDLED = stpotr.Predictor.load().path
N = stpotr.Predictor.load().history_frames  # the frames the bundled default reads


def run_python(code: str, timeout: float = 120.0, **kwargs: object) -> subprocess.CompletedProcess[str]:
    """`code` in a fresh interpreter; a hang is a failure after `timeout` seconds."""
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        **kwargs,  # type: ignore[arg-type]
    )


def test_a_forked_child_predicts_with_threads() -> None:
    result = run_python(
        """
        import multiprocessing as mp
        import numpy as np
        import stpotr
        p = stpotr.Predictor.load(threads=2)
        x = np.zeros((8, p.history_frames, 17, 3))
        parent = p.predict(x).joints
        def child(q):
            q.put(p.predict(x).joints.tobytes())
        q = mp.get_context("fork").Queue()
        proc = mp.get_context("fork").Process(target=child, args=(q,))
        proc.start()
        got = q.get(timeout=60)
        proc.join(60)
        assert proc.exitcode == 0, proc.exitcode
        assert got == parent.tobytes()  # the child's new pool gives the same bits
        print("ok")
        """,
    )
    assert result.returncode == 0 and "ok" in result.stdout, result.stderr


def test_only_regular_files_load(tmp_path: Path) -> None:
    fifo = tmp_path / "weights.fifo"
    os.mkfifo(fifo)
    result = run_python(
        f"""
        import stpotr
        try:
            stpotr.Predictor.load({str(fifo)!r})
        except OSError as e:
            print("refused:", e)
        """,
        timeout=60,
    )
    assert result.returncode == 0 and "a FIFO, not a regular file" in result.stdout, result.stderr
    with pytest.raises(IsADirectoryError, match="a directory"):
        stpotr.Predictor.load(tmp_path)
    with pytest.raises(FileNotFoundError):
        stpotr.Predictor.load("")


def os_threads() -> int:
    return len(os.listdir("/proc/self/task"))


def test_threads_do_not_pile_up() -> None:
    result = run_python(
        """
        import os
        import numpy as np
        import stpotr
        p = stpotr.Predictor.load(threads=64)
        before = len(os.listdir("/proc/self/task"))
        for b in range(1, 65):
            p.predict(np.zeros((b, p.history_frames, 17, 3)))
        for t in (2, 3, 5, 8, 13):
            stpotr.Predictor.load(threads=t).predict(np.zeros((16, p.history_frames, 17, 3)))
        print(len(os.listdir("/proc/self/task")) - before)
        """
    )
    assert result.returncode == 0, result.stderr
    assert int(result.stdout.strip()) <= 64 + 2  # one pool of the largest size (and no leftovers)


def test_rewriting_the_file_while_loading_never_crashes(tmp_path: Path) -> None:
    """Files up to READ_BYTES are read whole: a writer truncating and rewriting the file can make
    a load fail (WeightsError) but never fault the process (SIGBUS)."""
    path = tmp_path / "m.safetensors"
    path.write_bytes(BUNDLED.read_bytes())
    result = run_python(
        f"""
        import threading, stpotr
        path, data = {str(path)!r}, open({str(path)!r}, "rb").read()
        stop = False
        def writer():
            while not stop:
                with open(path, "r+b") as f:
                    f.truncate(len(data) // 3)
                    f.seek(0)
                    f.write(data)
        t = threading.Thread(target=writer)
        t.start()
        ok = bad = 0
        for _ in range(200):
            try:
                stpotr.Predictor.load(path)
                ok += 1
            except (stpotr.WeightsError, OSError):
                bad += 1
        stop = True
        t.join()
        print(ok, bad)
        """
    )
    assert result.returncode == 0, (result.returncode, result.stderr)
    ok, bad = map(int, result.stdout.split())
    assert ok + bad == 200


def test_any_memory_layout_and_byte_order_gives_the_same_bits() -> None:
    model = _core.Model.load(str(BUNDLED))
    x = random_history(4, 5, N)
    expected = model.predict(np.ascontiguousarray(x))
    for variant in (np.asfortranarray(x), x[::-1][::-1], np.swapaxes(np.swapaxes(x, 1, 2).copy(), 1, 2)):
        assert model.predict(variant).tobytes() == expected.tobytes()
    p = stpotr.Predictor.load()
    assert p.predict(x.astype(">f8")).joints.tobytes() == expected.tobytes()
    assert p.predict(x.astype(">f4")).joints.tobytes() == p.predict(x.astype("<f4")).joints.tobytes()
    frames = x[0]
    assert _core.heading(np.asfortranarray(frames)) == _core.heading(frames.copy())


def test_an_input_changed_by_another_thread_is_never_half_read() -> None:
    p = stpotr.Predictor.load(threads=2)
    x = random_history(64, 2, N)
    stop = threading.Event()

    def vandal() -> None:
        while not stop.is_set():
            x[7, 2, 3, 1] = np.nan
            x[7, 2, 3, 1] = 1.0

    t = threading.Thread(target=vandal)
    t.start()
    try:
        for _ in range(50):
            try:
                out = p.predict(x).joints
            except ValueError as e:  # it saw the NaN in its own copy: a clear error
                assert "batch 7, frame 2, joint 3" in str(e)
                continue
            assert np.isfinite(out).all()
    finally:
        stop.set()
        t.join()


def corrupt(tmp_path: Path, tensor: str | None = None, value: float = 0.0, stats: dict | None = None) -> Path:
    tensors = load_file(str(BUNDLED))
    from safetensors import safe_open

    with safe_open(str(BUNDLED), framework="np") as f:
        meta = dict(f.metadata())
    if tensor is not None:
        tensors[tensor] = tensors[tensor].copy()
        tensors[tensor].flat[3] = value
    if stats:
        s = json.loads(meta["stats"])
        for k, (i, v) in stats.items():
            s[k][i] = v
        meta["stats"] = json.dumps(s)
    out = tmp_path / "bad.safetensors"
    save_file(tensors, str(out), metadata=meta)
    return export.seal(out)  # refused for the corruption, not the digest


@pytest.mark.parametrize(
    ("tensor", "value", "stats", "message"),
    [
        ("pose.embed.inp.bn.running_var", -0.5, None, "pose.embed.inp.bn.running_var"),
        ("traj.head.weight", 3e38, None, "traj.head.weight"),
        (None, 0.0, {"traj_std": (1, 1e-300)}, "traj_std[1]"),
        (None, 0.0, {"pose_mean": (0, 1e300)}, "pose_mean[0]"),
    ],
)
def test_corrupt_weights_are_refused_at_load(
    tmp_path: Path, tensor: str | None, value: float, stats: dict | None, message: str
) -> None:
    with pytest.raises(stpotr.WeightsError, match=message.replace("[", r"\[").replace("]", r"\]")):
        stpotr.Predictor.load(corrupt(tmp_path, tensor, value, stats))


def test_configs_are_bounded(tmp_path: Path) -> None:
    from safetensors import safe_open

    with safe_open(str(BUNDLED), framework="np") as f:
        meta = dict(f.metadata())
    cfg = json.loads(meta["config"])
    cfg["n_in"] = cfg["n_out"] = 4096
    meta["config"] = json.dumps(cfg)
    out = tmp_path / "huge.safetensors"
    save_file(load_file(str(BUNDLED)), str(out), metadata=meta)
    export.seal(out)
    with pytest.raises(stpotr.WeightsError, match="n_in is 4096"):
        stpotr.Predictor.load(out)


def test_finite_inputs_never_give_silent_non_finite_outputs() -> None:
    x = random_history(2, 3, N)
    with pytest.raises(ValueError, match="beyond"):
        stpotr.predict(x * 1e37)
    joints = random_history(1, 4, N)[0]
    with pytest.raises(ValueError, match="dt"):
        follow.goal_pose(joints, dt=1e-320)
    jumping = joints.copy()
    jumping[-1, :, :2] += 1e308
    with pytest.raises(ValueError, match="beyond"):
        follow.goal_pose(jumping)
    with pytest.raises(ValueError, match="v_max"):
        follow.Controller(limits=follow.RobotLimits(v_max=1e308))
    with pytest.raises(ValueError, match="command v"):
        _core.diff_drive_step((0.0, 0.0, 0.0), (1e308, 0.0), 1e308)
    with pytest.raises(ValueError, match="dt"):
        _core.diff_drive_step((0.0, 0.0, 0.0), (1.0, 0.0), 1e308)


def test_smaller_faults() -> None:
    with pytest.raises(ValueError, match="threads"):
        stpotr.Predictor.load(threads=2**64)
    with pytest.raises(ValueError, match="threads"):
        _core.Model.load(str(BUNDLED), threads=2**64)
    joints = random_history(1, 4, N)[0]
    with pytest.raises(ValueError, match="real numeric"):
        follow.heading(joints.astype(np.complex128))
    predicted = stpotr.predict(joints).joints.copy()
    predicted[3, 12, 0] = np.nan  # an elbow, not a hip
    with pytest.raises(ValueError, match="frame 3, joint 12"):
        follow.Controller().control(follow.RobotState(0.0, 0.0, 0.0), predicted)


def test_a_huge_batch_is_interruptible() -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            # Ctrl-C's Python handler, even where the runner inherited SIGINT ignored (a
            # background job), which a child Python would otherwise keep.
            "import signal; signal.signal(signal.SIGINT, signal.default_int_handler)\n"
            "import numpy as np, stpotr, sys\n"
            # Centimetres of jitter: a history a person could make (hips metres apart from frame to
            # frame would be refused as faster than any person before the interrupt arrives).
            f"x = np.random.default_rng(0).normal(scale=0.01, size=(100000, {N}, 17, 3))\n"
            "print('go', flush=True)\n"
            "try:\n    stpotr.predict(x)\nexcept KeyboardInterrupt:\n    print('interrupted')\n",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "go"
    import time

    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)  # well before the 30+ s the whole batch takes
    assert "interrupted" in out, err
