"""A validator that restarts mid-mission (the base station's process respawned) picks the mission up again."""

from __future__ import annotations

import pytest

from scoutworker.mission import MissionCollector, mission_spec, run_mission
from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.services.bridge.node import BridgeNode
from scoutworker.services.mapper.node import MapperNode
from scoutworker.services.planner.node import PlannerNode
from scoutworker.services.shell import catch_up
from scoutworker.services.validator.node import ValidatorNode
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # whole missions with services restarted

KEYS = MissionKeys("restart")


def _kill(node: ValidatorNode) -> None:
    """The process is gone: none of its subscriptions receives anything any more."""
    for sub in [*node._subs, node.lifecycle._sub]:
        sub.undeclare()


def _assert_as_uninterrupted(collector: MissionCollector, scenario) -> None:
    """The mission's result equals that of the same mission never interrupted."""
    ref = run_mission(scenario, seed=0).result
    got = collector.result(scenario, "ours", 0, 0.0)
    for field in ("status", "scout_distance_m", "iterations", "route_length_m", "route"):
        assert got[field] == ref[field], field


def _lose_first(subscription, matches) -> list:
    """The first message ``matches(msg)`` accepts never reaches the subscriber (lost on the wire); returns the
    list that then holds it."""
    real, lost = subscription.target, []

    def target(key, msg):
        if not lost and matches(msg):
            lost.append(msg)
            return
        real(key, msg)

    subscription.target = target
    return lost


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
    _assert_as_uninterrupted(collector, scenario)


def _nodes(scenario):
    spec = mission_spec(scenario, KEYS, method="ours", seed=0, start_index=0)
    bus = InProcessBus()
    bus.declare_queryable(KEYS.mission, lambda: spec)
    BridgeNode(bus, KEYS)
    MapperNode(bus, KEYS)
    planner, validator = PlannerNode(bus, KEYS), ValidatorNode(bus, KEYS)
    return spec, bus, planner, validator, MissionCollector(bus, KEYS)


def _overdue(planner: PlannerNode) -> None:
    """As if COMPONENTS_RETRY_S had passed since the planner asked."""
    planner._asked_at -= 10.0
    planner.tick()


def test_a_lost_components_request_is_asked_again_and_the_mission_ends_as_uninterrupted(scenario_path):
    """A request lost on the way (a link cut longer than Zenoh's lease) used to stall the mission for good."""
    scenario = load_scenario(scenario_path("single_passage"))
    spec, bus, planner, validator, collector = _nodes(scenario)
    lost = _lose_first(validator._subs[2], lambda graph: graph.request == "components")
    bus.publish(KEYS.mission, spec)
    bus.spin(100_000)
    assert lost and planner.waiting_components and not collector.done
    planner.tick()                                                      # not overdue yet: nothing sent
    assert bus.spin(100) == 0
    _overdue(planner)
    bus.spin(2_000_000)
    assert collector.done
    _assert_as_uninterrupted(collector, scenario)


def test_a_lost_answer_is_sent_again_unchanged_without_a_new_build(scenario_path):
    scenario = load_scenario(scenario_path("single_passage"))
    spec, bus, planner, validator, collector = _nodes(scenario)
    lost = _lose_first(planner._subs[3], lambda comp: True)
    bus.publish(KEYS.mission, spec)
    bus.spin(100_000)
    assert lost and planner.waiting_components
    builds = []
    evaluate = validator.validator.evaluate
    validator.validator.evaluate = lambda *a: builds.append(1) or evaluate(*a)
    _overdue(planner)
    bus.spin(1)                                                         # the repeated request
    bus.spin(1)                                                         # the answer, taken by the planner
    assert builds == []                                                 # sent again as kept, not rebuilt
    assert planner.seq > lost[0].seq or planner.done                    # and the mission moved on
    bus.spin(2_000_000)
    assert collector.done
    _assert_as_uninterrupted(collector, scenario)


def test_a_map_patch_lost_to_the_validator_is_made_good_from_the_snapshot_when_asked_again(scenario_path):
    """In lock-step no later patch reveals the gap of a lost one: the validator waits for a map version that is
    not coming, until the planner asks again and it catches up from the mapper's snapshot."""
    scenario = load_scenario(scenario_path("single_passage"))
    spec, bus, planner, validator, collector = _nodes(scenario)
    lost = _lose_first(validator._subs[1], lambda patch: patch.seq == 9)      # mid-mission, in Phase 2
    bus.publish(KEYS.mission, spec)
    bus.spin(2_000_000)
    assert lost and planner.waiting_components and not collector.done
    assert validator.mirror.version == lost[0].version - 1              # still waiting for it
    _overdue(planner)
    bus.spin(2_000_000)
    assert collector.done
    _assert_as_uninterrupted(collector, scenario)


def test_a_late_answer_to_the_cheap_request_is_not_taken_for_the_thorough_one():
    """An iteration can ask twice, for components and then (its attempt budget spent) for the validator's thorough
    build, at the same seq: a repeated answer to the first (a retry, a respawned validator's journal) must not be
    taken for the second."""
    from types import SimpleNamespace

    import numpy as np

    from scoutworker.protocol.messages import WorkerComponents

    node = PlannerNode(InProcessBus(), KEYS)
    decided: list = []
    node.planner = SimpleNamespace(decide=lambda components: decided.append(components) or "decision")
    node._observe, node._act = (lambda: None), (lambda decision: None)
    node.waiting_components, node.seq, node._asked_for = True, 3, "thorough"
    cheap = WorkerComponents(mission=KEYS.name, stamp_ns=1, seq=3, map_version=7, node_ids=np.zeros(0, np.int64),
                             labels=np.zeros(0, np.int64), goal_labels=np.array([0, 1]),
                             edges=np.zeros((0, 2), np.int64), bridges=0, all_connected=False)
    node._on_components("k", cheap)
    assert decided == [] and node.waiting_components
    node._on_components("k", WorkerComponents(**{**cheap.__dict__, "request": "thorough"}))
    assert len(decided) == 1 and not node.waiting_components
