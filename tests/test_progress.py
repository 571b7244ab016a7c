"""Progress bars: within a narrow terminal's width, and plain lines (no carriage returns) in a log."""

from __future__ import annotations

import fcntl
import io
import os
import pty
import re
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest

from stpotr import demo, progress

ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")
# The simulation's own long description (`stpotr demo`'s first study): about 100 characters.
LONG = "follow: follow-ahead, 1.6 m ahead of the predicted human, pose-estimator noise"


def run_on_terminal(code: str, columns: int) -> str:
    """Run ``code`` with stderr on a pseudo-terminal ``columns`` wide; what it drew there."""
    main, other = pty.openpty()
    fcntl.ioctl(other, termios.TIOCSWINSZ, struct.pack("HHHH", 24, columns, 0, 0))
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    proc = subprocess.Popen([sys.executable, "-c", code], stderr=other, stdout=subprocess.DEVNULL, env=env)
    os.close(other)
    chunks = []
    while True:
        try:
            data = os.read(main, 4096)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(main)
    assert proc.wait(timeout=60) == 0
    return ANSI.sub("", b"".join(chunks).decode("utf-8", "replace"))


def segments(drawn: str) -> list[str]:
    """What each redraw shows: the text between carriage returns and newlines, less the spaces
    that blank the rest of a longer line drawn before."""
    return [seg.rstrip() for seg in re.split(r"[\r\n]", drawn) if seg.strip()]


@pytest.mark.parametrize("tqdm_present", [True, False])
def test_the_bar_fits_a_100_column_terminal(tqdm_present: bool) -> None:
    """Every redraw fits in 100 columns (a wider one wraps, and each `\\r` then leaves a line)."""
    hide = "" if tqdm_present else "import sys; sys.modules['tqdm'] = None\n"
    code = (
        f"{hide}import time\nfrom stpotr import demo\n"
        f"for _ in demo.progress(range(40), {LONG!r}):\n    time.sleep(0.02)\n"
    )
    redraws = segments(run_on_terminal(code, 100))
    assert len(redraws) >= 3, redraws  # it did redraw in place
    assert max(len(seg) for seg in redraws) <= 100, max(redraws, key=len)
    assert any(re.search(r"\d+/40", seg) for seg in redraws)  # the counts stay visible


def test_the_bar_follows_the_terminal_when_it_narrows() -> None:
    """tqdm's dynamic width: a terminal narrowed from 200 to 100 columns mid-run gets bars of at
    most 100 columns after (a width read once at the start would keep drawing 150)."""
    pytest.importorskip("tqdm")
    code = (
        "import fcntl, struct, sys, termios, time\nfrom stpotr import demo\n"
        f"for i, _ in enumerate(demo.progress(range(60), {LONG!r})):\n"
        "    if i == 30:\n"
        "        fcntl.ioctl(2, termios.TIOCSWINSZ, struct.pack('HHHH', 24, 100, 0, 0))\n"
        "        sys.stderr.write('\\nNARROWED\\n')\n"
        "    time.sleep(0.02)\n"
    )
    drawn = run_on_terminal(code, 200)
    before, after = drawn.split("NARROWED")
    wide, narrow = segments(before), segments(after)
    assert max(len(seg) for seg in wide) > 100  # it did use the width it had
    assert len(narrow) >= 2 and max(len(seg) for seg in narrow) <= 100, max(narrow, key=len)


def test_training_uses_the_same_bar_with_the_terminals_width() -> None:
    pytest.importorskip("tqdm")

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    bar = progress.bar(total=5, desc="train small", unit="step", file=Terminal())
    assert type(bar).__name__ == "tqdm" and bar.dynamic_ncols
    bar.close()
    source = (Path(__file__).parents[1] / "python" / "stpotr" / "train" / "train.py").read_text()
    assert "from tqdm import" not in source and "progress_bar(" in source


def test_without_a_terminal_it_writes_plain_occasional_lines() -> None:
    log = io.StringIO()
    for _ in demo.progress(list(range(500)), "follow"):
        pass
    # demo.progress draws on sys.stderr: call the same code with a log file.
    for _ in progress.progress(list(range(500)), "follow", file=log):
        pass
    text = log.getvalue()
    assert "\r" not in text
    assert text.splitlines() == [text.splitlines()[-1]] and text.startswith("follow: 500/500 it (100%), ")


def test_lines_come_at_most_every_interval() -> None:
    log = io.StringIO()
    bar = progress.Lines(total=3, desc="train", unit="step", file=log, every_s=0.05)
    bar.update()
    time.sleep(0.06)
    bar.set_postfix(loss="0.5")
    bar.update()
    bar.update()  # too soon after the last line: none
    bar.close()
    lines = log.getvalue().splitlines()
    assert len(lines) == 2 and "\r" not in log.getvalue()
    assert lines[0].startswith("train: 2/3 step (67%)") and lines[0].endswith("loss=0.5")
    assert lines[1].startswith("train: 3/3 step (100%)")
