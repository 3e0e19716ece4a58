"""The bridge's streaming mode: scans at a fixed rate while the scout drives, every one mapped, the planner deciding
on the scan where the scout arrived (in one process on a virtual clock, and over Zenoh processes at 10 Hz)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from scoutworker.launch.manifest import ManifestError, load_manifest, with_parameters
from scoutworker.mission import run_mission
from scoutworker.protocol.messages import MapPatch, ScoutGoal, ScoutScan
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # whole missions


def _tapped(scenario, **kwargs):
    """A streaming in-process mission and every scan, patch and goal it sent, in order."""
    seen: list = []
    run = run_mission(scenario, seed=0, tap=lambda bus, spec: lambda key, msg: seen.append(msg), **kwargs)
    return run, seen


def test_a_streaming_mission_maps_every_scan_and_decides_where_the_scout_arrived(scenario_path, route_feasible):
    sc = load_scenario(scenario_path("single_passage"))
    run, seen = _tapped(sc, streaming=(10.0, 3.0))
    r = run.result
    assert r["status"] == "validated"
    fp = sc.worker_footprint
    assert route_feasible(r["route"], sc.world, fp.length_m, fp.width_m)
    scans = [m for m in seen if isinstance(m, ScoutScan)]
    patches = [m for m in seen if isinstance(m, MapPatch)]
    goals = [m for m in seen if isinstance(m, ScoutGoal)]
    # scans at 0.3 m intervals along the path, numbered without a gap, each one integrated by the mapper
    assert [s.frame for s in scans] == list(range(len(scans)))
    assert [p.frame for p in patches] == [s.frame for s in scans]
    assert run.nodes["mapper"].integrated == len(scans) and run.nodes["mapper"].missed == 0
    arrived = [s for s in scans if s.arrived]
    assert len(scans) > 5 * len(arrived)                       # the most of them on the way
    assert [s.seq for s in arrived] == list(range(len(arrived)))
    assert [g.seq for g in goals] == list(range(len(goals))) and len(goals) == len(arrived) - 1
    assert r["iterations"] == len(goals)
    # a goal k is sent only once the scan where the scout arrived at k is mapped, never on a scan on the way
    order = {id(m): i for i, m in enumerate(seen)}
    for g in goals:
        scan = arrived[g.seq]
        patch = next(p for p in patches if p.frame == scan.frame)
        assert order[id(scan)] < order[id(g)] and order[id(patch)] < order[id(g)]
    on_way = np.array([s.scout_distance_m for s in scans if not s.arrived])
    assert np.all(np.diff([s.scout_distance_m for s in scans]) <= 0.3 + 1e-9) and on_way.size
    # the scout's reported path is where it arrived; its distance the streamed one
    assert np.allclose(r["scout_path"], [s.pose[:2] for s in arrived])
    assert r["scout_distance_m"] == pytest.approx(arrived[-1].scout_distance_m)
    # on the virtual clock the run repeats
    again, _ = _tapped(sc, streaming=(10.0, 3.0))
    assert {k: v for k, v in again.result.items() if k != "timing_ms"} == \
        {k: v for k, v in r.items() if k != "timing_ms"}


def test_lock_step_scans_carry_no_streaming_fields(scenario_path):
    """The default bridge is the lock-step one of before: its scans and patches leave frame and arrived at the
    values that mean lock-step, so they are the payloads an earlier build of this version reads."""
    run, seen = _tapped(load_scenario(scenario_path("single_passage")))
    scans = [m for m in seen if isinstance(m, ScoutScan)]
    assert scans and all(s.frame == -1 and s.arrived for s in scans)
    assert all(m.frame == -1 for m in seen if isinstance(m, MapPatch))


def test_launch_parameters_are_set_from_the_command_line():
    m = with_parameters(load_manifest("local"), ["bridge.scan_mode=streaming", "bridge.scan_rate_hz=10",
                                                  "bridge.speed_m_s=1.5", "planner.log_level=DEBUG"])
    assert m.processes["bridge"].parameters == {"log_level": "INFO", "scan_mode": "streaming", "scan_rate_hz": 10,
                                                 "speed_m_s": 1.5}
    assert m.processes["bridge"].arguments() == ["--log-level", "INFO", "--scan-mode", "streaming",
                                                 "--scan-rate-hz", "10", "--speed-m-s", "1.5"]
    assert m.processes["planner"].parameters["log_level"] == "DEBUG"
    assert load_manifest("local").processes["bridge"].parameters == {"log_level": "INFO"}
    for bad, why in [("bridge.scan_mode", "expected PROCESS.NAME=VALUE"), ("scan_mode=streaming", "expected"),
                     ("wheels.speed=1", "no process 'wheels'")]:
        with pytest.raises(ManifestError, match=why):
            with_parameters(load_manifest("local"), [bad])


def test_a_bad_bridge_flag_is_one_line_and_exit_2():
    proc = subprocess.run([sys.executable, "-m", "scoutworker", "run", "bridge", "--scan-mode", "streaming",
                           "--scan-rate-hz", "0"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "argument --scan-rate-hz: must be a finite number > 0, got '0'" in proc.stderr
