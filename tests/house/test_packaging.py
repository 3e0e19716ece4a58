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
    found, without_init = set(), []
    for folder, package in folders.items():
        for directory in {p.parent for p in (REPO / folder).rglob("*.py") if "__pycache__" not in p.parts}:
            found.add(".".join([package, *directory.relative_to(REPO / folder).parts]))
            if not (directory / "__init__.py").is_file():
                without_init.append(str(directory.relative_to(REPO)))
    assert found == set(conf["packages"])                # a folder of modules not listed would not be shipped
    assert without_init == []


def test_every_code_folder_of_the_checkout_is_mapped():
    """A top-level folder holding modules is one of the package's (tests/ apart)."""
    mapped = set(_setuptools()["package-dir"].values())
    code = {p.relative_to(REPO).parts[0] for p in REPO.glob("*/**/*.py")
            if p.relative_to(REPO).parts[0] not in {"tests", "build", ".git"} and "__pycache__" not in p.parts}
    assert code <= mapped, code - mapped


def test_the_command_and_the_tools_live_in_the_package():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert project["scripts"] == {"scoutworker": "scoutworker.cli:main"}
    assert {p.split(".")[0] for p in _setuptools()["packages"]} == {"scoutworker"}
