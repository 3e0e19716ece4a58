"""The wheel, installed into a fresh virtual environment and run outside the checkout: one top-level package of
ours, and the shipped scenarios and manifests by name."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(the venv's scoutworker command, a folder outside the checkout, the wheel). The venv sees this
    interpreter's packages for the dependencies (``--system-site-packages``) and holds the wheel itself."""
    root = tmp_path_factory.mktemp("wheel")
    # built from a copy: a build in the checkout would leave build/lib behind, whose stale modules a later build
    # packs too
    source = root / "source"
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(".git", "build", "*.egg-info", "__pycache__",
                                                                 ".pytest_cache", ".hypothesis", "docs", "out*"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--disable-pip-version-check",
                    "-w", str(root / "dist"), str(source)], check=True, capture_output=True, cwd=root, timeout=300)
    wheel = next((root / "dist").glob("scoutworker-*.whl"))
    venv.EnvBuilder(system_site_packages=True, with_pip=False).create(root / "venv")
    python = root / "venv" / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet", "--no-deps",
                    "--disable-pip-version-check", str(wheel)], check=True, capture_output=True, timeout=300)
    away = root / "elsewhere"
    away.mkdir()
    return root / "venv" / "bin" / "scoutworker", python, away, wheel


def test_the_wheel_holds_one_top_level_package(installed):
    *_, wheel = installed
    with zipfile.ZipFile(wheel) as whl:
        tops = {name.split("/")[0] for name in whl.namelist() if not name.split("/")[0].endswith(".dist-info")}
        assert tops == {"scoutworker"}
        assert "scoutworker/deploy/local.yaml" in whl.namelist()
        assert "scoutworker/sim/scenarios/indoor.yaml" in whl.namelist()


def test_the_installed_package_is_the_wheel_not_the_checkout(installed):
    _, python, away, _ = installed
    where = subprocess.run([str(python), "-c", "import scoutworker.recon.planner as m; print(m.__file__)"],
                           capture_output=True, text=True, cwd=away, check=True).stdout.strip()
    assert Path(where).is_relative_to(python.parent.parent) and not Path(where).is_relative_to(REPO)


def test_a_shipped_scenario_and_manifest_run_by_name_outside_the_checkout(installed):
    command, _, away, _ = installed
    mission = subprocess.run([str(command), "mission", "indoor", "--quiet", "--result", "indoor.json"],
                             capture_output=True, text=True, cwd=away, timeout=300)
    assert mission.returncode == 0, mission.stderr
    assert json.loads((away / "indoor.json").read_text())["status"] == "validated"
    launch = subprocess.run([str(command), "launch", "local", "--scenario", "single_passage", "--result", "sp.json"],
                            capture_output=True, text=True, cwd=away, timeout=300)
    assert launch.returncode == 0, launch.stderr[-3000:]
    assert json.loads((away / "sp.json").read_text())["status"] == "validated"
