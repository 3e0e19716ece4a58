"""The clairvoyant reference of the real-map suite: what a scout that knew the map would have to drive.

On the ground truth (never the planner's code): the shortest worker route through the ordered goals on the
drive lattice of :mod:`scoutworker.sim.oracle`, the cells its swept footprint covers (the corridor a validator needs
seen free), a greedy cover of those cells by scout viewpoints (scout-reachable lattice cells, a sensor of the
scenario's range, line of sight through free cells, the full circle: a sectored sensor can turn in place), and
a nearest-first tour of them from the scout's start along the scout's lattice. The tour's length is the
reference D_term: no method that must see the route's corridor can need much less, so D_term / clairvoyant
says how far from the limit a method is. Heuristic (set cover and tour are greedy), so it is an estimate of
the limit, not a bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .collision import CellGrid, footprint_polygon
from .oracle import DriveGraph, drive_graph

#: Sensor rays per viewpoint when scoring what it sees.
RAYS = 180


@dataclass(frozen=True)
class Clairvoyant:
    """``route_xy`` the shortest worker route (None when the lattice has none), ``viewpoints_xy`` the cover,
    ``tour_m`` the scout's tour length [m] (None without a route or when the scout cannot reach the cover)."""

    route_xy: np.ndarray | None
    viewpoints_xy: np.ndarray
    tour_m: float | None


def _shortest_route(graph: DriveGraph, points_xy) -> np.ndarray | None:
    """Shortest lattice path through the points in order, as (n, 2) cell centres; None when disconnected."""
    nd, rows, cols = graph.free.shape
    n = rows * cols
    cells = [graph.cell_of(x, y) for x, y in points_xy]
    path_states: list[int] = []
    source = [d * n + cells[0][0] * cols + cells[0][1] for d in range(nd) if graph.free[d, cells[0][0], cells[0][1]]]
    for target_cell in cells[1:]:
        if not source:
            return None
        dist, pred, src = dijkstra(graph.adjacency, directed=True, indices=source, return_predecessors=True,
                                   min_only=True)
        targets = np.array([d * n + target_cell[0] * cols + target_cell[1] for d in range(nd)])
        best = targets[np.argmin(dist[targets])]
        if not np.isfinite(dist[best]):
            return None
        leg = [int(best)]
        while pred[leg[-1]] >= 0:
            leg.append(int(pred[leg[-1]]))
        leg.reverse()
        path_states += leg if not path_states else leg[1:]
        source = [int(best)]
    flat = np.array(path_states) % n
    r, c = np.divmod(flat, cols)
    xy = np.column_stack([graph.origin_xy_m[0] + (c + 0.5) * graph.spacing_m,
                          graph.origin_xy_m[1] + (r + 0.5) * graph.spacing_m])
    keep = np.r_[True, np.any(np.diff(xy, axis=0) != 0, axis=1)]
    return xy[keep]


def corridor_cells(grid: CellGrid, footprint, route_xy: np.ndarray) -> np.ndarray:
    """Flat indices of the world cells the worker footprint covers along the route (poses every half cell)."""
    polygon = footprint_polygon(footprint)
    res = grid.resolution_m
    seg = np.diff(route_xy, axis=0)
    length = np.hypot(*seg.T)
    # sample footprint points densely: a grid over the body at half a cell
    lo, hi = polygon.min(axis=0), polygon.max(axis=0)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1e-9, res / 2), np.arange(lo[1], hi[1] + 1e-9, res / 2))
    body = np.column_stack([gx.ravel(), gy.ravel()])
    if footprint.kind == "disk":
        body = body[np.hypot(*body.T) <= footprint.radius_m]
    rows, cols = grid.obstacles.shape
    # every pose along the route, half a cell apart, heading along its segment; each pose places the body points
    steps = np.maximum(1, np.ceil(length / (res / 2)).astype(int))
    k = np.repeat(np.arange(len(seg)), steps + 1)
    t = np.concatenate([np.linspace(0.0, 1.0, n + 1) for n in steps])
    xy = route_xy[k] + t[:, None] * seg[k]
    yaw = np.arctan2(seg[k, 1], seg[k, 0])
    cos, sin = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    px = xy[:, :1] + cos * body[None, :, 0] - sin * body[None, :, 1]
    py = xy[:, 1:] + sin * body[None, :, 0] + cos * body[None, :, 1]
    c = np.floor((px - grid.origin_xy_m[0]) / res).astype(np.int64)
    r = np.floor((py - grid.origin_xy_m[1]) / res).astype(np.int64)
    ok = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    return np.unique(r[ok] * cols + c[ok])


def _seen_from(grid: CellGrid, x: float, y: float, range_m: float) -> np.ndarray:
    """Flat indices of the world cells a full-circle sensor at (x, y) sees (rays stop at the first obstacle)."""
    res = grid.resolution_m
    rows, cols = grid.obstacles.shape
    a = 2 * math.pi * np.arange(RAYS) / RAYS
    t = np.arange(0.0, range_m, res / 2)
    px = x + np.cos(a)[:, None] * t[None, :]
    py = y + np.sin(a)[:, None] * t[None, :]
    c = np.floor((px - grid.origin_xy_m[0]) / res).astype(int)
    r = np.floor((py - grid.origin_xy_m[1]) / res).astype(int)
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    blocked = ~inside | grid.obstacles[np.clip(r, 0, rows - 1), np.clip(c, 0, cols - 1)]
    first = np.where(blocked.any(axis=1), blocked.argmax(axis=1), t.size)
    visible = np.arange(t.size)[None, :] <= first[:, None]
    visible &= inside
    return np.unique(r[visible] * cols + c[visible])


def clairvoyant(grid: CellGrid, worker, scout, scout_start_xy, points_xy, sensor_range_m: float, *,
                worker_factor: int = 1, scout_factor: int = 1, candidates: int = 400,
                rng: np.random.Generator | None = None) -> Clairvoyant:
    """The clairvoyant reference for one case (see the module docstring)."""
    rng = np.random.default_rng(0) if rng is None else rng
    wgraph = drive_graph(grid, worker, factor=worker_factor)
    route = _shortest_route(wgraph, points_xy)
    if route is None:
        return Clairvoyant(None, np.empty((0, 2)), None)
    need = corridor_cells(grid, worker, route)
    need = need[~grid.obstacles.reshape(-1)[need]]
    sgraph = drive_graph(grid, scout, factor=scout_factor)
    # candidate viewpoints: scout-reachable lattice cells near the corridor
    nd, rows, cols = sgraph.free.shape
    start_cell = sgraph.cell_of(*scout_start_xy)
    n = rows * cols
    sources = [d * n + start_cell[0] * cols + start_cell[1] for d in range(nd)
               if sgraph.free[d, start_cell[0], start_cell[1]]]
    dist_all = dijkstra(sgraph.adjacency, directed=True, indices=sources, min_only=True)
    reach = np.isfinite(dist_all.reshape(nd, n)).any(axis=0)
    res = grid.resolution_m
    nr, nc = np.divmod(need, grid.obstacles.shape[1])
    need_xy = np.column_stack([grid.origin_xy_m[0] + (nc + 0.5) * res, grid.origin_xy_m[1] + (nr + 0.5) * res])
    cells = np.flatnonzero(reach)
    cr, cc = np.divmod(cells, cols)
    cand_xy = np.column_stack([sgraph.origin_xy_m[0] + (cc + 0.5) * sgraph.spacing_m,
                               sgraph.origin_xy_m[1] + (cr + 0.5) * sgraph.spacing_m])
    near = np.isfinite(cKDTree(need_xy).query(cand_xy, distance_upper_bound=sensor_range_m)[0])
    cand_xy = cand_xy[near]
    if cand_xy.shape[0] > candidates:
        cand_xy = cand_xy[rng.choice(cand_xy.shape[0], size=candidates, replace=False)]
    seen = [np.intersect1d(_seen_from(grid, x, y, sensor_range_m), need, assume_unique=True) for x, y in cand_xy]
    # greedy set cover of the corridor: candidates x needed cells, the next pick sees most of what is left
    owner = np.repeat(np.arange(len(seen)), [v.size for v in seen])
    col = np.searchsorted(need, np.concatenate(seen)) if seen else np.empty(0, dtype=np.int64)
    sees = csr_matrix((np.ones(col.size), (owner, col)), shape=(len(seen), need.size))
    left = np.ones(need.size)
    chosen = []
    while left.any():
        gain = sees @ left
        best = int(np.argmax(gain))
        if gain[best] == 0:
            break
        chosen.append(best)
        left[sees[best].indices] = 0.0
    views = cand_xy[chosen]
    if not chosen:
        return Clairvoyant(route, views, 0.0)
    # nearest-first tour along the scout lattice from the start
    view_states = []
    for x, y in views:
        r, c = sgraph.cell_of(x, y)
        view_states.append([d * n + r * cols + c for d in range(nd) if sgraph.free[d, r, c]])
    here, total, todo = sources, 0.0, list(range(len(views)))
    while todo:
        dist = dijkstra(sgraph.adjacency, directed=True, indices=here, min_only=True)
        costs = [min(dist[s] for s in view_states[i]) if view_states[i] else np.inf for i in todo]
        k = int(np.argmin(costs))
        if not np.isfinite(costs[k]):
            return Clairvoyant(route, views, None)
        total += float(costs[k])
        here = view_states[todo[k]]
        todo.pop(k)
    return Clairvoyant(route, views, total)
