"""Route extraction: the minimum-cost ordered-goal worker path on G_W, certified by the exact swept check."""

from __future__ import annotations

from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from .footprint import FootprintMasks
from .grid import GridSpec
from .traversability import T_FREE, ClearanceField, path_sweep_state
from .worker_graph import WorkerGraph, goal_vertex


@dataclass(frozen=True)
class RouteResult:
    """``status`` "validated" with ``route`` (n, 2) [m] from the worker start through every goal in order, or
    "unresolved" with ``route`` None and the goal pairs (i, i+1) that could not be validated (0 = worker start).
    ``blocked_turns``: the goals where every leg certified but the worker's turn in place from its arriving to its
    leaving heading did not (G_W tests a goal with the turning disk's masks, which hold the heading masks only to
    within a cell at the grown corners)."""

    status: str
    route: np.ndarray | None
    route_length_m: float
    goal_indices_on_route: list[int]
    unresolved: list[tuple[int, int]]
    blocked_turns: list[int] = field(default_factory=list)


def certify(grid: np.ndarray, spec: GridSpec, masks: FootprintMasks, route_xy: np.ndarray,
            clearance: ClearanceField | None = None) -> bool:
    """True when every pose of the worker swept along the route, turns in place included, covers only free cells."""
    segs, turns = path_sweep_state(grid, spec, masks, route_xy, clearance)
    return bool((segs == T_FREE).all() and (turns == T_FREE).all())


def extract_route(wg: WorkerGraph, grid: np.ndarray, spec: GridSpec, masks: FootprintMasks,
                  clearance: ClearanceField | None = None, *, max_retries: int = 16) -> RouteResult:
    """tau* = shortest G_W path g0 -> g1 -> ... -> gm (the order is fixed, so it is the concatenation of the
    shortest paths between consecutive goals), expanded through bridge waypoints and certified. Never returns an
    uncertified route.

    G_W tests its vertices (goals included) for turning in place with the turning disk's masks, which hold the
    heading masks only to within a cell at the grown footprint's corners, so a leg can fail the exact check at a
    turn G_W took as free. Then the G_W edge that fails (or, at a turn between two edges, the one that leaves it)
    is set aside and the leg searched again, at most ``max_retries`` times; a leg that still fails is reported
    unresolved. Where two certified legs meet at a goal with a turn that fails, the leg leaving the goal is
    searched again without its first edge, else the one arriving without its last, at most ``max_retries`` times
    in all; a goal whose turn still fails is reported in ``blocked_turns``."""
    m = len(wg.goal_ok)
    legs: list[tuple[np.ndarray, list[int], np.ndarray]] = []
    unresolved: list[tuple[int, int]] = []
    aside: list[set[tuple[int, int]]] = [set() for _ in range(m - 1)]
    for i in range(m - 1):
        if not (wg.goal_ok[i] and wg.goal_ok[i + 1]):
            unresolved.append((i, i + 1))
            continue
        leg = _certified_leg(wg, goal_vertex(i), goal_vertex(i + 1), grid, spec, masks, clearance, max_retries,
                             aside[i])
        if leg is None:
            unresolved.append((i, i + 1))
            continue
        legs.append(leg)
    if unresolved:
        return RouteResult("unresolved", None, 0.0, [], unresolved)
    for _ in range(max_retries + 1):
        pts = [legs[0][0][:1]]
        indices = [0]
        for points, _nodes, _edges in legs:
            pts.append(points[1:])
            indices.append(indices[-1] + points.shape[0] - 1)
        route = np.vstack(pts)
        segs, turns = path_sweep_state(grid, spec, masks, route, clearance)   # the turns at the goals themselves
        if (segs == T_FREE).all() and (turns == T_FREE).all():
            length = float(np.hypot(*np.diff(route, axis=0).T).sum())
            return RouteResult("validated", route, length, indices, [])
        # the turn at route point j is turns[j - 1]; every other point and segment is a certified leg's
        blocked = _blocked_goals(indices, route.shape[0], turns)
        if not blocked:
            break
        g = blocked[0]
        # another way out of the goal (without the edge of the leg's first segment), else another way in
        for k, end in ((g, 0), (g - 1, -1)):
            _, nodes, edge_of = legs[k]
            if edge_of.size == 0:
                continue
            e = int(edge_of[end])
            aside[k].add((nodes[e], nodes[e + 1]))
            again = _certified_leg(wg, goal_vertex(k), goal_vertex(k + 1), grid, spec, masks, clearance,
                                   max_retries, aside[k])
            if again is not None:
                legs[k] = again
                break
        else:
            pairs = sorted({p for b in blocked for p in ((b - 1, b), (b, b + 1))})
            return RouteResult("unresolved", None, 0.0, [], pairs, blocked)
    blocked = _blocked_goals(indices, route.shape[0], turns)
    pairs = sorted({p for b in blocked for p in ((b - 1, b), (b, b + 1))}) or [(i, i + 1) for i in range(m - 1)]
    return RouteResult("unresolved", None, 0.0, [], pairs, blocked)


def _blocked_goals(indices: list[int], n_points: int, turns: np.ndarray) -> list[int]:
    """The goals (route points ``indices``) strictly inside the route whose turn in place is not free: the turn at
    route point j is ``turns[j - 1]`` (a goal on the previous one's point has no turn of its own)."""
    return [g for g in range(1, len(indices) - 1)
            if 0 < indices[g] < n_points - 1 and indices[g] != indices[g - 1] and turns[indices[g] - 1] != T_FREE]


def _certified_leg(wg: WorkerGraph, a: int, b: int, grid, spec, masks, clearance, max_retries: int,
                   aside: set[tuple[int, int]]) -> tuple[np.ndarray, list[int], np.ndarray] | None:
    """The shortest G_W path a -> b, avoiding the edges in ``aside``, whose expansion passes the exact swept check,
    adding to ``aside`` the edge that fails it after each try: its waypoints, G_W vertices and each segment's edge
    (:func:`_expand`), or None when there is none within ``max_retries`` retries."""

    def weight(u, v, data):
        return None if (u, v) in aside or (v, u) in aside else data["weight"]

    for _ in range(max_retries + 1):
        try:
            nodes = nx.dijkstra_path(wg.graph, a, b, weight=weight if aside else "weight")
        except nx.NetworkXNoPath:
            return None
        leg, edge_of = _expand(wg, nodes)
        segs, turns = path_sweep_state(grid, spec, masks, leg, clearance)
        bad_seg = np.flatnonzero(segs != T_FREE)
        bad_turn = np.flatnonzero(turns != T_FREE)
        if bad_seg.size == 0 and bad_turn.size == 0:
            return leg, nodes, edge_of
        # segment s comes from edge edge_of[s]; the turn at point j joins segments j - 1 and j
        k = int(edge_of[bad_seg[0]]) if bad_seg.size else int(edge_of[bad_turn[0] + 1])
        aside.add((nodes[k], nodes[k + 1]))
    return None


def _expand(wg: WorkerGraph, nodes: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """The path's waypoints (n, 2) [m] through each edge's own waypoints, and for each of its n - 1 segments the
    index of the edge (nodes[k], nodes[k + 1]) it belongs to."""
    pts = [np.array(wg.positions[nodes[0]], dtype=float).reshape(1, 2)]
    edge_of = []
    for k, (u, v) in enumerate(zip(nodes[:-1], nodes[1:])):
        path = wg.edge_path(u, v)
        pts.append(path[1:])
        edge_of.append(np.full(path.shape[0] - 1, k, dtype=np.int64))
    out = np.vstack(pts)
    seg_edge = np.concatenate(edge_of) if edge_of else np.empty(0, dtype=np.int64)
    keep = np.ones(out.shape[0], dtype=bool)
    keep[1:] = np.hypot(*np.diff(out, axis=0).T) > 1e-9               # drop repeated points (and their segments)
    return out[keep], seg_edge[keep[1:]]
