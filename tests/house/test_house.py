"""The house rules that tools check: the linter's (ruff), the type checker's on the core and the protocol (mypy;
both configured in pyproject.toml) and every doctest of the packages, run with the tests so that the README's test
command checks them too."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
#: The packages the folders install as (each walked on its own folder: the mapped ones are not under the first).
PACKAGES = tuple(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"])


def test_ruff_finds_nothing():
    done = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", str(REPO)], capture_output=True,
                          text=True, cwd=REPO)
    assert done.returncode == 0, done.stdout + done.stderr


def _installed_view(root: Path) -> Path:
    """The package as installed (pyproject.toml's package-dir), as symbolic links under ``root``: the type checker
    reads files, not the import hook of an editable install."""
    package = root / "scoutworker"
    package.mkdir()
    mapping = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    for name, folder in mapping.items():
        if name == "scoutworker":
            for entry in (REPO / folder).iterdir():
                (package / entry.name).symlink_to(entry)
        else:
            (package / name.split(".", 1)[1]).symlink_to(REPO / folder)
    return package


@pytest.mark.slow                                                   # a type-checker run of about 5 s
def test_mypy_finds_nothing_in_the_core_and_the_protocol(tmp_path):
    files = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["mypy"]["files"]
    view = _installed_view(tmp_path)
    done = subprocess.run([sys.executable, "-m", "mypy", "--no-incremental", "--config-file",
                           str(REPO / "pyproject.toml"), *(str(view / f) for f in files)],
                          capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr


def _modules():
    for package in PACKAGES:
        yield package
        for info in pkgutil.walk_packages(importlib.import_module(package).__path__, prefix=f"{package}."):
            if not info.name.endswith("__main__"):                      # running it would start the service
                yield info.name


@pytest.mark.parametrize("name", sorted(_modules()))
def test_the_doctests_of_every_module_pass(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0, name


def test_there_are_doctests_to_run():
    assert sum(doctest.testmod(importlib.import_module(n)).attempted for n in _modules()) >= 5
