"""A whole mission: the collector that turns the bus traffic into the result, and the in-process runner."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from scoutworker.figures.record import record_from_messages
from scoutworker.protocol.bus import Bus, InProcessBus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import (
    MissionSpec,
    MissionStatus,
    RouteStatus,
    ScoutGraph,
    WorkerComponents,
    new_run_id,
)
from scoutworker.services.nodes import GraphFollower, RunGate, now_ns
from scoutworker.sim.scenario import Scenario

log = logging.getLogger(__name__)


@dataclass
class MissionCollector:
    """Listens to status, graph, components and route; knows when the mission is over and what it gave. With
    ``run`` (the run of the MissionSpec this operator published) it hears that run only: a status of an earlier
    run under the same mission name is dropped and counted (:class:`scoutworker.services.nodes.RunGate`)."""

    bus: Bus
    keys: MissionKeys
    on_status: object = None                     # callable(MissionStatus) for progress displays
    status: MissionStatus | None = None
    route: RouteStatus | None = None
    graph: ScoutGraph | None = None
    components: WorkerComponents | None = None
    decision_ms: list[float] = field(default_factory=list)
    failed: str = ""
    run: str | None = None

    def __post_init__(self):
        self.gate = RunGate(self.bus, "operator")
        self.gate.run = self.run
        gated = self.gate.wrap
        self._graphs = GraphFollower(self.bus, self.keys, self.gate)
        self._subs = [self.bus.subscribe(self.keys.status, gated(self._on_status)),
                      self.bus.subscribe(self.keys.worker_route, gated(self._on_route)),
                      self.bus.subscribe(self.keys.scout_graph, gated(self._on_graph)),
                      self.bus.subscribe(self.keys.worker_components, gated(self._on_components))]

    def _on_status(self, key, msg: MissionStatus) -> None:
        self.status = msg
        if msg.state != "failed":
            self.decision_ms.append(msg.decision_ms)
        else:
            self.failed = msg.error_msg
        if self.on_status is not None:
            self.on_status(msg)

    def _on_route(self, key, msg: RouteStatus) -> None:
        if msg.final:
            self.route = msg

    def _on_graph(self, key, msg: ScoutGraph) -> None:
        graph = self._graphs.on_graph(msg)
        if graph is not None:
            self.graph = graph

    def _on_components(self, key, msg: WorkerComponents) -> None:
        self.components = msg

    @property
    def done(self) -> bool:
        return bool(self.failed) or (self.route is not None and self.status is not None
                                     and self.status.state == "finished")

    def result(self, scenario: Scenario, method: str, seed: int, wall_s: float) -> dict:
        """The result JSON object of DESIGN.md section 4 (field names are a public contract)."""
        st, rt = self.status, self.route
        validated = rt is not None and rt.status == "validated"
        ms = np.array(self.decision_ms) if self.decision_ms else np.zeros(1)
        return {
            "scenario": scenario.name,
            "method": method,
            "seed": seed,
            "status": "validated" if validated else "unresolved",
            "scout_distance_m": round(float(st.scout_distance_m), 6),
            "phase1_distance_m": round(float(st.phase1_distance_m), 6),
            "iterations": int(st.iterations),
            "coverage": round(float(st.coverage), 6),
            "route": rt.route.round(6).tolist() if validated else None,
            "route_length_m": round(float(rt.route_length_m), 6) if validated else None,
            "goal_indices_on_route": rt.goal_indices_on_route.tolist() if validated else [],
            "unresolved": rt.unresolved.tolist() if rt is not None else [],
            "termination": st.reason,
            "scout_path": st.scout_path.round(6).tolist(),
            "timing_ms": {"decision_p50": round(float(np.percentile(ms, 50)), 3),
                          "decision_p95": round(float(np.percentile(ms, 95)), 3),
                          "total_wall": round(wall_s * 1e3, 1)},
        }


class MissionFailed(RuntimeError):
    """A service reported that it could not run the mission (an internal failure, not a user error)."""


def mission_spec(scenario: Scenario, keys: MissionKeys, *, method: str, seed: int, start_index: int) -> MissionSpec:
    """A MissionSpec of a new run (:func:`scoutworker.protocol.messages.new_run_id`)."""
    scenario.scout_start(start_index)                            # ScenarioError when out of range
    return MissionSpec(mission=keys.name, stamp_ns=now_ns(), run=new_run_id(), seed=seed, method=method,
                       scout_start_index=start_index, scenario=scenario.to_dict())


@dataclass
class MissionRun:
    result: dict
    collector: MissionCollector
    nodes: dict
    bus: Bus
    start_index: int = 0                    # the scout start the mission ran from (multi-start scenarios)


def mission_nodes() -> dict:
    """The node classes of a mission's services, by service name."""
    from scoutworker.services.bridge.node import BridgeNode
    from scoutworker.services.mapper.node import MapperNode
    from scoutworker.services.planner.node import PlannerNode
    from scoutworker.services.validator.node import ValidatorNode
    return {"bridge": BridgeNode, "mapper": MapperNode, "planner": PlannerNode, "validator": ValidatorNode}


class VirtualClock:
    """Seconds of a simulated clock that moves only when told to (a streaming bridge in one process)."""

    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def run_mission(scenario: Scenario, *, method: str = "ours", seed: int = 0, start_index: int = 0,
                on_status=None, mission: str = "default", max_messages: int = 2_000_000, tap=None,
                streaming: tuple[float, float] | None = None) -> MissionRun:
    """Run bridge, mapper, planner and validator nodes on the in-process bus until the mission ends. ``tap(bus,
    spec)``, if given, returns a callback subscribed to every key of the mission before it starts (a recorder, a
    fault injector).

    ``streaming`` = (scan rate [Hz], speed [m/s]) runs the bridge in its streaming mode on a virtual clock: the
    clock moves to the next scan only once every service is done with the messages so far, so decisions take
    no time on it, and the run is reproducible (over Zenoh the clock is the wall's)."""
    keys = MissionKeys(mission)
    bus = InProcessBus()
    clock = VirtualClock()
    mode = {} if streaming is None else dict(mode="streaming", scan_rate_hz=streaming[0], speed_m_s=streaming[1],
                                             clock=clock)
    nodes = {name: cls(bus, keys, **(mode if name == "bridge" else {})) for name, cls in mission_nodes().items()}
    spec = mission_spec(scenario, keys, method=method, seed=seed, start_index=start_index)
    collector = MissionCollector(bus, keys, on_status=on_status, run=spec.run)
    if tap is not None:
        bus.subscribe(keys.all, tap(bus, spec))
    t0 = time.perf_counter()
    bus.publish(keys.mission, spec)
    handled = bus.spin(max_messages)
    bridge = nodes["bridge"]
    while streaming is not None and bridge.started and not (bridge.finished or collector.done) \
            and handled < max_messages:
        clock.now_s += max(0.0, bridge.next_tick_s())     # to the next scan: every service is idle
        bridge.tick()
        handled += bus.spin(max_messages - handled)
    wall = time.perf_counter() - t0
    if collector.failed:
        raise MissionFailed(collector.failed)
    if not collector.done:
        raise MissionFailed("the mission stopped without a final route status (a service dropped out)")
    return MissionRun(collector.result(scenario, method, seed, wall), collector, nodes, bus, start_index)


def figure_record(run: MissionRun, scenario: Scenario) -> dict:
    """The data of the mission picture (scoutworker.figures.mission.draw_mission) from a finished in-process run: the
    fields its messages give (:func:`scoutworker.figures.record.record_from_messages`, as for a recording), and
    what only the process holds: the planner's map, the path the scout drove (through the G_S waypoints, not the
    straight joins of its viewpoints), the preferred route and the region a proof closed."""
    planner = run.nodes["planner"].planner
    world = scenario.world
    c = run.collector
    record = {
        "scenario": scenario.name, "method": run.result["method"],
        "truth": {"obstacles": world.obstacles, "resolution_m": world.resolution_m,
                  "origin_xy_m": tuple(world.origin_xy_m)},
        "map": {"cells": planner.grid, "resolution_m": planner.spec.resolution_m,
                "origin_xy_m": planner.spec.origin_xy_m},
        "scout_start": scenario.scout_start(run.start_index),
        "worker_start": scenario.worker_start, "goals": np.array(scenario.goals),
        **record_from_messages(c.graph, c.components, c.route, c.status),
        "preferred_route": planner.route_xy,
        "closed_region": _closed_region(planner),
    }
    record["scout_path"] = np.array(run.nodes["bridge"].sim.path_xy)
    return record


def _closed_region(planner) -> dict | None:
    """The region of the first goal of the first proven pair (the one the worker cannot leave), or None."""
    if planner.proof_labels is None or not planner.proven_pairs:
        return None
    i = planner.proven_pairs[0][0]
    x, y = planner.goals_xy[i]
    r, c = planner.spec.cell_of(x, y)
    label = planner.proof_labels[r, c] if planner.spec.in_bounds(r, c) else 0
    if label == 0:
        return None
    return {"mask": planner.proof_labels == label}
