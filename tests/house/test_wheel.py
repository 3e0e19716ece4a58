"""The wheel, installed into a fresh virtual environment and run outside the checkout: one top-level package of
ours, and the shipped scenarios and manifests by name."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tomllib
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


def _installed_names() -> set[str]:
    """Every module and shipped data file of the checkout, as the wheel must name it (pyproject's package-dir and
    package-data)."""
    conf = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    names = set()
    for package, folder in conf["package-dir"].items():
        root, prefix = REPO / folder, package.replace(".", "/")
        names |= {f"{prefix}/{p.relative_to(root)}" for p in root.rglob("*.py") if "__pycache__" not in p.parts}
        for pattern in conf["package-data"].get(package, []):
            names |= {f"{prefix}/{p.relative_to(root)}" for p in root.glob(pattern) if p.is_file()}
    return names


def test_the_wheel_holds_one_top_level_package_and_everything_of_the_checkout(installed):
    *_, wheel = installed
    with zipfile.ZipFile(wheel) as whl:
        listed = {n for n in whl.namelist() if not n.split("/")[0].endswith(".dist-info")}
    assert {name.split("/")[0] for name in listed} == {"scoutworker"}
    assert _installed_names() <= listed, sorted(_installed_names() - listed)[:10]
    assert {"scoutworker/deploy/local.yaml", "scoutworker/sim/scenarios/indoor.yaml"} <= listed


def test_the_installed_package_is_the_wheel_not_the_checkout(installed):
    _, python, away, _ = installed
    where = subprocess.run([str(python), "-c", "import scoutworker.recon.planner as m; print(m.__file__)"],
                           capture_output=True, text=True, cwd=away, check=True).stdout.strip()
    assert Path(where).is_relative_to(python.parent.parent) and not Path(where).is_relative_to(REPO)


#: A mission by name in the venv's interpreter, then the files of every module of ours it loaded: the venv sees the
#: dependencies of this interpreter, and with them the finder of an editable install, which would hand over any
#: module the wheel lacks from the checkout.
_MISSION_AND_MODULES = """
import json, sys
from scoutworker.cli import main
code = main(["mission", "double_passage", "--quiet", "--result", "mission.json"])
print(json.dumps([code, sorted(m.__file__ for n, m in sys.modules.items()
                               if n.split(".")[0] == "scoutworker" and getattr(m, "__file__", None))]))
"""


def test_a_shipped_scenario_and_manifest_run_by_name_outside_the_checkout(installed):
    command, python, away, _ = installed
    mission = subprocess.run([str(python), "-c", _MISSION_AND_MODULES], capture_output=True, text=True, cwd=away,
                             timeout=300)
    assert mission.returncode == 0, mission.stderr
    code, files = json.loads(mission.stdout.strip().splitlines()[-1])
    assert code == 0 and json.loads((away / "mission.json").read_text())["status"] == "validated"
    venv = python.parent.parent
    assert len(files) > 20 and all(Path(f).is_relative_to(venv) for f in files), \
        [f for f in files if not Path(f).is_relative_to(venv)][:5]
    launch = subprocess.run([str(command), "launch", "local", "--scenario", "single_passage", "--result", "sp.json"],
                            capture_output=True, text=True, cwd=away, timeout=300)
    assert launch.returncode == 0, launch.stderr[-3000:]
    assert json.loads((away / "sp.json").read_text())["status"] == "validated"
