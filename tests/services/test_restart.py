"""A validator that restarts mid-mission (the base station's process respawned) picks the mission up again."""

from __future__ import annotations

from protocol.bus import InProcessBus
from protocol.keys import MissionKeys
from services.bridge.node import BridgeNode
from services.mapper.node import MapperNode
from services.mission import MissionCollector, mission_spec, run_mission
from services.planner.node import PlannerNode
from services.shell import catch_up
from services.validator.node import ValidatorNode
from sim.scenario import load_scenario

KEYS = MissionKeys("restart")


def _kill(node: ValidatorNode) -> None:
    """The process is gone: none of its subscriptions receives anything any more."""
    for sub in [*node._subs, node.lifecycle._sub]:
        sub.undeclare()


def test_a_validator_restarted_while_the_planner_waits_for_components_answers_it(scenario_path):
    scenario = load_scenario(scenario_path("single_passage"))
    spec = mission_spec(scenario, KEYS, method="ours", seed=0, start_index=0)
    bus = InProcessBus()
    bus.declare_queryable(KEYS.mission, lambda: spec)                  # as `scoutworker launch` serves it
    BridgeNode(bus, KEYS)
    mapper, planner = MapperNode(bus, KEYS), PlannerNode(bus, KEYS)
    first = ValidatorNode(bus, KEYS)
    collector = MissionCollector(bus, KEYS)
    lost = []
    real = first._on_graph

    def dies_on_the_first_request(key, graph):
        if graph.request == "components" and not lost:
            lost.append(graph.seq)                                     # the request dies with the process
            _kill(first)
            return
        real(key, graph)

    first._subs[2].target = dies_on_the_first_request
    bus.publish(KEYS.mission, spec)
    bus.spin(100_000)
    assert lost and planner.waiting_components and not collector.done   # stalled on the lost request
    second = ValidatorNode(bus, KEYS)                                  # the launcher respawns it
    assert catch_up(bus, KEYS, second, timeout_s=0.1)                  # mission by query, then active
    bus.spin(2_000_000)
    assert collector.done and second.mirror.version == mapper.version
    ref = run_mission(scenario, seed=0).result                         # the same mission, never interrupted
    got = collector.result(scenario, "ours", 0, 0.0)
    for field in ("status", "scout_distance_m", "iterations", "route_length_m", "route"):
        assert got[field] == ref[field], field
