"""The worker side of the method (pure): worker map T_w, G_W from G_S, connectivity repair, route extraction."""

from __future__ import annotations

import numpy as np

from .footprint import Footprint, FootprintMasks
from .grid import FREE, OCCUPIED, UNKNOWN, GridSpec, Window
from .route import RouteResult, extract_route
from .traversability import ClearanceField, clearance_cap_m
from .worker_graph import WorkerGraph, WorkerGraphBuilder


class WorkerValidator:
    """Holds the worker's copy of the observed map and answers "which goals are connected, and by what route"."""

    def __init__(self, spec: GridSpec, worker_footprint: Footprint, worker_start_xy, goals_xy, *,
                 heading_bins: int = 72, attach_radius_m: float, bridge_radius_m: float,
                 fine_headings: bool = False):
        self.spec = spec
        self.masks = FootprintMasks(worker_footprint, spec.resolution_m, heading_bins=heading_bins)
        self.grid = np.full(spec.shape, UNKNOWN, dtype=np.int8)
        self.clearance = ClearanceField(self.grid, spec, clearance_cap_m(self.masks))
        goals = np.vstack([np.asarray(worker_start_xy, dtype=float)[:2], np.asarray(goals_xy, dtype=float)])
        self.builder = WorkerGraphBuilder(spec, self.masks, goals, attach_radius_m, bridge_radius_m,
                                          fine_headings=fine_headings)
        self.last: WorkerGraph | None = None
        self._routed: tuple[WorkerGraph, RouteResult] | None = None

    def apply_patch(self, row0: int, col0: int, cells: np.ndarray) -> Window:
        win = Window(row0, col0, row0 + cells.shape[0], col0 + cells.shape[1])
        r, c = np.nonzero((cells == OCCUPIED) & (self.grid[win.slices] == FREE))
        self.grid[win.slices] = cells
        self._routed = None
        self.builder.forget_free(r + row0, c + col0)
        self.clearance.update(self.grid, win)
        return win

    def evaluate(self, node_ids: np.ndarray, poses: np.ndarray, edges: np.ndarray) -> WorkerGraph:
        """G_W for the scout graph (ids, poses (n, 3), edges (e, 2) of ids) on the current worker map."""
        order = np.argsort(node_ids)
        ids, poses = node_ids[order], poses[order]
        wg = self.builder.build(self.grid, self.clearance, ids, poses, edges)
        if wg.all_goals_connected():
            blocked = self.route(wg).blocked_turns
            if blocked:
                # G_W joins every goal, but the worker cannot turn at these from the heading its route arrives
                # with to the one it leaves with: to the planner they are not worker vertices yet
                wg.goal_ok[blocked] = False
        self.last = wg
        return wg

    def connected(self, wg: WorkerGraph | None = None) -> bool:
        """Every goal joined in order by a route that passes the exact swept check (G_W joining them all is not
        enough: see :func:`scoutworker.recon.route.extract_route`)."""
        wg = wg if wg is not None else self.last
        return wg is not None and wg.all_goals_connected() and self.route(wg).status == "validated"

    def final_check(self, node_ids: np.ndarray, poses: np.ndarray, edges: np.ndarray,
                    max_builds: int = 10) -> WorkerGraph | None:
        """Before goals are reported unconnected at the end of a mission: G_W again with the bridging planner's 16
        headings and every failed bridge tried again on the final map (:meth:`WorkerGraphBuilder.refine`), build
        after build while one finds a bridge or spends its whole bridge budget, at most ``max_builds``. During the
        mission the 8-direction lattice alone keeps decisions cheap (and the scout's travel as the benchmarks
        measured it); the verdict is the one place where a route missed costs the whole mission. None when there
        is nothing to refine (the 16 headings on throughout and no failed bridge)."""
        if not self.builder.refine():
            return None
        wg = self.evaluate(node_ids, poses, edges)
        for _ in range(max_builds - 1):
            spent = wg.bridge_attempts >= self.builder.max_bridges_per_build
            if self.connected(wg) or not (wg.bridges or spent):
                break
            wg = self.evaluate(node_ids, poses, edges)
        return wg

    def route(self, wg: WorkerGraph | None = None) -> RouteResult:
        wg = wg if wg is not None else self.last
        if wg is None:
            m = len(self.builder.goals_xy)
            return RouteResult("unresolved", None, 0.0, [], [(i, i + 1) for i in range(m - 1)])
        held = self._routed
        if held is not None and held[0] is wg:          # the same build on the same map
            return held[1]
        result = extract_route(wg, self.grid, self.spec, self.masks, self.clearance)
        self._routed = (wg, result)
        return result
