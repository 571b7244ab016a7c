"""Result files written whole or not at all, and a run's files replaced together.

``write_file`` writes one file: a temporary file in the same folder, flushed and fsynced, then
``os.replace``d over the target, so a reader (or a crash, or a full disk) sees the old file or the
new one, never a truncated one.

``FileSet`` does that for the files of one run (``stpotr demo``'s ``follow.md``, ``follow.json``,
PNGs and ``.rrd``): each is first written to a temporary name beside its target; only when all
are written are they renamed onto their targets, in the order added with the JSON files last (the
JSON is what programs read). The previous files are kept under temporary names until every rename
has succeeded: a failed rename puts them all back, and Ctrl-C is held off for the few renames, so
an interrupted run leaves the previous complete set or the new one, never a mix, plus no temporary
files. (A power cut in the middle of the renames is the one case this cannot cover.)
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import Any

TEMP_MARK = ".tmp"  # in every temporary name: `.NAME.XXXXXXXX.tmp.SUFFIX`


def _replace(src: Path, dst: Path) -> None:
    os.replace(src, dst)


def _fsync_dir(folder: Path) -> None:
    """Make the renames in ``folder`` durable (where the system allows opening a folder)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _new_file_mode() -> int:
    """The mode `open` would give a new file (mkstemp's own is 0600, private to the user)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def temp_path(target: Path) -> Path:
    """A new, empty temporary file beside ``target``; its name keeps the suffix (for matplotlib).
    A target that exists and is not a regular file (a device such as /dev/null, a folder, a
    pipe) is an OSError: renaming over it would replace it."""
    if target.exists() and not target.is_file():
        raise OSError(f"{target} exists and is not a regular file: nothing was written")
    fd, name = tempfile.mkstemp(
        prefix=f".{target.stem}.", suffix=f"{TEMP_MARK}{target.suffix}", dir=target.parent
    )
    os.close(fd)
    try:
        os.chmod(name, _new_file_mode())
    except OSError:  # a file system without modes: whatever it gives
        pass
    return Path(name)


def _fsync_file(path: Path) -> None:
    with open(path, "rb+") as fh:
        fh.flush()
        os.fsync(fh.fileno())


def _write(path: Path, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def _bytes(data: str | bytes) -> bytes:
    return data.encode("utf-8") if isinstance(data, str) else data


def write_file(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically (see the module's doc)."""
    target = Path(path)
    tmp = temp_path(target)
    try:
        _write(tmp, _bytes(data))
        _replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(target.parent)
    return target


def check_writable(folder: str | Path) -> Path:
    """Make ``folder`` (and its parents) and write and delete a temporary file in it: an
    ``OSError`` naming the folder now, rather than after a long run."""
    path = Path(folder)
    existing = next((p for p in (path, *path.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise OSError(f"cannot write to {path}/: {existing} is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".stpotr-check-"):
            pass
    except OSError as err:
        raise OSError(f"cannot write to {path}/: {err.strerror or err}") from None
    return path


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Ctrl-C waits until the block is done (then raises as usual): only in the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        caught.append(signum)

    previous = signal.signal(signal.SIGINT, hold)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if caught and previous is not signal.SIG_IGN:
            if callable(previous):
                previous(signal.SIGINT, None)
            else:
                raise KeyboardInterrupt


class FileSet:
    """The files of one run, replaced together by ``commit`` (see the module's doc).

    ``add_text`` / ``add_bytes`` stage content; ``add_drawn`` stages a file that a function writes
    (a PNG, a rerun recording), given the temporary path to write to. ``discard`` (or leaving a
    ``with`` block by an exception) removes what is staged."""

    def __init__(self) -> None:
        self._staged: list[tuple[Path, Path]] = []  # (temporary, target)
        self._committed = False

    def targets(self) -> list[Path]:
        return [target for _, target in self._staged]

    def _stage(self, target: str | Path, fill: Callable[[Path], Any]) -> Path:
        target = Path(target)
        if target in self.targets():
            raise ValueError(f"{target} is already in this set")
        tmp = temp_path(target)
        self._staged.append((tmp, target))  # before filling: discard() removes it whatever happens
        fill(tmp)
        return target

    def add_bytes(self, target: str | Path, data: bytes) -> Path:
        return self._stage(target, lambda tmp: _write(tmp, data))

    def add_text(self, target: str | Path, text: str) -> Path:
        return self.add_bytes(target, _bytes(text))

    def add_drawn(self, target: str | Path, draw: Callable[[Path], Any]) -> Path:
        """``draw(temporary_path)`` writes the file; it is then fsynced."""

        def fill(tmp: Path) -> None:
            draw(tmp)
            _fsync_file(tmp)

        return self._stage(target, fill)

    def discard(self) -> None:
        for tmp, _ in self._staged:
            tmp.unlink(missing_ok=True)
        self._staged.clear()

    def commit(self) -> list[Path]:
        """Rename every staged file onto its target, the ``.json`` ones last; all or none."""
        order = sorted(self._staged, key=lambda st: st[1].suffix == ".json")  # stable: JSON last
        kept: list[tuple[Path, Path | None]] = []  # (target, its previous content's temporary name)
        with _sigint_held():
            previous: Path | None = None
            try:
                for tmp, target in order:
                    previous = None
                    if target.exists():
                        previous = temp_path(target)
                        _keep(target, previous)
                    kept.append((target, previous))
                    previous = None
                    _replace(tmp, target)
            except BaseException:
                if previous is not None:  # failed while keeping it: the target is untouched
                    previous.unlink(missing_ok=True)
                self._roll_back(kept)
                self.discard()
                raise
            for _, previous in kept:
                if previous is not None:
                    previous.unlink(missing_ok=True)
        for folder in dict.fromkeys(target.parent for _, target in order):
            _fsync_dir(folder)
        self._staged.clear()
        self._committed = True
        return [target for _, target in order]

    @staticmethod
    def _roll_back(kept: list[tuple[Path, Path | None]]) -> None:
        for target, previous in reversed(kept):
            if previous is None:
                target.unlink(missing_ok=True)  # new in this run: the previous set had none
            elif previous.exists():
                if target.exists() and os.path.samefile(previous, target):
                    previous.unlink()  # not replaced yet (rename between two links to one file is a no-op)
                else:
                    os.replace(previous, target)

    def __enter__(self) -> FileSet:
        return self

    def __exit__(self, kind: object, value: object, tb: object) -> None:
        if not self._committed:
            self.discard()


def _keep(target: Path, previous: Path) -> None:
    """The target's current content under ``previous`` too (a hard link; a copy where the file
    system has none), so the target stays in place until its replacement lands."""
    previous.unlink()
    try:
        os.link(target, previous)
    except OSError:
        shutil.copy2(target, previous)
