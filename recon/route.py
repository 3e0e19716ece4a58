"""Route extraction: the minimum-cost ordered-goal worker path on G_W, certified by the exact swept check."""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np

from .footprint import FootprintMasks
from .grid import GridSpec
from .traversability import T_FREE, ClearanceField, path_sweep_state
from .worker_graph import WorkerGraph, goal_vertex


@dataclass(frozen=True)
class RouteResult:
    """``status`` "validated" with ``route`` (n, 2) [m] from the worker start through every goal in order, or
    "unresolved" with ``route`` None and the goal pairs (i, i+1) that could not be validated (0 = worker start)."""

    status: str
    route: np.ndarray | None
    route_length_m: float
    goal_indices_on_route: list[int]
    unresolved: list[tuple[int, int]]


def certify(grid: np.ndarray, spec: GridSpec, masks: FootprintMasks, route_xy: np.ndarray,
            clearance: ClearanceField | None = None) -> bool:
    """True when every pose of the worker swept along the route, turns in place included, covers only free cells."""
    segs, turns = path_sweep_state(grid, spec, masks, route_xy, clearance)
    return bool((segs == T_FREE).all() and (turns == T_FREE).all())


def extract_route(wg: WorkerGraph, grid: np.ndarray, spec: GridSpec, masks: FootprintMasks,
                  clearance: ClearanceField | None = None) -> RouteResult:
    """tau* = shortest G_W path g0 -> g1 -> ... -> gm (the order is fixed, so it is the concatenation of the
    shortest paths between consecutive goals), expanded through bridge waypoints and certified. Never returns an
    uncertified route: a leg that fails certification is reported unresolved."""
    m = len(wg.goal_ok)
    legs: list[np.ndarray] = []
    unresolved: list[tuple[int, int]] = []
    for i in range(m - 1):
        a, b = goal_vertex(i), goal_vertex(i + 1)
        if not (wg.goal_ok[i] and wg.goal_ok[i + 1]):
            unresolved.append((i, i + 1))
            continue
        try:
            nodes = nx.dijkstra_path(wg.graph, a, b, weight="weight")
        except nx.NetworkXNoPath:
            unresolved.append((i, i + 1))
            continue
        leg = _expand(wg, nodes)
        if not certify(grid, spec, masks, leg, clearance):
            unresolved.append((i, i + 1))
            continue
        legs.append(leg)
    if unresolved:
        return RouteResult("unresolved", None, 0.0, [], unresolved)
    pts = [legs[0][:1]]
    indices = [0]
    for leg in legs:
        pts.append(leg[1:])
        indices.append(indices[-1] + leg.shape[0] - 1)
    route = np.vstack(pts)
    if not certify(grid, spec, masks, route, clearance):       # the turns at the goals themselves
        return RouteResult("unresolved", None, 0.0, [], [(i, i + 1) for i in range(m - 1)])
    length = float(np.hypot(*np.diff(route, axis=0).T).sum())
    return RouteResult("validated", route, length, indices, [])


def _expand(wg: WorkerGraph, nodes: list[int]) -> np.ndarray:
    pts = [np.array(wg.positions[nodes[0]], dtype=float).reshape(1, 2)]
    for u, v in zip(nodes[:-1], nodes[1:]):
        path = wg.edge_path(u, v)
        pts.append(path[1:])
    out = np.vstack(pts)
    keep = np.ones(out.shape[0], dtype=bool)
    keep[1:] = np.hypot(*np.diff(out, axis=0).T) > 1e-9               # drop repeated points
    return out[keep]
