"""The scout graph as deltas in a whole mission: a validator that misses some asks the planner for a snapshot and
the mission ends as it does without the loss; the operator and a recording rebuild the graph the planner holds."""

from __future__ import annotations

import numpy as np

from scoutworker.mission import MissionCollector, mission_nodes, mission_spec, run_mission
from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import ScoutGraph
from scoutworker.sim.scenario import load_scenario

K = MissionKeys("deltas")


class LossyBus:
    """The bus as one node sees it, where the scout graph messages numbered in ``lost`` (0, 1, ...) never arrive
    if they ask nothing (in one process nothing asks again: over Zenoh the planner's timer repeats a request)."""

    def __init__(self, bus: InProcessBus, lost: set[int]):
        self.inner, self.lost, self.seen, self.dropped = bus, lost, 0, []

    def subscribe(self, key_expr, callback):
        if key_expr != K.scout_graph:
            return self.inner.subscribe(key_expr, callback)

        def lossy(key, msg):
            n, self.seen = self.seen, self.seen + 1
            if n in self.lost and not msg.request:
                self.dropped.append(msg)
                return
            callback(key, msg)
        return self.inner.subscribe(key_expr, lossy)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def _mission(scenario, lost: set[int]):
    bus = InProcessBus()
    lossy = LossyBus(bus, lost)
    nodes = {name: cls(lossy if name == "validator" else bus, K) for name, cls in mission_nodes().items()}
    spec = mission_spec(scenario, K, method="ours", seed=0, start_index=0)
    collector = MissionCollector(bus, K, run=spec.run)
    asked = []
    bus.subscribe(K.scout_graph, lambda key, msg: asked.append(msg))
    bus.publish(K.mission, spec)
    bus.spin(2_000_000)
    assert collector.done
    return collector.result(scenario, "ours", 0, 0.0), nodes, lossy, asked, collector


def test_a_validator_that_misses_deltas_asks_for_a_snapshot_and_the_mission_ends_the_same(scenario_path):
    scenario = load_scenario(scenario_path("single_passage"))
    expected = run_mission(scenario, mission=K.name).result
    got, nodes, lossy, sent, collector = _mission(scenario, lost=set(range(3, 40)))
    assert sum(not m.whole for m in lossy.dropped) >= 2             # deltas were lost (and whole graphs too)
    for r in (got, expected):
        r.pop("timing_ms")
    assert got == expected
    # the validator's copy is the planner's graph, and the operator's too
    planner = nodes["planner"].planner.graph
    for graph in (nodes["validator"].graphs.mirror.graph, collector.graph):
        assert np.array_equal(graph.poses, planner.poses) and np.array_equal(graph.edges, planner.edges_array())
        assert np.array_equal(graph.visited, planner.visited)
    # after each snapshot the planner sent a whole graph again, for late joiners
    whole = [i for i, m in enumerate(sent) if m.whole]
    assert whole[0] == 0 and len(whole) > 1


def test_the_graph_travels_as_deltas_a_fraction_of_the_whole(scenario_path):
    from scoutworker.protocol.codec import encode
    scenario = load_scenario(scenario_path("single_passage"))
    got, nodes, _, sent, _ = _mission(scenario, lost=set())
    assert sent[0].whole and not any(m.whole for m in sent[1:])
    last = nodes["validator"].graphs.mirror.graph
    assert isinstance(last, ScoutGraph) and last.whole and len(last.node_ids) == len(nodes["planner"].planner.graph)
    # against the whole graph at every message (as before deltas), on the same mission
    from scoutworker.protocol.graphs import ScoutGraphMirror
    mirror = ScoutGraphMirror()
    whole = sum(len(encode(mirror.apply(m))) for m in sent)
    assert sum(len(encode(m)) for m in sent) < whole / 4
