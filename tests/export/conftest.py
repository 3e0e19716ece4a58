"""A recorded mission shared by the export tests."""

from __future__ import annotations

import pytest

from scoutworker.mission import MissionCollector, mission_spec
from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import ScoutScan
from scoutworker.services.bridge.node import BridgeNode
from scoutworker.services.mapper.node import MapperNode
from scoutworker.services.planner.node import PlannerNode
from scoutworker.services.recorder import Recorder
from scoutworker.services.validator.node import ValidatorNode
from scoutworker.sim.scenario import load_scenario, scenario_path

K = MissionKeys("fx")


@pytest.fixture(scope="session")
def recorded(tmp_path_factory):
    """An in-process mission recorded by a Recorder on its bus: (path, nodes, collector, scans)."""
    path = tmp_path_factory.mktemp("fx") / "session.mcap"
    bus = InProcessBus()
    nodes = {"bridge": BridgeNode(bus, K), "mapper": MapperNode(bus, K), "planner": PlannerNode(bus, K),
             "validator": ValidatorNode(bus, K)}
    collector = MissionCollector(bus, K)
    scans: list[ScoutScan] = []
    bus.subscribe(K.scan, lambda key, msg: scans.append(msg))
    scenario = load_scenario(scenario_path("single_passage"))
    with Recorder(bus, path, keys=(K.all,)):
        bus.publish(K.mission, mission_spec(scenario, K, method="ours", seed=0, start_index=0))
        bus.spin()
    assert collector.done and collector.route.status == "validated"
    return path, nodes, collector, scans
