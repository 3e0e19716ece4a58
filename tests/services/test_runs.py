"""Runs of one mission name: every message carries its MissionSpec's run, and what another run sends is dropped
and counted (a process of an earlier launch still publishing, a recording of it played back)."""

from __future__ import annotations

import pytest

from scoutworker.faults import earlier_run_played_back, recorded_run
from scoutworker.mission import MissionCollector, mission_nodes, mission_spec, run_mission
from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MissionSpec, NodeState
from scoutworker.services.bridge.node import BridgeNode
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # whole missions

KEYS = MissionKeys("default")


def _without_timing(result: dict) -> dict:
    return {k: v for k, v in result.items() if k != "timing_ms"}


def test_every_message_of_a_run_carries_its_run_and_runs_differ(scenario_path):
    sc = load_scenario(scenario_path("single_passage"))
    first, second = recorded_run(sc, KEYS), recorded_run(sc, KEYS)
    runs = [{msg.run for _, msg in heard} for heard in (first, second)]
    assert len(runs[0]) == 1 and len(runs[1]) == 1 and runs[0] != runs[1] and "" not in runs[0] | runs[1]
    assert {type(msg).__name__ for _, msg in first} >= {"MissionSpec", "ScoutScan", "MapPatch", "ScoutGoal",
                                                        "ScoutGraph", "WorkerComponents", "RouteStatus",
                                                        "MissionStatus", "NodeState"}


@pytest.mark.parametrize("before", [False, True])
def test_an_earlier_run_played_back_in_step_is_dropped_counted_and_changes_nothing(scenario_path, before):
    """While a mission runs, every message of an earlier run under its mission name (another map: its messages
    would steer) is published again each time the live run publishes on that key: scans, patches, goals, graphs,
    components, routes, statuses and lifecycle states of another run reach every service and the operator (and,
    ``before``, its lifecycle states reach them before the live MissionSpec). The mission ends exactly as it does
    alone, and what was dropped is counted."""
    sc = load_scenario(scenario_path("single_passage"))
    alone = _without_timing(run_mission(sc, seed=0).result)
    got, sent, stale, nodes = earlier_run_played_back(sc, load_scenario(scenario_path("double_passage")), KEYS,
                                                      before=before)
    assert got is not None and _without_timing(got) == alone
    for key in (KEYS.scan, KEYS.scout_goal, KEYS.map_patch, KEYS.scout_graph, KEYS.worker_components,
                KEYS.status, KEYS.worker_route, KEYS.node_state):
        assert sent[key] > 0 and stale.get(key, 0) > 0, key
    runs = {node.gate.run for node in nodes.values()}
    assert len(runs) == 1 and None not in runs


def test_a_refused_run_leaves_the_services_ready_for_the_next_run(scenario_path):
    """A MissionSpec the services refuse does not bind them to its run: the next run is served."""
    sc = load_scenario(scenario_path("single_passage"))
    bus = InProcessBus()
    nodes = [cls(bus, KEYS) for cls in mission_nodes().values()]
    doc = sc.to_dict()
    doc["goals"] = [[1000.0, 5.0]]
    refused = MissionSpec(mission=KEYS.name, stamp_ns=1, run="refused", seed=0, method="ours", scout_start_index=0,
                          scenario=doc)
    collector = MissionCollector(bus, KEYS, run="refused")
    bus.publish(KEYS.mission, refused)
    bus.spin(10_000)
    assert collector.failed
    assert all(node.gate.run is None for node in nodes)
    spec = mission_spec(sc, KEYS, method="ours", seed=0, start_index=0)
    collector = MissionCollector(bus, KEYS, run=spec.run)
    bus.publish(KEYS.mission, spec)
    bus.spin(2_000_000)
    assert collector.done and collector.result(sc, "ours", 0, 0.0)["status"] == "validated"


def test_the_bridge_waits_for_the_services_of_its_own_run(scenario_path):
    """Lifecycle states of an earlier run, heard before the bridge takes its mission, do not count: it holds the
    first scan until the services say they are active in its run."""
    sc = load_scenario(scenario_path("single_passage"))
    bus = InProcessBus()
    bridge = BridgeNode(bus, KEYS)
    scans = []
    bus.subscribe(KEYS.scan, lambda key, msg: scans.append(msg))

    def states(run: str) -> None:
        for service in ("mapper", "planner", "validator"):
            bus.publish(KEYS.node_state, NodeState(mission=KEYS.name, stamp_ns=1, run=run, service=service,
                                                   state="active"))
        bus.spin(100)
    states("earlier")
    spec = mission_spec(sc, KEYS, method="ours", seed=0, start_index=0)
    bus.publish(KEYS.mission, spec)
    bus.spin(100)
    assert not bridge.started and scans == [] and bridge.active == set()
    states(spec.run)
    assert bridge.started and len(scans) == 1 and scans[0].run == spec.run
