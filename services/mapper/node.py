"""MapperNode: scans in, patches of the changed window out; answers snapshot queries for late joiners."""

from __future__ import annotations

import logging
import math

import numpy as np

from scoutworker.protocol.bus import Bus
from scoutworker.protocol.codec import encode
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MapPatch, MapSnapshot, MissionSpec, ScoutScan
from scoutworker.recon.grid import FREE, UNKNOWN, Window
from scoutworker.recon.mapping import integrate_scan
from scoutworker.services.nodes import (
    Lifecycle,
    RunGate,
    explorer_footprint,
    map_grid,
    now_ns,
    scenario_of,
    sensor_model,
)
from scoutworker.sim.errors import SimError
from scoutworker.sim.world import footprint_of

log = logging.getLogger(__name__)


def whole_cells_mask(world_resolution_m: float, spec) -> np.ndarray | bool:
    """The map cells that do not lie inside one world cell (the world's grid and the map's share their origin):
    there the whole-cell rule applies (``integrate_scan``). False when every map cell lies inside one."""
    if not whole_cells_needed(world_resolution_m, spec.resolution_m):
        return False

    def straddles(n: int) -> np.ndarray:
        edges = np.arange(n + 1) * spec.resolution_m / world_resolution_m
        return np.floor(edges[:-1] + 1e-9) != np.floor(edges[1:] - 1e-9)

    return straddles(spec.rows)[:, None] | straddles(spec.cols)[None, :]


def whole_cells_needed(world_resolution_m: float, map_resolution_m: float) -> bool:
    """True unless every map cell lies inside one world cell (the world's resolution a whole multiple of the
    map's, same origin): only then does a beam through part of a cell tell the state of all of it."""
    ratio = world_resolution_m / map_resolution_m
    return abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1


def free_range_m(least_obstacle_m: float, sensor) -> float:
    """How far a beam may mark cells free [m]: out to where neighbouring beams lie ``least_obstacle_m`` apart, so
    that no obstacle that size can pass between them unseen (the world's cell, in the simulator)."""
    spacing_rad = sensor.fov_rad / max(1, sensor.beams - (0 if sensor.fov_rad >= 2 * math.pi - 1e-9 else 1))
    return least_obstacle_m / spacing_rad if spacing_rad > 0 else float("inf")


class MapperNode:
    def __init__(self, bus: Bus, keys: MissionKeys):
        self.bus, self.keys = bus, keys
        self.spec = None
        self.grid: np.ndarray | None = None
        self.whole_cells = True
        self.free_range_m = float("inf")
        self.version = 0
        self._last_seq = -1                # the mark of the last scan integrated
        self.integrated = 0                # scans integrated in this mission
        self.missed = 0                    # streaming: frames that never arrived
        self._last_patch: MapPatch | None = None
        self.gate = RunGate(bus, "mapper")
        self.lifecycle = Lifecycle(bus, keys, "mapper", gate=self.gate)
        self._subs = [bus.subscribe(keys.mission, self._on_mission),
                      bus.subscribe(keys.scan, self.gate.wrap(self._on_scan)),
                      bus.declare_queryable(keys.map_snapshot, self.snapshot)]

    @property
    def has_mission(self) -> bool:
        """Whether this service runs a mission (the shell asks for one again while not)."""
        return self.grid is not None

    def _on_mission(self, key: str, spec: MissionSpec) -> None:
        if self.grid is not None:
            return
        try:
            scenario = scenario_of(spec)
            self.spec = map_grid(scenario)
        except (SimError, ArithmeticError) as exc:
            log.error("cannot read the mission: %s", exc)
            return
        self.gate.take(spec)
        self.grid = np.full(self.spec.shape, UNKNOWN, dtype=np.int8)
        self.whole_cells = whole_cells_mask(scenario.world.resolution_m, self.spec)
        self.body_radius_m = footprint_of(explorer_footprint(scenario, spec.method)).inscribed_radius_m
        self.free_range_m = free_range_m(scenario.world.resolution_m, scenario.sensor)
        self._warm_up(sensor_model(scenario))
        self.lifecycle.activate()

    def _warm_up(self, sensor) -> None:
        """Run the scan path once on a scratch grid before going active: the first integration and encoding of
        a process pay one-off costs (allocator growth, first calls) that would otherwise land on scan 0."""
        angles = np.linspace(-np.pi, np.pi, sensor.beams, endpoint=False)
        scratch = np.full(self.spec.shape, UNKNOWN, dtype=np.int8)
        x, y = self.spec.center_of(self.spec.rows // 2, self.spec.cols // 2)
        for _ in range(3):
            win = integrate_scan(scratch, self.spec, (float(x), float(y), 0.0), angles,
                                 np.full(sensor.beams, np.inf), sensor.range_m)
            encode(self._patch(scratch, win, 0))

    def _on_scan(self, key: str, scan: ScoutScan) -> None:
        """Integrate every new scan (``mark``: its seq in lock-step, its frame when streaming), in order."""
        if self.grid is None or scan.mark < self._last_seq:
            return
        if scan.mark == self._last_seq:
            # the bridge sends a scan again when its goal is overdue: the patch of it may have been lost
            if self._last_patch is not None:
                self.bus.publish(self.keys.map_patch, self._last_patch)
            return
        if scan.frame >= 0 and self._last_seq >= 0 and scan.mark != self._last_seq + 1:
            self.missed += scan.mark - self._last_seq - 1
            log.warning("scans %d to %d never arrived (%d missed in this run)", self._last_seq + 1, scan.mark - 1,
                        self.missed)
        self._last_seq = scan.mark
        self.integrated += 1
        win = integrate_scan(self.grid, self.spec, scan.sensor_pose, scan.angles_rad.astype(float),
                             scan.ranges_m.astype(float), scan.range_max_m, whole_cells=self.whole_cells,
                             free_range_m=self.free_range_m)
        if scan.frame >= 0:
            win = self._clear_body(scan.pose, win)
        self.version += 1
        self._last_patch = self._patch(self.grid, win, scan.seq, scan.frame)
        self.bus.publish(self.keys.map_patch, self._last_patch)

    def _clear_body(self, pose, win):
        """A streaming robot's own body is free: the unknown cells wholly within the explorer's inscribed radius
        of its base (a lidar never sees under the robot, and off the base it may never see there at all;
        costmaps clear the footprint the same way). Returns the window grown to hold them."""
        r = self.body_radius_m
        spec = self.spec
        r0, c0 = (int(v) for v in spec.cell_of(pose[0] - r, pose[1] - r))
        r1, c1 = (int(v) for v in spec.cell_of(pose[0] + r, pose[1] + r))
        r0, c0, r1, c1 = max(0, r0), max(0, c0), min(spec.rows, r1 + 1), min(spec.cols, c1 + 1)
        if r0 >= r1 or c0 >= c1:
            return win
        rows, cols = np.mgrid[r0:r1, c0:c1]
        x, y = spec.center_of(rows, cols)
        block = self.grid[r0:r1, c0:c1]
        inside = np.hypot(x - pose[0], y - pose[1]) + spec.resolution_m / math.sqrt(2) <= r   # the whole cell
        block[inside & (block == UNKNOWN)] = FREE
        return win.union(Window(r0, c0, r1, c1))

    def _patch(self, grid: np.ndarray, win, seq: int, frame: int = -1) -> MapPatch:
        return MapPatch(mission=self.keys.name, stamp_ns=now_ns(), run=self.gate.stamp, seq=seq, version=self.version,
                        row0=win.row0, col0=win.col0, cells=grid[win.slices].copy(), rows=self.spec.rows,
                        cols=self.spec.cols, resolution_m=self.spec.resolution_m, origin_xy_m=self.spec.origin_xy_m,
                        frame=frame)

    def snapshot(self) -> MapSnapshot | None:
        if self.grid is None:
            return None
        return MapSnapshot(mission=self.keys.name, stamp_ns=now_ns(), run=self.gate.stamp, version=self.version,
                           cells=self.grid.copy(),
                           resolution_m=self.spec.resolution_m, origin_xy_m=self.spec.origin_xy_m)
