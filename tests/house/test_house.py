"""The house rules that tools check: the linter's (ruff), the type checker's on the core and the protocol (mypy;
both configured in pyproject.toml) and every doctest of the packages, run with the tests so that the README's test
command checks them too."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("recon", "protocol", "sim", "services", "deploy")


def test_ruff_finds_nothing():
    done = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", str(REPO)], capture_output=True,
                          text=True, cwd=REPO)
    assert done.returncode == 0, done.stdout + done.stderr


def test_mypy_finds_nothing_in_the_core_and_the_protocol():
    done = subprocess.run([sys.executable, "-m", "mypy", "--no-incremental"], capture_output=True, text=True,
                          cwd=REPO)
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
