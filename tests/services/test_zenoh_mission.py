"""A mission over Zenoh processes (scoutworker launch) gives the same result JSON as the in-process bus."""

import json
import os
import re
import subprocess
import sys
import time

import pytest

from scoutworker.mission import run_mission
from scoutworker.protocol.session import free_tcp_endpoint
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # whole missions over Zenoh

DEPLOY = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "deploy")


free_endpoint = free_tcp_endpoint


def test_launched_local_manifest_matches_the_in_process_mission(scenario_path, tmp_path):
    path = scenario_path("single_passage")
    t0 = time.perf_counter()
    expected = run_mission(load_scenario(path), method="ours", seed=0).result
    in_process_s = time.perf_counter() - t0

    result = tmp_path / "out.json"
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "scoutworker", "launch", os.path.join(DEPLOY, "local.yaml"),
         "--listen", free_endpoint(), "--scenario", str(path), "--seed", "0", "--method", "ours",
         "--result", str(result), "--quiet", "--timeout", "80"],
        capture_output=True, text=True, timeout=90, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    launch_s = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(result.read_text())
    mission_wall_s = got["timing_ms"]["total_wall"] / 1e3
    print(f"\nsingle_passage wall time: in-process {in_process_s:.2f} s, Zenoh mission {mission_wall_s:.2f} s "
          f"(whole launch incl. process start/stop {launch_s:.2f} s)")
    got.pop("timing_ms")
    expected.pop("timing_ms")
    assert got == expected
    assert got["status"] == "validated"
    assert proc.stdout.splitlines()[0].startswith("single_passage [ours, seed 0]: validated")
    for service in ("router", "bridge", "mapper", "planner", "validator"):
        assert f"[{service}] " in proc.stderr
    # a launch that runs its own mission names it uniquely (two launches on one router never mix)
    named = re.findall(r"^scoutworker: mission (single_passage-[0-9a-f]{8})$", proc.stderr, re.M)
    assert len(named) == 1
    for service in ("bridge", "mapper", "planner", "validator"):
        assert f"{service} ready on mission '{named[0]}'" in proc.stderr



def test_other_scenarios_over_zenoh_match_in_process(scenario_path, tmp_path):
    """Lock-step makes the Zenoh mission reproduce the in-process result, whatever the scenario, seed and scout
    start (launched on a router of its own; single_passage at two seeds and infeasible run over Zenoh at once in
    test_many_missions.py, double_passage across robot and base namespaces in tests/launch/test_netns.py)."""
    cases = [("multi_start", 3, 2)]
    procs = []
    for name, seed, start in cases:
        result = tmp_path / f"{name}.json"
        procs.append((result, subprocess.Popen(
            [sys.executable, "-m", "scoutworker", "launch", os.path.join(DEPLOY, "local.yaml"),
             "--listen", free_endpoint(), "--scenario", str(scenario_path(name)), "--seed", str(seed),
             "--start-index", str(start), "--method", "ours", "--result", str(result), "--quiet", "--timeout", "150"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))))
    for (name, seed, start), (result, proc) in zip(cases, procs):
        _, err = proc.communicate(timeout=170)
        assert proc.returncode == 0, (name, err[-3000:])
        expected = run_mission(load_scenario(scenario_path(name)), method="ours", seed=seed, start_index=start).result
        got = json.loads(result.read_text())
        got.pop("timing_ms")
        expected.pop("timing_ms")
        assert got == expected, name
