"""What every service derives from the mission: the scenario, the map grid, robot models and the method."""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from scoutworker.protocol.messages import MissionSpec, NodeState
from scoutworker.recon.config import PAPER_VARIANT, PlannerConfig
from scoutworker.recon.grid import GridSpec
from scoutworker.recon.methods import METHODS  # re-exported: the one list of methods
from scoutworker.services import MISSION_SERVICES  # noqa: F401  (re-exported: the services of a mission)
from scoutworker.sim.errors import ScenarioError
from scoutworker.sim.scenario import Scenario, scenario_from_dict
from scoutworker.sim.world import footprint_of

if TYPE_CHECKING:
    from scoutworker.protocol.bus import Bus
    from scoutworker.protocol.keys import MissionKeys
    from scoutworker.protocol.messages import ScoutGraph
    from scoutworker.recon.scout_graph import SensorModel


def now_ns() -> int:
    """Wall-clock stamp [ns] for message headers."""
    return time.time_ns()


def scenario_of(spec: MissionSpec) -> Scenario:
    """The scenario carried by a MissionSpec (map paths in it are absolute), with the spec's method and scout
    start checked too: every service refuses the same MissionSpecs, for the same reason, so none is left
    holding a mission the others refused. Raises ScenarioError."""
    label = str(spec.scenario.get("name", "mission"))[:64]
    scenario = scenario_from_dict(spec.scenario, Path("/"), label)
    if spec.method not in METHODS:
        raise ScenarioError(label, "method", f"unknown method {spec.method[:64]!r}; valid: {', '.join(METHODS)}")
    scenario.scout_start(spec.scout_start_index)
    return scenario


def map_grid(scenario: Scenario) -> GridSpec:
    """The mapper's grid: the world's extent at the scenario's ``map_resolution`` (origin at the world's)."""
    world = scenario.world
    res = scenario.map_resolution_m
    width, height = world.size_m
    rows = int(math.ceil(height / res - 1e-9))
    cols = int(math.ceil(width / res - 1e-9))
    return GridSpec(rows, cols, res, tuple(world.origin_xy_m))


def sensor_model(scenario: Scenario) -> SensorModel:
    from scoutworker.recon.scout_graph import SensorModel  # the planner's; the bridge and the mapper need none

    s = scenario.sensor
    return SensorModel(s.range_m, s.fov_rad, s.beams)


def planner_config(scenario: Scenario, method: str) -> PlannerConfig:
    """PlannerConfig from the scenario's planner block; ``full`` exploration skips the route phases' Phase 2."""
    # the scenario's planner block (sim) and the core's config share their field names; the core cannot import sim
    shared = ({f.name for f in dataclasses.fields(PlannerConfig)}
              & {f.name for f in dataclasses.fields(scenario.planner)})
    config = PlannerConfig(**{name: getattr(scenario.planner, name) for name in sorted(shared)})
    if scenario.planner.variant == "paper" or _method(method).paper_variant:
        config = dataclasses.replace(config, **PAPER_VARIANT)
    return config


def _method(name: str):
    from scoutworker.recon.baselines import method_of  # its error for an unknown name

    return method_of(name)


def bridge_radius_m(scenario: Scenario) -> float:
    """How far apart two worker components may be for the validator to try a bridge [m] (0 = 2 x sensor range)."""
    from scoutworker.recon.planner import bridging_reach_m  # the planner, imported only by who plans

    return bridging_reach_m(scenario.planner.bridge_radius_m, scenario.sensor.range_m)


@dataclass(frozen=True)
class RobotModels:
    """The footprints a method plans with: worker-as-scout gives the explorer the worker's footprint."""

    scout: object
    worker: object


def explorer_footprint(scenario: Scenario, method: str):
    """The footprint block of the robot that explores: the worker's for worker-as-scout, else the scout's."""
    return scenario.worker_footprint if _method(method).worker_explores else scenario.scout_footprint


def robot_models(scenario: Scenario, method: str) -> RobotModels:
    return RobotModels(footprint_of(explorer_footprint(scenario, method)), footprint_of(scenario.worker_footprint))


class RunGate:
    """The run a node serves (the ``run`` of the MissionSpec it took) and the check of what it is handed.

    A message of another run under the same mission name (a process of an earlier launch still publishing, a
    recording played back) is dropped and counted in the bus's ``stats.stale``, with a warning the first time on
    each key. Until the node takes a mission everything passes: a node without one ignores it anyway.
    """

    def __init__(self, bus, service: str):
        self.bus, self.service = bus, service
        self.run: str | None = None
        self._warned: set[str] = set()

    def take(self, spec: MissionSpec) -> None:
        """The node runs ``spec`` from now on."""
        self.run = spec.run

    def release(self) -> None:
        """The node is ready for another mission (its MissionSpec was refused)."""
        self.run = None

    def admit(self, key: str, msg) -> bool:
        """True when ``msg`` belongs to the run served (or none is yet); else drop it and count it."""
        if self.run is None or msg.run == self.run:
            return True
        self.bus.stats.record_stale(key)
        if key not in self._warned:
            self._warned.add(key)
            logging.getLogger(f"scoutworker.services.{self.service}").warning(
                "dropping messages on %s of another run (%r; this one is %r): an earlier launch of mission %r still "
                "publishing, or a recording played back; counted as stale",
                key, msg.run[:32], self.run, msg.mission[:64])
        return False

    def wrap(self, callback):
        """``callback(key, msg)`` called only for messages :meth:`admit` lets through."""
        def gated(key, msg):
            if self.admit(key, msg):
                callback(key, msg)
        return gated

    @property
    def stamp(self) -> str:
        """The ``run`` field of what the node publishes."""
        return self.run or ""


class MapMirror:
    """A service's copy of the mapper's grid, kept by applying patches in version order.

    A gap in versions (a lost or late patch, a late join) is repaired by asking the mapper for a snapshot.
    """

    def __init__(self, bus, keys, apply, gate: RunGate | None = None):
        self.bus, self.keys = bus, keys
        self._apply = apply               # apply(row0, col0, cells) -> Window
        self._gate = gate                 # a snapshot of another run is not this map
        self.version = 0

    def on_patch(self, patch):
        """Apply a patch; returns the changed window, or None when it was stale."""
        if patch.version <= self.version:
            return None
        if patch.version != self.version + 1:
            win = self.catch_up(patch.version)
            if win is not None:
                return win
        self.version = patch.version
        return self._apply(patch.row0, patch.col0, patch.cells)

    def catch_up(self, version: int):
        """Bring the copy to ``version`` or later from the mapper's snapshot; returns the changed window (the whole
        map), or None when the copy is that recent already or no snapshot that recent answered."""
        from scoutworker.recon.grid import Window
        if version <= self.version:
            return None
        snap = self.bus.get(self.keys.map_snapshot)
        if snap is None or snap.version < version or (self._gate is not None
                                                        and not self._gate.admit(self.keys.map_snapshot, snap)):
            return None
        self.version = snap.version
        self._apply(0, 0, snap.cells)
        return Window(0, 0, snap.cells.shape[0], snap.cells.shape[1])


class GraphFollower:
    """A service's copy of the planner's scout graph, kept from its whole graphs and deltas
    (:class:`~scoutworker.protocol.graphs.ScoutGraphMirror`); a delta on a message it never got (a late join, a
    restart, a lost message) is repaired by asking the planner for a snapshot."""

    def __init__(self, bus: Bus, keys: MissionKeys, gate: RunGate | None = None):
        from scoutworker.protocol.graphs import ScoutGraphMirror
        self.bus, self.keys, self._gate = bus, keys, gate
        self.mirror = ScoutGraphMirror()

    def on_graph(self, msg: ScoutGraph) -> ScoutGraph | None:
        """The whole graph after ``msg``, or None: a stale delta, or a gap no snapshot as recent repaired."""
        graph = self.mirror.apply(msg)
        if graph is not None or self.mirror.stale(msg):
            return graph
        snap = self.bus.get(self.keys.scout_graph_snapshot)
        if snap is None or not snap.whole or snap.version < msg.version or (
                self._gate is not None and not self._gate.admit(self.keys.scout_graph_snapshot, snap)):
            logging.getLogger(__name__).warning(
                "scout graph %d is a delta on %d, which this service has not got, and no snapshot as recent "
                "answered: waiting for the next", msg.version, msg.base_version)
            return None
        return self.mirror.apply(snap)


class Lifecycle:
    """A service's :class:`NodeState` for the mission, as ROS 2 lifecycle nodes report theirs.

    :meth:`activate` publishes ``active`` once the service has built everything the mission needs; after that
    every ``waiting`` from a bridge is answered by publishing it again, so a bridge that started late (or
    restarted) still learns which services are up.
    """

    def __init__(self, bus, keys, service: str, on_state=None, gate: RunGate | None = None):
        self.bus, self.keys, self.service = bus, keys, service
        self.active = False
        self._on_other = on_state                    # on_state(NodeState): the node hears the other services
        self.gate = gate if gate is not None else RunGate(bus, service)
        self._sub = bus.subscribe(keys.node_state, self.gate.wrap(self._on_state))

    def activate(self) -> None:
        self.active = True
        self._publish()

    def _on_state(self, key: str, msg: NodeState) -> None:
        if self.active and msg.state == "waiting":
            self._publish()
        if self._on_other is not None and msg.service != self.service:
            self._on_other(msg)

    def _publish(self) -> None:
        self.bus.publish(self.keys.node_state, NodeState(mission=self.keys.name, stamp_ns=now_ns(), run=self.gate.stamp,
                                                         service=self.service, state="active"))
