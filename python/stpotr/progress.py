"""Progress on stderr that a terminal and a log file can both take.

On a terminal: tqdm sized to the terminal's current width (``dynamic_ncols``), so a narrow window
never wraps the bar onto a new line at every redraw; without tqdm, a one-line bar cut to the
width. Elsewhere (a pipe, a log file, CI): no carriage returns, only a plain line now and then and
one at the end.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Iterator, Sequence
from typing import IO, Any, Protocol, TypeVar

T = TypeVar("T")

LINE_EVERY_S = 30.0  # without a terminal: a line at most this often
DESC_SHARE = 0.5  # the description takes at most this share of the width, the counts the rest


class Bar(Protocol):
    def update(self, n: int = 1) -> Any: ...
    def set_postfix(self, **values: Any) -> Any: ...
    def close(self) -> Any: ...


def is_terminal(file: IO[str]) -> bool:
    try:
        return file.isatty()
    except (AttributeError, ValueError):  # no isatty, or closed
        return False


def width(file: IO[str]) -> int:
    """The width of the terminal ``file`` writes to, now ($COLUMNS or 80 when it cannot tell)."""
    try:
        return os.get_terminal_size(file.fileno()).columns
    except (AttributeError, OSError, ValueError):  # not a file descriptor, or not a terminal
        return shutil.get_terminal_size((80, 24)).columns


def fit(desc: str, columns: int) -> str:
    """``desc`` cut to its share of ``columns``, so the counts after it stay visible."""
    room = max(10, int(columns * DESC_SHARE))
    return desc if len(desc) <= room else desc[: room - 1] + "~"


def _postfix(values: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in values.items())


class Lines:
    """Plain lines, one at most every ``every_s`` seconds and one at the end: for logs."""

    def __init__(
        self,
        total: int,
        desc: str = "",
        initial: int = 0,
        unit: str = "it",
        file: IO[str] | None = None,
        every_s: float = LINE_EVERY_S,
    ) -> None:
        self.total, self.n, self.desc, self.unit = total, initial, desc, unit
        self.file = sys.stderr if file is None else file
        self.every_s = every_s
        self.start = self.last = time.monotonic()
        self.values: dict[str, Any] = {}
        self.closed = False

    def _line(self) -> None:
        pct = f" ({100 * self.n / self.total:.0f}%)" if self.total else ""
        extra = f", {_postfix(self.values)}" if self.values else ""
        elapsed = time.monotonic() - self.start
        print(
            f"{self.desc}: {self.n}/{self.total} {self.unit}{pct}, {elapsed:.0f} s{extra}",
            file=self.file,
            flush=True,
        )

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.monotonic()
        if now - self.last >= self.every_s:
            self.last = now
            self._line()

    def set_postfix(self, **values: Any) -> None:
        self.values = values

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._line()


class Silent:
    """No output at all (``disable=True``)."""

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, **values: Any) -> None:
        pass

    def close(self) -> None:
        pass


class Drawn:
    """A one-line bar redrawn in place, cut to the terminal's width: a terminal without tqdm."""

    def __init__(
        self, total: int, desc: str = "", initial: int = 0, unit: str = "it", file: IO[str] | None = None
    ) -> None:
        self.total, self.n, self.desc, self.unit = total, initial, desc, unit
        self.file = sys.stderr if file is None else file
        self.values: dict[str, Any] = {}
        self.shown = 0
        self._draw()

    def _draw(self, end: str = "") -> None:
        columns = width(self.file) - 1  # the last column would wrap on some terminals
        done = int(20 * self.n / max(self.total, 1))
        extra = f" {_postfix(self.values)}" if self.values else ""
        line = f"{fit(self.desc, columns)} [{'#' * done}{'.' * (20 - done)}] {self.n}/{self.total}{extra}"
        line = line[:columns]
        print("\r" + line.ljust(self.shown), end=end, file=self.file, flush=True)
        self.shown = len(line)

    def update(self, n: int = 1) -> None:
        self.n += n
        self._draw()

    def set_postfix(self, **values: Any) -> None:
        self.values = values
        self._draw()

    def close(self) -> None:
        self._draw(end="\n")


def bar(
    total: int,
    desc: str = "",
    initial: int = 0,
    unit: str = "it",
    file: IO[str] | None = None,
    leave: bool = True,
    disable: bool = False,
) -> Bar:
    """A progress bar with tqdm's ``update`` / ``set_postfix`` / ``close``: see the module's doc."""
    out = sys.stderr if file is None else file
    if disable:
        return Silent()
    if not is_terminal(out):
        return Lines(total, desc, initial, unit, out)
    try:
        from tqdm import tqdm  # type: ignore[import-untyped]
    except ImportError:
        return Drawn(total, fit(desc, width(out)), initial, unit, out)
    return tqdm(  # type: ignore[no-any-return]
        total=total,
        initial=initial,
        desc=fit(desc, width(out)),
        unit=unit,
        file=out,
        leave=leave,
        dynamic_ncols=True,
    )


def progress(items: Sequence[T], desc: str = "", file: IO[str] | None = None) -> Iterator[T]:
    """``items``, one at a time, with a progress bar (``bar``) over them."""
    b = bar(len(items), desc, file=file, leave=False)
    try:
        for item in items:
            yield item
            b.update(1)
    finally:
        b.close()
