"""kill -9 of any process of a mission over Zenoh, the router included: the launcher respawns it, it resumes
from its journal (or, the router, the others reconnect and send again what was in flight), and the mission
ends with the result it has in process (issue 10, item 1); a respawned recorder goes on with its file."""

from __future__ import annotations

import io
import os
import signal
import threading
from pathlib import Path

import pytest
import zenoh
from mcap.reader import make_reader

from scoutworker.cli.services import MISSION_SERVICES, run_zenoh_mission
from scoutworker.launch.launcher import Launcher
from scoutworker.launch.manifest import load_manifest
from scoutworker.mission import run_mission
from scoutworker.protocol.session import free_tcp_endpoint, make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # processes killed and respawned during Zenoh missions

DEPLOY_LOCAL = Path(__file__).resolve().parents[2] / "deploy" / "local.yaml"
#: iteration -> process killed when the planner reports it: each process once, the planner in Phase 1 and in Phase 2
#: (double_passage, seed 0: 38 decisions; statuses up to seq 2 are Phase 1's)
KILLS = {2: "planner", 3: "bridge", 8: "mapper", 13: "recorder", 18: "validator", 23: "router", 28: "planner"}


def test_every_process_killed_once_mid_mission_and_the_result_is_the_in_process_one(scenario_path, tmp_path):
    scenario = load_scenario(scenario_path("double_passage"))
    phases: dict[int, int] = {}                    # seq -> the phase of its first status, when the kill falls
    ref = run_mission(scenario, seed=0, on_status=lambda status: phases.setdefault(status.seq, status.phase)).result
    assert ref["status"] == "validated"
    assert {phases[seq] for seq in KILLS} == {1, 2}, phases       # the kills fall in both phases
    endpoint = free_tcp_endpoint()
    out = io.StringIO()
    recording = tmp_path / "session.mcap"
    launcher = Launcher(load_manifest(DEPLOY_LOCAL), endpoint=endpoint, mission="respawn", output=out,
                        state_dir=tmp_path, record=str(recording))
    children = {c.spec.name: c for c in launcher.children}
    killed: list[tuple[int, str, int]] = []
    stop = threading.Event()

    def fault(status) -> None:
        name = KILLS.get(status.seq)
        if name is not None and all(seq != status.seq for seq, _, _ in killed):
            killed.append((status.seq, name, status.phase))
            os.kill(children[name].proc.pid, signal.SIGKILL)

    def respawn() -> None:
        while not stop.wait(0.2):
            launcher.poll()

    watchdog = threading.Thread(target=respawn, daemon=True)
    with launcher, zenoh.open(make_config(mode="client", connect=[endpoint])) as session:
        watchdog.start()
        bus = ZenohBus(session)
        try:
            got = run_zenoh_mission(bus, scenario, mission="respawn", on_status=fault, wait_s=20.0, timeout_s=240.0,
                                    stall_s=60.0, services=(*MISSION_SERVICES, "recorder"))
        finally:
            stop.set()
            bus.close()
    assert [name for _, name, _ in killed] == list(KILLS.values())
    assert {phase for _, _, phase in killed} == {1, 2}
    assert {c.spec.name: c.respawns for c in launcher.children if c.respawns} == {
        "bridge": 1, "mapper": 1, "planner": 2, "recorder": 1, "validator": 1, "router": 1}
    log = out.getvalue()
    for name in ("bridge", "mapper", "planner", "validator"):
        assert f"{name} resumed from its journal" in log, name
    assert "resumed the recording" in log
    with open(recording, "rb") as stream:                          # one complete recording, before and after
        summary = make_reader(stream).get_summary()
    statuses = [c.id for c in summary.channels.values() if c.topic == "sw/respawn/mission/status"]
    assert summary.statistics.channel_message_counts[statuses[0]] > ref["iterations"] / 2
    for field in ("status", "termination", "scout_distance_m", "iterations", "route_length_m", "route",
                  "unresolved", "phase1_distance_m", "coverage"):
        assert got[field] == ref[field], field
