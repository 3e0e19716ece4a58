"""Tests of the mission start handshake: the bridge holds scan 0 until mapper, planner and validator are active."""

from __future__ import annotations

import logging

from scoutworker.mission import mission_spec
from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import NodeState
from scoutworker.services.bridge.node import BridgeNode
from scoutworker.services.mapper.node import MapperNode
from scoutworker.services.planner.node import PlannerNode
from scoutworker.services.validator.node import ValidatorNode
from scoutworker.sim.scenario import load_scenario

KEYS = MissionKeys("lifecycle")


def _traffic(bus: InProcessBus) -> list:
    seen = []
    bus.subscribe(KEYS.scan, lambda key, msg: seen.append(("scan", msg.seq)))
    bus.subscribe(KEYS.node_state, lambda key, msg: seen.append((msg.state, msg.service)))
    return seen


def _spec(scenario_path):
    return mission_spec(load_scenario(scenario_path("single_passage")), KEYS, method="ours", seed=0, start_index=0)


def test_scan_0_follows_every_service_going_active(scenario_path):
    bus = InProcessBus()
    BridgeNode(bus, KEYS)
    seen = _traffic(bus)
    MapperNode(bus, KEYS), PlannerNode(bus, KEYS), ValidatorNode(bus, KEYS)
    bus.publish(KEYS.mission, _spec(scenario_path))
    bus.spin(200)
    first_scan = seen.index(("scan", 0))
    assert seen[0] == ("waiting", "bridge")
    assert {s for s in seen[:first_scan] if s[0] == "active"} == {("active", "mapper"), ("active", "planner"),
                                                                  ("active", "validator")}


def test_bridge_waits_for_a_missing_service_then_starts_on_its_own(scenario_path, monkeypatch, caplog):
    bus = InProcessBus()
    bridge = BridgeNode(bus, KEYS, ready_timeout_s=5.0)
    seen = _traffic(bus)
    MapperNode(bus, KEYS), PlannerNode(bus, KEYS)                      # no validator
    bus.publish(KEYS.mission, _spec(scenario_path))
    bus.spin(50)
    assert ("scan", 0) not in seen and not bridge.started
    bridge.tick()                                                      # before the timeout: still waiting
    assert not bridge.started
    clock = bridge._waiting_since
    monkeypatch.setattr("scoutworker.services.bridge.node.time.monotonic", lambda: clock + 5.1)
    with caplog.at_level(logging.WARNING, logger="scoutworker.services.bridge.node"):
        bridge.tick()
    bus.spin(1)
    assert bridge.started and ("scan", 0) in seen
    assert "validator not active" in caplog.text


def test_a_late_bridge_hears_from_services_that_were_already_active(scenario_path):
    bus = InProcessBus()
    seen = _traffic(bus)
    MapperNode(bus, KEYS), PlannerNode(bus, KEYS), ValidatorNode(bus, KEYS)
    spec = _spec(scenario_path)
    bus.publish(KEYS.mission, spec)
    bus.spin(50)
    assert sorted(s for s in seen if s[0] == "active") == [("active", "mapper"), ("active", "planner"),
                                                            ("active", "validator")]
    bridge = BridgeNode(bus, KEYS)                                     # starts after them, gets the mission late
    bridge._on_mission(KEYS.mission, spec)
    bus.spin(20)
    assert bridge.started and ("scan", 0) in seen
    assert seen.count(("active", "planner")) == 2                      # answered the bridge's "waiting"


def test_a_service_that_is_not_active_does_not_answer(scenario_path):
    bus = InProcessBus()
    mapper = MapperNode(bus, KEYS)                                     # never got the mission
    seen = _traffic(bus)
    bus.publish(KEYS.node_state, NodeState(mission=KEYS.name, stamp_ns=0, service="bridge", state="waiting"))
    bus.spin(10)
    assert not mapper.lifecycle.active and seen == [("waiting", "bridge")]
