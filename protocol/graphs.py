"""The scout graph on the wire as versioned deltas (:class:`~scoutworker.protocol.messages.ScoutGraph`).

:class:`ScoutGraphDeltas` is the sender's side: from the whole graph at each publication it makes the message to
send (a delta on the last one sent, or the whole graph when asked) and keeps what a snapshot query answers.
:class:`ScoutGraphMirror` is a receiver's: it applies the messages in order and hands back the whole graph; a
delta it cannot apply (a gap) returns ``None``, and the receiver asks for a snapshot, or waits for the next whole
graph where nobody answers queries (a recording read back).
"""

from __future__ import annotations

import dataclasses
from typing import Any, cast

import numpy as np

from scoutworker.protocol.messages import ScoutGraph

__all__ = ["WHOLE_EVERY", "ScoutGraphDeltas", "ScoutGraphMirror"]

#: Every this many messages the planner sends the whole graph, whoever asked: a recorder or a viewer that missed
#: a message (it started late, restarted, or a recording is played from its middle) never asks for a snapshot.
WHOLE_EVERY = 32


class ScoutGraphDeltas:
    """Turns the planner's whole graph at each publication into the message it sends.

    The first message of a run is the whole graph, and so are the next one after :meth:`snapshot` has answered a
    query and every :data:`WHOLE_EVERY`-th (so recorders and viewers that joined late get a base too); every other
    one is a delta on the message before. The planner's graph must only grow (ids in order of addition, edge rows
    in order, ``visited`` only turning true); a graph that shrank is sent whole.
    """

    def __init__(self) -> None:
        self.version = 0
        self.sent: ScoutGraph | None = None       # the last message as made: a retry sends it again, unchanged
        self._last: ScoutGraph | None = None      # the last message as a whole graph: what a snapshot answers
        self._whole_next = True

    def message(self, whole: ScoutGraph) -> ScoutGraph:
        """The message to publish for ``whole`` (a whole graph, ids ``0..n-1``, unversioned); it becomes the base
        of the next one. Call it for a new state only (a decision's): a request sent again is :attr:`sent` again,
        so the versions follow the planner's inputs alone and a planner resumed from its journal numbers its
        messages as the one that died did."""
        self.version += 1
        whole = replace(whole, version=self.version)
        last, self._last = self._last, whole
        if self._whole_next or last is None or (self.version - 1) % WHOLE_EVERY == 0 \
                or not _grew_from(last, whole):
            self._whole_next = False
            self.sent = whole
            return whole
        n0, e0 = len(last.node_ids), len(last.edges)
        changed = np.flatnonzero(whole.visited[:n0] != last.visited)
        carried = np.concatenate([changed, np.arange(n0, len(whole.node_ids))])
        self.sent = replace(whole, node_ids=whole.node_ids[carried], poses=whole.poses[carried],
                            visited=whole.visited[carried], gains=whole.gains[carried], edges=whole.edges[e0:],
                            base_version=last.version, base_nodes=n0, base_edges=e0)
        return self.sent

    def snapshot(self) -> ScoutGraph | None:
        """The whole graph of the last message sent (None before the first); the next message is whole too."""
        if self._last is not None:
            self._whole_next = True
        return self._last


def replace(msg: ScoutGraph, **changes: Any) -> ScoutGraph:
    """``msg`` with ``changes`` (checked again as any message is built)."""
    return cast(ScoutGraph, dataclasses.replace(cast(Any, msg), **changes))


def _grew_from(old: ScoutGraph, new: ScoutGraph) -> bool:
    n0, e0 = len(old.node_ids), len(old.edges)
    return (len(new.node_ids) >= n0 and len(new.edges) >= e0
            and bool((new.edges[:e0] == old.edges).all())
            and bool((new.poses[:n0] == old.poses).all())
            and not bool((old.visited & ~new.visited[:n0]).any()))


class ScoutGraphMirror:
    """A receiver's copy of the scout graph, built from whole graphs and deltas in order."""

    def __init__(self) -> None:
        self.graph: ScoutGraph | None = None      # the whole graph as of the last message applied

    @property
    def version(self) -> int:
        return self.graph.version if self.graph is not None else 0

    def apply(self, msg: ScoutGraph) -> ScoutGraph | None:
        """The whole graph after ``msg``; ``None`` when ``msg`` is a delta this copy cannot take (it is left as it
        was): one on a message it has not got, or one older than the copy (:meth:`stale` tells the two apart). The
        message this copy is at, sent again (a request repeated), gives the copy. A whole graph replaces the copy
        unless it is older (a lower version, made before it: one that waited in a queue while a snapshot came); a
        restarted planner's, numbered from 1 again, is newer."""
        g = self.graph
        if msg.whole:
            if self.stale(msg):
                return None
            self.graph = msg
            return msg
        if g is not None and msg.version == g.version:
            return g
        if g is None or msg.base_version != g.version or msg.base_nodes != len(g.node_ids) \
                or msg.base_edges != len(g.edges):
            return None
        n0 = msg.base_nodes
        ids = msg.node_ids
        old, new = ids < n0, ids >= n0
        poses = np.concatenate([g.poses, msg.poses[new]])
        visited = np.concatenate([g.visited, msg.visited[new]])
        gains = np.concatenate([g.gains, msg.gains[new]])
        visited[ids[old]] = msg.visited[old]
        gains[ids[old]] = msg.gains[old]
        self.graph = replace(msg, node_ids=np.arange(len(poses), dtype=np.int64), poses=poses, visited=visited,
                             gains=gains, edges=np.concatenate([g.edges, msg.edges]), base_version=0,
                             base_nodes=0, base_edges=0)
        return self.graph

    def stale(self, msg: ScoutGraph) -> bool:
        """Whether ``msg`` is older than the copy (one overtaken by a snapshot): a delta of a lower version, or a
        whole graph of a lower version made no later than the copy's last message."""
        g = self.graph
        if g is None or msg.version >= g.version:
            return False
        return not msg.whole or (msg.version > 0 and msg.run == g.run and msg.stamp_ns <= g.stamp_ns)
