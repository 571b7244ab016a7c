"""The `_core.pyi` stubs match the compiled extension, and the package type-checks."""

from __future__ import annotations

import subprocess
import sys


def test_stubtest() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "stpotr._core"], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_package_ships_py_typed() -> None:
    from importlib import resources

    assert (resources.files("stpotr") / "py.typed").is_file()
    assert (resources.files("stpotr") / "_core.pyi").is_file()


def test_package_type_checks() -> None:
    """The installed package, as users' type checkers see it (py.typed + _core.pyi), is mypy-clean."""
    result = subprocess.run([sys.executable, "-m", "mypy", "-p", "stpotr"], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
