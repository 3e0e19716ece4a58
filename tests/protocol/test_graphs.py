"""The scout graph as versioned deltas: what a receiver rebuilds is the graph the planner holds, whatever it missed."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.codec import decode, encode
from scoutworker.protocol.errors import FieldError
from scoutworker.protocol.graphs import WHOLE_EVERY, ScoutGraphDeltas, ScoutGraphMirror
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import ScoutGraph
from scoutworker.services.nodes import GraphFollower

K = MissionKeys("m")


class GrowingGraph:
    """A stand-in for the planner's G_S: nodes and edges appended, nodes turning visited."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)
        self.poses = np.zeros((1, 3))
        self.visited = np.array([True])
        self.edges = np.zeros((0, 2), dtype=np.int64)
        self.seq = 0

    def grow(self, nodes: int, edges: int, visit: int) -> None:
        n0 = len(self.poses)
        self.poses = np.vstack([self.poses, self.rng.uniform(0, 50, (nodes, 3))])
        self.visited = np.concatenate([self.visited, np.zeros(nodes, dtype=bool)])
        n = len(self.poses)
        if n > 1 and edges:
            u = self.rng.integers(0, n, edges)
            v = self.rng.integers(0, n, edges)
            keep = u != v
            self.edges = np.vstack([self.edges, np.sort(np.stack([u, v], axis=1)[keep], axis=1)])
        if visit and n0:
            self.visited[self.rng.integers(0, n, visit)] = True
        self.seq += 1

    def whole(self, request: str = "") -> ScoutGraph:
        n = len(self.poses)
        return ScoutGraph(mission="m", stamp_ns=1000 + self.seq, seq=self.seq, map_version=self.seq, phase=1,
                          node_ids=np.arange(n), poses=self.poses.copy(), visited=self.visited.copy(),
                          gains=self.rng.uniform(0, 1, n), edges=self.edges.copy(), request=request,
                          scout_pose=(0.0, 0.0, 0.0))


def same_graph(a: ScoutGraph, b: ScoutGraph) -> bool:
    """Same nodes, poses, visited flags and edges (gains are a viewer's, carried with a node only)."""
    return (np.array_equal(a.node_ids, b.node_ids) and np.array_equal(a.poses, b.poses)
            and np.array_equal(a.visited, b.visited) and np.array_equal(a.edges, b.edges)
            and (a.seq, a.map_version, a.request) == (b.seq, b.map_version, b.request))


@settings(max_examples=40, deadline=None)
@given(steps=st.lists(st.tuples(st.integers(0, 30), st.integers(0, 60), st.integers(0, 3)), min_size=1, max_size=12),
       seed=st.integers(0, 2**16))
def test_a_receiver_of_every_message_holds_the_whole_graph(steps, seed):
    g, deltas, mirror = GrowingGraph(seed), ScoutGraphDeltas(), ScoutGraphMirror()
    for i, (nodes, edges, visit) in enumerate(steps):
        g.grow(nodes, edges, visit)
        whole = g.whole("components" if i % 3 == 2 else "")
        msg = decode(encode(deltas.message(whole)))              # what crosses the wire
        assert msg.whole == (i == 0)
        got = mirror.apply(msg)
        assert got is not None and got.whole and got.version == i + 1
        assert same_graph(got, whole)
        # a node is carried with its gain when it is new: the newest nodes' gains are this iteration's
        n_new = nodes
        if n_new:
            assert np.array_equal(got.gains[-n_new:], whole.gains[-n_new:])


def test_a_delta_carries_what_changed_only():
    g, deltas = GrowingGraph(), ScoutGraphDeltas()
    g.grow(600, 2400, 0)
    first = deltas.message(g.whole())
    g.grow(12, 50, 1)
    delta = deltas.message(g.whole())
    assert not delta.whole and (delta.base_version, delta.version) == (1, 2)
    assert (delta.base_nodes, delta.base_edges) == (601, len(first.edges))
    assert len(delta.edges) == len(g.edges) - len(first.edges)
    assert 12 <= len(delta.node_ids) <= 13                       # the new nodes and the one newly visited
    assert len(encode(delta)) < len(encode(first)) / 20


def test_a_missed_delta_is_a_gap_until_a_snapshot_and_the_next_message_is_whole():
    g, deltas, mirror = GrowingGraph(), ScoutGraphDeltas(), ScoutGraphMirror()
    assert deltas.snapshot() is None                             # nothing sent yet
    g.grow(5, 10, 0)
    assert mirror.apply(deltas.message(g.whole())) is not None
    g.grow(5, 10, 1)
    lost = deltas.message(g.whole())
    g.grow(5, 10, 1)
    after = deltas.message(g.whole())
    assert mirror.apply(after) is None and not mirror.stale(after)  # a gap: the copy is left as it was
    assert mirror.version == 1
    snap = deltas.snapshot()
    assert snap.whole and snap.version == 3 and same_graph(snap, g.whole())
    assert same_graph(mirror.apply(snap), g.whole())
    assert mirror.stale(lost) and not mirror.apply(lost)          # a late arrival is old now
    assert mirror.apply(after) is mirror.graph                   # the message the copy is at, sent again
    g.grow(1, 2, 0)
    assert deltas.message(g.whole()).whole                        # the next message is a base for late joiners


def test_a_request_sent_again_is_the_same_message_and_gives_the_same_graph():
    g, deltas, mirror = GrowingGraph(), ScoutGraphDeltas(), ScoutGraphMirror()
    g.grow(5, 10, 0)
    mirror.apply(deltas.message(g.whole()))
    g.grow(5, 10, 1)
    ask = deltas.message(g.whole("components"))
    first = mirror.apply(ask)
    assert deltas.sent is ask and deltas.version == 2           # sending again makes no new version
    again = mirror.apply(deltas.sent)
    assert again is first and again.request == "components"


def test_a_graph_that_did_not_grow_from_the_last_is_sent_whole():
    g, deltas = GrowingGraph(), ScoutGraphDeltas()
    g.grow(5, 10, 0)
    deltas.message(g.whole())
    other = GrowingGraph(seed=1)
    other.grow(3, 4, 0)
    assert deltas.message(other.whole()).whole


def test_an_unversioned_graph_is_whole_as_before_deltas():
    g = GrowingGraph()
    g.grow(4, 6, 0)
    msg = g.whole()
    assert msg.whole and msg.version == 0
    assert set(encode(msg)) and b"base_version" not in encode(msg)   # the payload of a build without deltas
    assert ScoutGraphMirror().apply(msg) is msg


def _delta(**over) -> dict:
    fields = dict(mission="m", stamp_ns=1, seq=1, map_version=1, phase=1, node_ids=[3, 4], poses=np.zeros((2, 3)),
                  visited=[False, False], gains=[0.0, 0.0], edges=[[0, 4]], request="", scout_pose=(0.0, 0.0, 0.0),
                  version=2, base_version=1, base_nodes=3, base_edges=2)
    fields.update(over)
    return fields


@pytest.mark.parametrize("over, field", [
    ({"node_ids": [3, 5]}, "node_ids"),                          # a gap in the new ids
    ({"node_ids": [4, 3]}, "node_ids"),                          # not increasing
    ({"edges": [[0, 5]]}, "edges"),                              # a node the graph does not hold
    ({"edges": [[-1, 2]]}, "edges"),
    ({"version": 1}, "version"),                                 # not newer than its base
    ({"base_version": 0}, "base_nodes"),                         # whole, yet with a base
])
def test_a_malformed_delta_is_refused_naming_the_field(over, field):
    with pytest.raises(FieldError) as err:
        ScoutGraph(**_delta(**over))
    assert err.value.field == field
    ScoutGraph(**_delta())                                       # the well-formed one builds


def test_a_versioned_whole_graph_has_ids_in_order():
    with pytest.raises(FieldError, match="ids 0..n-1"):
        ScoutGraph(**_delta(base_version=0, base_nodes=0, base_edges=0, node_ids=[1, 0], edges=[[0, 1]]))


def test_the_follower_asks_the_planner_for_a_snapshot_over_a_gap():
    bus = InProcessBus()
    g, deltas = GrowingGraph(), ScoutGraphDeltas()
    bus.declare_queryable(K.scout_graph_snapshot, deltas.snapshot)
    follower = GraphFollower(bus, K)
    g.grow(5, 10, 0)
    deltas.message(g.whole())                                    # lost: the follower joins late
    g.grow(5, 10, 1)
    got = follower.on_graph(deltas.message(g.whole("components")))
    assert got is not None and same_graph(got, g.whole("components"))
    g.grow(2, 3, 1)
    msg = deltas.message(g.whole())
    assert msg.whole                                             # the snapshot made the next one whole
    assert same_graph(follower.on_graph(msg), g.whole())


def test_the_follower_without_a_snapshot_waits_and_says_so(caplog):
    g, deltas = GrowingGraph(), ScoutGraphDeltas()
    follower = GraphFollower(InProcessBus(), K)                  # nobody answers the query
    g.grow(5, 10, 0)
    deltas.message(g.whole())
    g.grow(5, 10, 0)
    assert follower.on_graph(deltas.message(g.whole())) is None
    assert "no snapshot as recent answered" in caplog.text


def test_every_whole_every_th_message_is_whole_for_receivers_that_never_ask():
    g, deltas, mirror = GrowingGraph(), ScoutGraphDeltas(), ScoutGraphMirror()
    kinds = []
    for _ in range(2 * WHOLE_EVERY + 1):
        g.grow(2, 3, 1)
        kinds.append(deltas.message(g.whole()).whole)
    assert [i + 1 for i, whole in enumerate(kinds) if whole] == [1, WHOLE_EVERY + 1, 2 * WHOLE_EVERY + 1]
    late = [deltas.message(g.whole())]                          # a recorder that joined late: deltas, then whole
    for _ in range(WHOLE_EVERY):
        g.grow(1, 1, 0)
        late.append(deltas.message(g.whole()))
    got = [mirror.apply(m) for m in late]
    assert got[0] is None and got[-1] is not None and same_graph(got[-1], g.whole())


def test_a_whole_graph_older_than_the_copy_is_ignored_and_a_restarted_planners_is_taken():
    g, deltas, mirror = GrowingGraph(), ScoutGraphDeltas(), ScoutGraphMirror()
    g.grow(5, 10, 0)
    queued = deltas.message(g.whole())                          # whole (the first), still in a queue ...
    g.grow(5, 10, 1)
    deltas.message(g.whole())
    snap = deltas.snapshot()                                    # ... when a snapshot of a later one is taken
    assert same_graph(mirror.apply(snap), g.whole())
    assert mirror.stale(queued) and mirror.apply(queued) is None and mirror.graph is snap
    again = ScoutGraphDeltas()                                  # the planner starts again, from version 1
    g.grow(1, 1, 0)
    fresh = again.message(g.whole())
    assert fresh.version == 1 and not mirror.stale(fresh) and mirror.apply(fresh) is fresh
