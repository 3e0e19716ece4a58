"""The bridge's streaming mode: scans at a fixed rate while the scout drives, every one mapped, the planner deciding
on the scan where the scout arrived (in one process on a virtual clock; over Zenoh processes at 10 Hz of the wall
clock in test_ros2_bridge.py)."""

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
    """The default bridge is the lock-step one of before: on the wire its scans and patches leave out the fields
    added for streaming, so they are the payloads an earlier build of this version reads."""
    import msgpack

    from scoutworker.protocol.codec import encode
    run, seen = _tapped(load_scenario(scenario_path("single_passage")))
    sent = [m for m in seen if isinstance(m, (ScoutScan, MapPatch))]
    assert sent
    for m in sent:
        assert not set(msgpack.unpackb(encode(m), raw=False)) & set(type(m).EXTENSIONS), m


def test_launch_parameters_are_set_from_the_command_line():
    m = with_parameters(load_manifest("local"), ["bridge.scan_mode=streaming", "bridge.scan_rate_hz=10",
                                                  "bridge.speed_m_s=1.5", "planner.log_level=DEBUG"])
    assert m.processes["bridge"].parameters == {"log_level": "INFO", "scan_mode": "streaming", "scan_rate_hz": 10,
                                                 "speed_m_s": 1.5}
    assert m.processes["bridge"].arguments() == ["--log-level", "INFO", "--scan-mode", "streaming",
                                                 "--scan-rate-hz", "10", "--speed-m-s", "1.5"]
    assert m.processes["planner"].parameters["log_level"] == "DEBUG"
    words = with_parameters(load_manifest("local"), ["bridge.flag=true", "bridge.word=yes", "bridge.list=[1, 2]"])
    assert {k: words.processes["bridge"].parameters[k] for k in ("flag", "word", "list")} == \
        {"flag": True, "word": "yes", "list": "[1, 2]"}                 # YAML 1.1's yes/on stay words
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


def test_a_streaming_bridge_rebuilt_from_its_journal_is_where_the_one_that_died_was(scenario_path, tmp_path):
    """Its timer's scans are journaled inputs too (by the handler's name): a bridge handed the journal again has
    driven as far, taken as many frames and stands at the same pose."""
    from scoutworker.mission import VirtualClock, mission_spec
    from scoutworker.protocol.bus import InProcessBus
    from scoutworker.protocol.journal import Journal, JournalBus
    from scoutworker.protocol.keys import MissionKeys
    from scoutworker.services.bridge.node import BridgeNode

    keys, clock = MissionKeys("journaled"), VirtualClock()
    sc = load_scenario(scenario_path("single_passage"))
    live = InProcessBus()
    bridge = BridgeNode(JournalBus(live, Journal(tmp_path / "bridge.journal")), keys, wait_for=(),
                        mode="streaming", scan_rate_hz=10.0, speed_m_s=1.0, clock=clock)
    spec = mission_spec(sc, keys, method="ours", seed=0, start_index=0)
    live.publish(keys.mission, spec)
    live.spin()
    x, y, yaw = sc.scout_start(0)
    live.publish(keys.scout_goal, ScoutGoal(mission=keys.name, stamp_ns=1, run=spec.run, seq=0, node_id=1,
                                            path=np.array([[x + 2.0, y, 0.0], [x + 2.0, y + 1.0, 1.5]])))
    live.spin()
    for _ in range(12):                                           # 1.2 s: 1.2 m of the 3 m path
        clock.now_s += 0.1
        bridge.tick()
    assert bridge.frame == 13 and bridge.seq == 0 and bridge.sim.distance_m == pytest.approx(1.2)
    again = BridgeNode(JournalBus(InProcessBus(), Journal(tmp_path / "bridge.journal")), keys, wait_for=(),
                       mode="streaming", scan_rate_hz=10.0, speed_m_s=1.0, clock=VirtualClock())
    again.bus.replay(again)
    assert (again.frame, again.seq, again.sim.pose, again.sim.distance_m) == \
        (bridge.frame, bridge.seq, bridge.sim.pose, bridge.sim.distance_m)
