"""ValidatorNode: map patches and scout graphs in; worker components and the route status out."""

from __future__ import annotations

import logging

import numpy as np

from scoutworker.protocol.bus import Bus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MapPatch, MissionSpec, RouteStatus, ScoutGraph, WorkerComponents
from scoutworker.recon.errors import ReconError
from scoutworker.recon.validator import WorkerValidator
from scoutworker.services.nodes import (
    GraphFollower,
    Lifecycle,
    MapMirror,
    RunGate,
    bridge_radius_m,
    map_grid,
    now_ns,
    robot_models,
    scenario_of,
)
from scoutworker.sim.errors import SimError

log = logging.getLogger(__name__)


class ValidatorNode:
    def __init__(self, bus: Bus, keys: MissionKeys):
        self.bus, self.keys = bus, keys
        self.validator: WorkerValidator | None = None
        self.mirror: MapMirror | None = None
        self._pending: ScoutGraph | None = None
        self.graphs: GraphFollower | None = None
        self._answered: tuple[tuple, list] | None = None   # last request (seq, map version, kind), (key, answer)s
        self.gate = RunGate(bus, "validator")
        self.lifecycle = Lifecycle(bus, keys, "validator", gate=self.gate)
        self._subs = [bus.subscribe(keys.mission, self._on_mission),
                      bus.subscribe(keys.map_patch, self.gate.wrap(self._on_patch)),
                      bus.subscribe(keys.scout_graph, self.gate.wrap(self._on_graph))]

    @property
    def has_mission(self) -> bool:
        """Whether this service runs a mission (the shell asks for one again while not)."""
        return self.validator is not None

    def _on_mission(self, key: str, spec: MissionSpec) -> None:
        if self.validator is not None:
            return
        try:
            sc = scenario_of(spec)
            models = robot_models(sc, spec.method)
            self.validator = WorkerValidator(map_grid(sc), models.worker, sc.worker_start[:2], sc.goals,
                                             heading_bins=sc.planner.heading_bins,
                                             fine_headings=sc.planner.fine_bridge_headings,
                                             turning_spots=sc.planner.turning_spots,
                                             attach_radius_m=3.0 * sc.planner.candidate_spacing_m,
                                             bridge_radius_m=bridge_radius_m(sc))
        except (SimError, ReconError, ValueError, ArithmeticError) as exc:
            log.error("cannot start the validator: %s", exc)
            return
        self.gate.take(spec)
        self.mirror = MapMirror(self.bus, self.keys, self.validator.apply_patch, self.gate)
        self.graphs = GraphFollower(self.bus, self.keys, self.gate)
        self.lifecycle.activate()

    def _on_patch(self, key: str, patch: MapPatch) -> None:
        if self.mirror is not None:
            self.mirror.on_patch(patch)
            self._serve()

    def _on_graph(self, key: str, msg: ScoutGraph) -> None:
        if self.validator is None:
            return
        graph = self.graphs.on_graph(msg)
        if graph is None or not graph.request:
            return
        last = self._answered
        if last is not None and last[0] == (graph.seq, graph.map_version, graph.request):
            # the planner asks again (its request or our answer was lost): the same answer, not a new build,
            # whose bridge budget could join more components than the first one did
            for key, msg in last[1]:
                self.bus.publish(key, msg)
            return
        repeated = self._pending is not None and self._pending.seq == graph.seq
        self._pending = graph
        if repeated and self.mirror.version < graph.map_version:
            # asked again while still waiting for the map the planner decided on: the patches we wait for
            # were lost (a link cut), and in lock-step no later patch would reveal the gap
            self.mirror.catch_up(graph.map_version)
        self._serve()

    def _serve(self) -> None:
        graph = self._pending
        if graph is None:
            return
        if self.mirror.version == 0 or graph.map_version > self.mirror.version + 1:
            # started or restarted mid-mission: the patches before now will not come again
            self.mirror.catch_up(graph.map_version)
        if self.mirror.version < graph.map_version:
            return                                   # wait for the map the planner decided on
        self._pending = None
        v = self.validator
        if graph.request == "thorough":                # the planner's attempt budget is spent
            wg = v.thorough(graph.node_ids, graph.poses, graph.edges)
        else:
            wg = v.evaluate(graph.node_ids, graph.poses, graph.edges)
        if graph.request == "final" and not v.connected(wg):
            wg = v.final_check(graph.node_ids, graph.poses, graph.edges) or wg
        labels = wg._labels()
        nodes = np.fromiter(wg.graph.nodes, dtype=np.int64, count=wg.graph.number_of_nodes())
        ids = np.sort(nodes[(nodes >= 0) & (nodes < v.SPOT_IDS)])    # G_S nodes: not goals, not turning spots
        edges = np.array(list(wg.graph.edges), dtype=np.int64).reshape(-1, 2)
        edges = edges[(edges < v.SPOT_IDS).all(axis=1)]
        edges.sort(axis=1)                                  # (u < v), rows in (u, v) order
        edges = edges[np.lexsort((edges[:, 1], edges[:, 0]))]
        components = WorkerComponents(
            mission=self.keys.name, stamp_ns=now_ns(), run=self.gate.stamp, seq=graph.seq,
            map_version=graph.map_version, node_ids=ids,
            labels=np.array([labels[i] for i in ids], dtype=np.int64), goal_labels=wg.goal_labels(), edges=edges,
            bridges=wg.bridges, all_connected=v.connected(wg),
            request="thorough" if graph.request == "thorough" else "")
        self.bus.publish(self.keys.worker_components, components)
        answer = [(self.keys.worker_components, components)]
        final = graph.request == "final"
        if final or components.all_connected:
            r = v.route(wg)
            route = r.route if r.route is not None else np.empty((0, 2))
            status = RouteStatus(
                mission=self.keys.name, stamp_ns=now_ns(), run=self.gate.stamp, seq=graph.seq, status=r.status,
                route=route,
                route_length_m=r.route_length_m, goal_indices_on_route=np.array(r.goal_indices_on_route, np.int64),
                unresolved=np.array(r.unresolved, dtype=np.int64).reshape(-1, 2), final=final)
            self.bus.publish(self.keys.worker_route, status)
            answer.append((self.keys.worker_route, status))
        self._answered = ((graph.seq, graph.map_version, graph.request), answer)
