"""The distribution installs one top-level package, ``scoutworker``, and every package of the checkout is in it."""

from __future__ import annotations

import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _setuptools() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_of_the_checkout_is_installed_under_scoutworker():
    conf = _setuptools()
    mapping = conf["package-dir"]
    assert all(name == "scoutworker" or name.startswith("scoutworker.") for name in mapping)
    folders = {folder: package for package, folder in mapping.items()}
    found = set()
    for folder, package in folders.items():
        for init in (REPO / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(REPO / folder).parts
            found.add(".".join([package, *rel]))
    assert found == set(conf["packages"])


def test_the_command_and_the_tools_live_in_the_package():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert project["scripts"] == {"scoutworker": "scoutworker.cli:main"}
    assert {p.split(".")[0] for p in _setuptools()["packages"]} == {"scoutworker"}
