"""The worker side of the method (pure): worker map T_w, G_W from G_S, connectivity repair, route extraction."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from .footprint import Footprint, FootprintMasks
from .grid import FREE, OCCUPIED, UNKNOWN, GridSpec, Window
from .route import RouteResult, extract_route
from .traversability import ClearanceField, clearance_cap_m
from .worker_graph import WorkerGraph, WorkerGraphBuilder


class WorkerValidator:
    """Holds the worker's copy of the observed map and answers "which goals are connected, and by what route"."""

    def __init__(self, spec: GridSpec, worker_footprint: Footprint, worker_start_xy, goals_xy, *,
                 heading_bins: int = 72, attach_radius_m: float, bridge_radius_m: float,
                 fine_headings: bool = False, turning_spots: bool = False):
        self.spec = spec
        self.masks = FootprintMasks(worker_footprint, spec.resolution_m, heading_bins=heading_bins)
        self.grid = np.full(spec.shape, UNKNOWN, dtype=np.int8)
        self.clearance = ClearanceField(self.grid, spec, clearance_cap_m(self.masks))
        goals = np.vstack([np.asarray(worker_start_xy, dtype=float)[:2], np.asarray(goals_xy, dtype=float)])
        self.builder = WorkerGraphBuilder(spec, self.masks, goals, attach_radius_m, bridge_radius_m,
                                          fine_headings=fine_headings)
        self.spots = turning_spots                  # the worker's own turning spots in every build, not only the last
        self._thorough = False                      # switched to the final check's build (:meth:`thorough`)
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
        if self.spots:
            node_ids, poses, edges = self.turning_spots(node_ids, poses, edges) or (node_ids, poses, edges)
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
        after build while one finds a bridge or spends its whole bridge budget, at most ``max_builds``; if that
        does not join every goal, the same with the worker's own turning spots added to the scout's viewpoints
        (:meth:`turning_spots`). During the mission the 8-direction lattice and the viewpoints alone keep decisions
        cheap (and the scout's travel as the benchmarks measured it); the verdict is the one place where a route
        missed costs the whole mission. None when the last build joins every goal, or there is nothing to add."""
        if self.last is not None and self.connected(self.last):
            return None                                  # the last build joins every goal: nothing to find
        wg = None
        if self.builder.refine():
            wg = self._builds(node_ids, poses, edges, max_builds)
            if self.connected(wg):
                return wg
        # the worker's own turning spots on the final map: a corridor seen whole can hold too few scout viewpoints
        # where the worker can turn to join its ends (viewpoints are sampled near frontiers, and a corridor seen
        # whole has none)
        spots = None if self.spots else self.turning_spots(node_ids, poses, edges)
        if spots is None:
            return wg
        spot_ids, spot_poses, spot_edges = spots
        return self._builds(spot_ids, spot_poses, spot_edges, max_builds)

    def thorough(self, node_ids: np.ndarray, poses: np.ndarray, edges: np.ndarray,
                 max_builds: int = 10) -> WorkerGraph:
        """G_W built from now on as :meth:`final_check` builds it: the bridging planner's 16 headings, the bridges
        that failed tried again, and the worker's own turning spots beside the scout's viewpoints, build after build
        while one finds a bridge, at most ``max_builds``. For a mission whose attempt budget is spent (the planner's
        ``thorough_before_giving_up``): where this build joins what the cheap one left apart, the search goes on
        with it rather than ending for the final check to join it. Asked again, the switch made, it is
        :meth:`evaluate`."""
        if self._thorough:
            return self.evaluate(node_ids, poses, edges)
        self._thorough = True
        self.builder.refine()
        self.spots = True
        return self._builds(node_ids, poses, edges, max_builds)

    def _builds(self, node_ids, poses, edges, max_builds: int) -> WorkerGraph:
        """G_W built again while a build finds a bridge or spends its whole bridge budget, at most ``max_builds``."""
        wg = self.evaluate(node_ids, poses, edges)
        for _ in range(max_builds - 1):
            spent = wg.bridge_attempts >= self.builder.max_bridges_per_build
            if self.connected(wg) or not (wg.bridges or spent):
                break
            wg = self.evaluate(node_ids, poses, edges)
        return wg

    #: Ids of turning spots: this plus the spot's flat cell index (below 2**29 for the largest grid the scenario
    #: limits allow, 25 M cells), above every G_S id and below G_W's bound of 2**30; goal vertices are negative.
    SPOT_IDS = 1 << 29
    #: At most this many turning spots (their spacing grows to keep within it).
    MAX_SPOTS = 4000

    def turning_spots(self, node_ids: np.ndarray, poses: np.ndarray,
                      edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The scout graph with the worker's own turning spots added: (ids, poses, edges), or None when the map has
        none. A spot is the observed free cell farthest from any cell not known free in each square of the worker's
        width (the medial axis of a corridor, the middle of a room), clear enough to turn on; G_W's exact check makes
        a vertex of it where the worker turns in place there. Spots are joined to each other and to the scout's
        viewpoints within 2.5 squares, and G_W checks every such edge with the swept footprint, as it checks the
        scout's. Spots lie on the observed map only, so a route through them is as sound as any other."""
        spec = self.spec
        clear = self.clearance.nonfree_m
        turn_m = min(self.masks.rotation.footprint.circumscribed_radius_m, float(clear.max(initial=0.0)))
        rows, cols = np.nonzero((clear >= turn_m) & (self.grid == FREE))
        if rows.size == 0:
            return None
        side_m = max(self.masks.footprint.inscribed_radius_m * 2, spec.resolution_m)
        free_m2 = rows.size * spec.resolution_m ** 2
        side_m = max(side_m, float(np.sqrt(free_m2 / self.MAX_SPOTS)))
        k = max(1, int(round(side_m / spec.resolution_m)))
        while True:                                           # squares over long thin bands: grow until few enough
            square = (rows // k) * (spec.cols // k + 1) + cols // k
            order = np.lexsort((-clear[rows, cols], square))  # per square, the clearest cell first
            first = order[np.r_[True, square[order][1:] != square[order][:-1]]]
            if first.size <= self.MAX_SPOTS:
                break
            k = int(math.ceil(k * math.sqrt(first.size / self.MAX_SPOTS)))
        x, y = spec.center_of(rows[first], cols[first])
        # an id per cell, the same in every build: G_W's exact turning check makes vertices of those that pass, and
        # keeps them by id
        ids = self.SPOT_IDS + (rows[first] * spec.cols + cols[first]).astype(np.int64)
        spot_poses = np.column_stack([x, y, np.zeros(x.size)])
        tree = cKDTree(spot_poses[:, :2])
        reach = 2.5 * k * spec.resolution_m
        among = tree.query_pairs(reach, output_type="ndarray")
        pairs = [ids[among]] if among.size else []
        node_ids = np.asarray(node_ids, dtype=np.int64)
        if node_ids.size:
            near = tree.sparse_distance_matrix(cKDTree(np.asarray(poses)[:, :2]), reach, output_type="ndarray")
            if near.size:
                pairs.append(np.column_stack([node_ids[near["j"]], ids[near["i"]]]))
        given = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        all_edges = np.vstack([given, *pairs]) if pairs else given
        return (np.concatenate([node_ids, ids]), np.vstack([np.asarray(poses, dtype=float).reshape(-1, 3),
                                                            spot_poses]), all_edges)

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
