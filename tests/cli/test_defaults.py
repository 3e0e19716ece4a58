"""CLI conventions (issue 11, item 5): services started one by one with no Zenoh flags find each other through the
local router; an unreachable router and missing services are one line each with their own exit status."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from scoutworker.mission import run_mission
from scoutworker.protocol.session import ROUTER_ENV, free_tcp_endpoint
from scoutworker.services.exit_codes import EXIT_SERVICES_MISSING, EXIT_UNREACHABLE
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # routers and services in subprocesses

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "sim" / "scenarios" / "single_passage.yaml"
CLI = [sys.executable, "-m", "scoutworker"]


def _env(endpoint: str) -> dict:
    return dict(os.environ, PYTHONUNBUFFERED="1", **{ROUTER_ENV: endpoint})


def test_services_started_one_by_one_without_flags_run_a_mission(tmp_path):
    """As in separate terminals: `scoutworker run router`, then each service, then `scoutworker mission start`,
    none with a Zenoh flag (the local router's endpoint comes from $SCOUTWORKER_ROUTER, a free port here)."""
    env = _env(free_tcp_endpoint())
    procs = [subprocess.Popen([*CLI, "run", "router"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True)]
    try:
        import time
        time.sleep(1.0)
        procs += [subprocess.Popen([*CLI, "run", name], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True) for name in ("bridge", "mapper", "planner", "validator")]
        out = tmp_path / "out.json"
        start = subprocess.run([*CLI, "mission", "start", str(SCENARIO), "--quiet", "--result", str(out),
                                "--wait", "30", "--timeout", "60"], env=env, capture_output=True, text=True,
                               timeout=120)
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        logs = [p.communicate(timeout=20)[0] for p in procs]
    assert start.returncode == 0, start.stderr + "\n".join(log[-1500:] for log in logs)
    got, ref = json.loads(out.read_text()), run_mission(load_scenario(SCENARIO), seed=0).result
    for field in ("status", "scout_distance_m", "iterations", "route"):
        assert got[field] == ref[field], field
    assert "mapper connecting: client of tcp/127.0.0.1:" in logs[2]          # it says where it connects


def test_no_router_is_one_line_and_exit_4_for_services_and_clients():
    env = _env(free_tcp_endpoint())                                          # nothing listens there
    commands = (["run", "mapper"], ["run", "foxglove"], ["mission", "start", str(SCENARIO), "--quiet"],
                ["echo", "--count", "1"], ["record", "-o", "/nonexistent/x.mcap"])
    procs = [subprocess.Popen([*CLI, *argv], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for argv in commands]                                            # all at once: each waits for Zenoh
    for argv, proc in zip(commands, procs):
        _, stderr = proc.communicate(timeout=60)
        assert proc.returncode == EXIT_UNREACHABLE, (argv, stderr)
        errors = [line for line in stderr.splitlines() if "cannot reach the Zenoh router" in line]
        assert len(errors) == 1 and "Traceback" not in stderr and "is a router running?" in errors[0], argv


def test_missing_services_are_one_line_and_exit_5():
    env = _env(free_tcp_endpoint())
    router = subprocess.Popen([*CLI, "run", "router"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        import time
        time.sleep(1.0)
        proc = subprocess.run([*CLI, "mission", "start", str(SCENARIO), "--quiet", "--wait", "1"], env=env,
                              capture_output=True, text=True, timeout=60)
    finally:
        router.send_signal(signal.SIGINT)
        router.wait(timeout=20)
    assert proc.returncode == EXIT_SERVICES_MISSING, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "services not alive after 1 s: bridge, mapper, planner, validator" in lines[0]


def test_version_and_method_choices(capsys):
    from scoutworker.cli import main
    for argv in (["--version"], ["mission", "--method", "nope"]):
        try:
            main(argv)
        except SystemExit as exc:
            assert exc.code in (0, 2)
    out = capsys.readouterr()
    assert out.out.startswith("scoutworker ") and "invalid choice: 'nope'" in out.err and "worker-as-scout" in out.err


@pytest.mark.parametrize("blocked, argv, needs", [
    ("matplotlib", ["mission", "--quiet", "--figure", "{tmp}/out.png"],
     "needs matplotlib: pip install 'scoutworker[plot]'"),
    ("deap", ["mission", "--quiet", "--method", "nsga2"], "needs deap: pip install 'scoutworker[bench]'"),
    ("foxglove", ["export", "--foxglove", "{tmp}/in.mcap", "{tmp}/out.mcap"],
     "needs foxglove: pip install 'scoutworker[foxglove]'"),
])
def test_a_command_that_needs_an_extra_left_out_says_which_in_one_line(blocked, argv, needs, tmp_path, monkeypatch,
                                                                       capsys):
    """A robot installs the services without the plot and bench extras; what needs them says so and exits 2."""
    import sys

    from scoutworker.cli import main
    for name in [m for m in sys.modules
                 if m == blocked or m.startswith(blocked + ".") or m == "scoutworker.figures.mission"]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, blocked, None)                   # import blocked: as if not installed
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == f"scoutworker: {argv[0]} {needs}"
