"""Several missions at once on one router: each ends with its own in-process result, none hears the others."""

from __future__ import annotations

import io
import threading
from pathlib import Path

import pytest
import yaml
import zenoh

from scoutworker.cli.services import run_zenoh_mission
from scoutworker.launch.launcher import Launcher
from scoutworker.launch.manifest import load_manifest
from scoutworker.mission import run_mission
from scoutworker.protocol.session import free_tcp_endpoint, make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # three Zenoh missions at once

DEPLOY_LOCAL = Path(__file__).resolve().parents[2] / "deploy" / "local.yaml"
#: (scenario, seed) of each concurrent mission: two scenarios, one of them twice (two seeds), one mission infeasible
MISSIONS = [("single_passage", 0), ("single_passage", 1), ("infeasible", 0)]


def test_three_missions_at_once_on_one_router_each_match_their_in_process_result(scenario_path, tmp_path):
    doc = yaml.safe_load(DEPLOY_LOCAL.read_text())
    del doc["processes"]["router"]                    # one router for all of them, started here
    services_only = tmp_path / "services.yaml"
    services_only.write_text(yaml.safe_dump(doc))
    endpoint = free_tcp_endpoint()
    router = Launcher(load_manifest(DEPLOY_LOCAL), endpoint=endpoint, output=io.StringIO(), hosts=["base"])
    router.children = [c for c in router.children if c.spec.name == "router"]
    scenarios = {name: load_scenario(scenario_path(name)) for name, _ in MISSIONS}
    expected = {(name, seed): run_mission(scenarios[name], seed=seed).result for name, seed in MISSIONS}
    logs = {m: io.StringIO() for m in MISSIONS}
    launchers = [Launcher(load_manifest(services_only), endpoint=endpoint, mission=f"{name}-{seed}",
                          output=logs[(name, seed)]) for name, seed in MISSIONS]
    got: dict = {}
    errors: list = []

    def operate(name: str, seed: int) -> None:
        try:
            with zenoh.open(make_config(mode="client", connect=[endpoint])) as session:
                bus = ZenohBus(session)
                try:
                    got[(name, seed)] = run_zenoh_mission(bus, scenarios[name], seed=seed, mission=f"{name}-{seed}",
                                                          wait_s=120.0, timeout_s=300.0)
                finally:
                    bus.close()
        except Exception as exc:                      # reported below, with the mission's logs
            errors.append((name, seed, repr(exc)))

    with router:
        for launcher in launchers:
            launcher.start()
        try:
            threads = [threading.Thread(target=operate, args=m) for m in MISSIONS]
            for t in threads:
                t.start()
            for t in threads:
                t.join(timeout=400)
        finally:
            for launcher in launchers:
                launcher.stop()
    assert not errors, (errors, {(n, s): logs[(n, s)].getvalue()[-1500:] for n, s, _ in errors})
    for m in MISSIONS:
        result, want = dict(got[m]), dict(expected[m])
        result.pop("timing_ms")
        want.pop("timing_ms")
        assert result == want, m
