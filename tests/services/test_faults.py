"""Faults: a mission over Zenoh never waits forever; it says which service is gone or that one is stuck."""

from __future__ import annotations

import io
import os
import signal
import time
from pathlib import Path

import pytest
import zenoh

from scoutworker.cli.services import MissionStalled, run_zenoh_mission
from scoutworker.launch.launcher import Launcher
from scoutworker.launch.manifest import load_manifest
from scoutworker.protocol.session import free_tcp_endpoint, make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # Zenoh missions with processes killed

DEPLOY_LOCAL = Path(__file__).resolve().parents[2] / "deploy" / "local.yaml"


@pytest.mark.parametrize("how", ["killed", "stopped"])
def test_a_mission_whose_planner_dies_or_hangs_ends_stalled_naming_it(how, scenario_path):
    """kill -9 of the planner (not respawned: nobody polls the launcher here) used to hang the mission until the
    operator's 600 s timeout with no word; now it ends after ``stall_s`` and names the service whose liveliness
    token is gone. A planner that hangs (SIGSTOP) keeps its token: the report says every service is alive."""
    scenario = load_scenario(scenario_path("single_passage"))
    endpoint = free_tcp_endpoint()
    launcher = Launcher(load_manifest(DEPLOY_LOCAL), endpoint=endpoint, mission="faults", output=io.StringIO())
    planner = next(c for c in launcher.children if c.spec.name == "planner")
    hit = []

    def fault(status) -> None:
        if status.seq == 3 and not hit:
            hit.append(time.monotonic())
            os.kill(planner.proc.pid, signal.SIGKILL if how == "killed" else signal.SIGSTOP)

    with launcher, zenoh.open(make_config(mode="client", connect=[endpoint])) as session:
        bus = ZenohBus(session)
        try:
            with pytest.raises(MissionStalled) as err:
                run_zenoh_mission(bus, scenario, mission="faults", on_status=fault, wait_s=20.0, timeout_s=120.0,
                                  stall_s=3.0)
            ended = time.monotonic()
        finally:
            bus.close()
            if how == "stopped":
                os.kill(planner.proc.pid, signal.SIGCONT)
    assert hit and ended - hit[0] < 30.0
    assert err.value.iteration == 3
    if how == "killed":
        assert err.value.missing == ["planner"]
        assert str(err.value) == "no progress for 3 s after iteration 3; services not alive: planner"
    else:
        assert err.value.missing == []
        assert "every service is alive, so one of them is stuck" in str(err.value)
