"""The worker graph G_W projected from G_S, goal vertices, connectivity repair by a worker planner, components."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import networkx as nx
import numpy as np
from networkx.utils import UnionFind
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .footprint import FootprintMasks
from .grid import FREE, GridSpec, Window
from .traversability import (
    T_FREE,
    T_UNKNOWN,
    ClearanceField,
    classify_poses,
    classify_rotations,
    classify_segments,
    path_sweep_state,
)

#: Edge keys u * _KEY + v; vertex ids lie in (-_KEY/2, _KEY/2).
_KEY = np.int64(1 << 31)

#: The planner lattice's 16 headings: the directions of the lattice vectors (dx, dy) (1, 0), (2, 1), (1, 1), ...,
#: counter-clockwise, so that a straight move at a heading ends on a cell centre. They hold the 8 neighbour
#: directions, and between two of them the heading of a knight's move (26.6 or 63.4 deg off the axes).
_MOVES = ((1, 0), (2, 1), (1, 1), (1, 2), (0, 1), (-1, 2), (-1, 1), (-2, 1),
          (-1, 0), (-2, -1), (-1, -1), (-1, -2), (0, -1), (1, -2), (1, -1), (2, -1))
_HEADINGS = len(_MOVES)
#: Their yaw [rad] in [0, 2 pi); the 8 neighbour directions exactly j * pi / 4.
_YAW = tuple(k // 2 * math.pi / 4 if k % 2 == 0 else math.atan2(dy, dx) % (2 * math.pi)
             for k, (dx, dy) in enumerate(_MOVES))

#: The planner lattice's per-cell classes: heading k for k < 16, turning in place at _TURN, turning in place from
#: heading k to k + 1 (the footprint swept over that arc) at _SECTOR + k, and from heading 2j to 2j + 2 (45 deg,
#: the lattice of the 8 neighbour directions) at _SECTOR45 + j.
_TURN, _SECTOR = _HEADINGS, _HEADINGS + 1
_SECTOR45 = _SECTOR + _HEADINGS
_LATTICE_CLASSES = _SECTOR45 + _HEADINGS // 2
_UNSET = np.uint8(255)


def goal_vertex(i: int) -> int:
    """Vertex id of goal i in G_W (0 = the worker start): negative, so it never collides with a G_S id."""
    return -1 - i


@dataclass
class WorkerGraph:
    """G_W: networkx graph (edge attr ``weight`` [m]; bridges also ``path`` (k, 2) waypoints [m]), vertex positions,
    the union-find of its components, and which goals are worker vertices."""

    graph: nx.Graph
    positions: dict[int, tuple[float, float]]
    components: UnionFind
    goal_ok: np.ndarray
    bridges: int = 0
    bridge_attempts: int = 0

    def edge_path(self, u: int, v: int) -> np.ndarray:
        """Waypoints (k, 2) [m] of edge (u, v) from u to v: a bridge's planned path, else the straight segment."""
        path = self.graph.edges[u, v].get("path")
        if path is None:
            return np.array([self.positions[u], self.positions[v]], dtype=float)
        return path if np.allclose(path[0], self.positions[u]) else path[::-1]

    def label_of(self, vertex: int) -> int:
        """A stable component label: the smallest vertex id of the component, shifted to be >= 0."""
        return self._labels()[vertex]

    def _labels(self) -> dict[int, int]:
        labels: dict[int, int] = {}
        for comp in self.components.to_sets():
            lab = min(comp) + len(self.goal_ok)          # goal ids are -1..-(m+1): labels stay >= 0
            for v in comp:
                labels[v] = lab
        return labels

    def goal_labels(self) -> np.ndarray:
        labels = self._labels()
        return np.array([labels[goal_vertex(i)] if self.goal_ok[i] else -1 for i in range(len(self.goal_ok))],
                        dtype=np.int64)

    def all_goals_connected(self) -> bool:
        lab = self.goal_labels()
        return bool(self.goal_ok.all()) and bool((lab == lab[0]).all())

    def goal_components(self) -> list[set[int]]:
        """H: vertex sets of the components that contain at least one goal vertex, in goal order."""
        seen, out = set(), []
        for i in range(len(self.goal_ok)):
            if not self.goal_ok[i]:
                continue
            root = self.components[goal_vertex(i)]
            if root in seen:
                continue
            seen.add(root)
            out.append({v for v in self.graph.nodes if self.components[v] == root})
        return out


class _PlanLattice:
    """The graph of the worker planner's lattice over a window of ``h`` x ``w`` cells (see
    :meth:`WorkerGraphBuilder.plan`): ``free[k]`` the cells where the footprint at heading k is free, ``fits(k,
    cells)`` the test of a lattice class at window cells, distances in metres (``resolution_m`` per cell)."""

    def __init__(self, h: int, w: int, resolution_m: float, turn_ok: np.ndarray, free: np.ndarray, fits):
        self.h, self.w, self.res, self.turn_ok, self.free, self.fits = h, w, resolution_m, turn_ok, free, fits

    def path(self, headings: list[int], sector: int, s: int, t: int, *, all_turns: bool) -> np.ndarray | None:
        """Window cells (flat) of the shortest lattice path from ``s`` to ``t`` over ``headings`` (consecutive in
        the list are neighbours, their arcs the classes ``sector + j``), None when there is none. ``all_turns``
        joins every pair of headings at a turning spot (else each to the next: the same distances)."""
        h, w, free = self.h, self.w, self.free
        n, m = h * w, len(headings)
        idx = np.arange(n).reshape(h, w)
        src, dst, wts = [], [], []
        for j, k in enumerate(headings):
            dc, dr = _MOVES[k]
            r_lo, r_hi = max(0, -dr), h - max(0, dr)
            c_lo, c_hi = max(0, -dc), w - max(0, dc)
            a = idx[r_lo:r_hi, c_lo:c_hi].ravel()
            both = free[k, a] & free[k, idx[r_lo + dr:r_hi + dr, c_lo + dc:c_hi + dc].ravel()]
            if abs(dr) + abs(dc) == 3:                    # a knight's move: the two cells its centre line crosses
                for mr, mc in ((dr // 2, dc // 2), (-(-dr // 2), -(-dc // 2))):
                    both &= free[k, idx[r_lo + mr:r_hi + mr, c_lo + mc:c_hi + mc].ravel()]
            b = a + dr * w + dc
            src.append(j * n + a[both])
            dst.append(j * n + b[both])
            wts.append(np.full(int(both.sum()), math.hypot(dr, dc) * self.res))
        spots = np.flatnonzero(self.turn_ok)              # turning in place: between headings, for free
        pairs = [(i, j) for i in range(m) for j in range(i + 1, m)] if all_turns else \
            [(j, (j + 1) % m) for j in range(m)]
        for i, j in pairs:
            src.append(i * n + spots)
            dst.append(j * n + spots)
            wts.append(np.full(spots.size, 1e-6))
        # where the worker cannot turn the full circle, it may still turn between two neighbouring headings it fits
        # at, where the footprint swept over that arc is free (a corner of a corridor just wide enough)
        for j, k in enumerate(headings):
            k2 = headings[(j + 1) % m]
            cells = np.flatnonzero(~self.turn_ok & free[k] & free[k2])
            if cells.size:
                ok = self.fits(sector + j, cells)
                src.append(j * n + cells[ok])
                dst.append((j + 1) % m * n + cells[ok])
                wts.append(np.full(int(ok.sum()), 1e-6))
        graph = coo_matrix((np.concatenate(wts), (np.concatenate(src), np.concatenate(dst))),
                           shape=(m * n, m * n)).tocsr()
        dist, pred = dijkstra(graph, directed=False, indices=s, return_predecessors=True)
        if not np.isfinite(dist[t]):
            return None
        chain = [t]
        while chain[-1] != s:
            chain.append(int(pred[chain[-1]]))
        cells = np.array(chain[::-1]) % n
        keep = np.ones(cells.size, dtype=bool)
        keep[1:] = cells[1:] != cells[:-1]                # turns in place repeat the cell
        return cells[keep]


@dataclass
class WorkerGraphBuilder:
    """Builds G_W on the worker's observed map: vertices worker-free (turning in place included), edges whose
    swept worker footprint is free, goal vertices attached with the same check, then connectivity repair.

    A builder serves one map as it is observed (the validator's): it keeps what it found free between builds, and
    the classes of its planner's lattice poses, which :meth:`forget_free` drops where a free cell turned occupied.
    """

    spec: GridSpec
    masks: FootprintMasks
    goals_xy: np.ndarray                    # (m+1, 2): worker start first
    attach_radius_m: float
    bridge_radius_m: float
    max_bridges_per_build: int = 12
    fine_headings: bool = False             # the planner's 16-heading lattice where the 8-direction one fails
    _edge_cache: dict = field(default_factory=dict)     # ("bridge", u, v) -> "failed"
    _bridges: dict = field(default_factory=dict)        # (u, v), u < v -> the waypoints (k, 2) of a bridge found
    _free_vertices: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    _free_edges: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=np.int64))
    _free_edge_xy: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))   # ends of _free_edges [m]
    _lattice: np.ndarray | None = None      # (classes, rows, cols) class of each lattice pose, _UNSET until needed
    _dirty: list = field(default_factory=list)   # (x0, y0, x1, y1) [m] where free cells turned occupied

    def lattice_classes(self) -> list[int]:
        """The lattice classes this builder keeps, in the order of the rows of its class array: the 8 neighbour
        headings, turning in place and their 45 deg arcs, and with ``fine_headings`` every class."""
        if self.fine_headings:
            return list(range(_LATTICE_CLASSES))
        return [*range(0, _HEADINGS, 2), _TURN, *range(_SECTOR45, _LATTICE_CLASSES)]

    def refine(self) -> bool:
        """Turn on the 16 headings for what is left to find (the final check before a connection is reported
        unresolved): the lattice keeps every class it has classified, and the bridges that failed (on the map of
        their time, with the 8-direction lattice unless the 16 headings were on) are tried again. False when
        nothing changed: the 16 headings on already and no failed bridge to retry."""
        failed = [k for k, v in self._edge_cache.items() if v == "failed"]
        if self.fine_headings and not failed:
            return False
        for k in failed:
            del self._edge_cache[k]
        if not self.fine_headings:
            kept = self.lattice_classes()
            self.fine_headings = True
            if self._lattice is not None:
                lattice = np.full((len(self.lattice_classes()), *self.spec.shape), _UNSET, dtype=np.uint8)
                lattice[kept] = self._lattice                # every class: row k is class k
                self._lattice = lattice
        return True

    def forget_free(self, rows: np.ndarray, cols: np.ndarray) -> None:
        """Cells that were free turned occupied: what was found free where the footprint may cover them (lattice
        classes now, worker vertices and edges at the next build) is checked again. Every other change keeps a
        known class: an obstructed pose stays obstructed, since occupied cells stay occupied, and a free pose stays
        free while its cells do; unknown poses are always checked again."""
        if rows.size == 0:
            return
        reach = max(self.masks.reach_cells, self.masks.rotation.reach_cells)
        win = Window.bounding(rows, cols).padded(reach, self.spec)
        if self._lattice is not None:
            self._lattice[:, win.row0:win.row1, win.col0:win.col1] = _UNSET
        x0, y0 = self.spec.center_of(win.row0, win.col0)
        x1, y1 = self.spec.center_of(win.row1 - 1, win.col1 - 1)
        self._dirty.append((x0, y0, x1, y1))

    def _drop_dirty(self, node_ids: np.ndarray, poses: np.ndarray) -> None:
        """Drop cached free vertices and edges near where free cells turned occupied (see :meth:`forget_free`)."""
        if not self._dirty:
            return
        box = np.array(self._dirty)
        self._dirty = []
        grow = self.masks.reach_m + self.spec.resolution_m     # cell centres to any point of the footprint

        def touches(lo_x, lo_y, hi_x, hi_y):            # boxes [m] that meet a dirty box grown by the reach
            return ((lo_x[:, None] <= box[None, :, 2] + grow) & (hi_x[:, None] >= box[None, :, 0] - grow) &
                    (lo_y[:, None] <= box[None, :, 3] + grow) & (hi_y[:, None] >= box[None, :, 1] - grow)).any(axis=1)

        fv = self._free_vertices
        stale = np.ones(fv.size, dtype=bool)                # a cached vertex not in this G_S: checked again
        if node_ids.size:
            order = np.argsort(node_ids)
            row = order[np.minimum(np.searchsorted(node_ids, fv, sorter=order), node_ids.size - 1)]
            xy = poses[row, :2]
            stale = (node_ids[row] != fv) | touches(xy[:, 0], xy[:, 1], xy[:, 0], xy[:, 1])
        self._free_vertices = self._free_vertices[~stale]
        e = self._free_edge_xy
        stale = touches(np.minimum(e[:, 0], e[:, 2]), np.minimum(e[:, 1], e[:, 3]),
                        np.maximum(e[:, 0], e[:, 2]), np.maximum(e[:, 1], e[:, 3]))
        self._free_edges, self._free_edge_xy = self._free_edges[~stale], e[~stale]
        if self._bridges:
            keys = list(self._bridges)
            lo = np.array([self._bridges[k].min(axis=0) for k in keys])
            hi = np.array([self._bridges[k].max(axis=0) for k in keys])
            for k, gone in zip(keys, touches(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1])):
                if gone:
                    del self._bridges[k]

    def _lattice_classes(self, k: int, grid, clearance, flat: np.ndarray, x: np.ndarray, y: np.ndarray):
        """T of lattice class ``k`` (a heading, or turning in place) at the cells ``flat`` (centres x, y); a pose
        that is surely not free may be reported unknown instead of obstructed."""
        if self._lattice is None:                       # only the classes its lattices use: 17, or all 41
            self._lattice = np.full((len(self.lattice_classes()), *self.spec.shape), _UNSET, dtype=np.uint8)
        held = self._lattice[self.lattice_classes().index(k)].reshape(-1)
        out = held[flat]
        todo = np.flatnonzero((out == _UNSET) | (out == T_UNKNOWN))
        if todo.size and clearance is not None:
            # a non-free cell inside the inscribed disk: the pose is not free (the planner asks no more)
            masks = self.masks.rotation if k == _TURN else self.masks
            rows, cols = np.divmod(flat[todo], self.spec.cols)
            near = masks.footprint.inscribed_radius_m - self.spec.resolution_m * math.sqrt(2)
            blocked = clearance.nonfree_m[rows, cols] < near
            out[todo[blocked]] = T_UNKNOWN                 # not kept: unknown poses are checked again anyway
            todo = todo[~blocked]
        if todo.size:
            if k == _TURN:
                got = classify_rotations(grid, self.spec, self.masks, x[todo], y[todo], clearance)
            elif k >= _SECTOR:
                # every heading bin of the arc (the bin masks are grown by half a bin's sweep): the worst decides
                i, span = (k - _SECTOR, 1) if k < _SECTOR45 else (2 * (k - _SECTOR45), 2)
                a = _YAW[i]
                arc = (_YAW[(i + span) % _HEADINGS] - a) % (2 * math.pi)
                bins = self.masks.heading_bins
                # a 45 deg arc: the bins it spans counted in integers (a float product may round a whole count up)
                steps = (-(-bins // 8) if span == 2 else int(math.ceil(bins * arc / (2 * math.pi) - 1e-9))) + 1
                yaw = a + np.linspace(0.0, arc, steps)
                got = classify_poses(grid, self.spec, self.masks, np.repeat(x[todo], steps), np.repeat(y[todo], steps),
                                     np.tile(yaw, todo.size), clearance).reshape(todo.size, steps).max(axis=1)
            else:
                got = classify_poses(grid, self.spec, self.masks, x[todo], y[todo], np.full(todo.size, _YAW[k]),
                                     clearance)
            out[todo] = got
            held[flat[todo]] = got
        return out

    def build(self, grid: np.ndarray, clearance: ClearanceField, node_ids: np.ndarray, poses: np.ndarray,
              edges: np.ndarray) -> WorkerGraph:
        """G_W for G_S given as node ids, poses (n, 3) and edges (e, 2) of ids.

        Vertices and edges found free are cached and only the others are checked again: free stays free, except
        near a free cell that turned occupied (:meth:`forget_free`), where the cache is dropped first.
        """
        node_ids = np.asarray(node_ids, dtype=np.int64)
        self._drop_dirty(node_ids, np.asarray(poses, dtype=float))
        free_v = self._vertex_states(grid, clearance, node_ids, poses)
        ids, pts = node_ids[free_v], poses[free_v, :2]
        positions: dict[int, tuple[float, float]] = dict(zip(ids.tolist(), map(tuple, pts.tolist())))
        goal_ok = classify_rotations(grid, self.spec, self.masks, self.goals_xy[:, 0], self.goals_xy[:, 1],
                                     clearance) == T_FREE
        for i in np.flatnonzero(goal_ok):
            positions[goal_vertex(int(i))] = tuple(self.goals_xy[i])
        g = nx.Graph()
        g.add_nodes_from(positions)
        # G_S edges between worker vertices
        edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        is_free = np.isin(edges, ids)
        pairs = edges[is_free[:, 0] & is_free[:, 1]]
        # goal attachments to nearby worker vertices, consecutive goals (the straight segment sigma_i of the
        # preferred route, which Phase 1 observes) and other goal pairs within the attachment radius
        extra = []
        if len(ids):
            tree = cKDTree(pts)
            for i in np.flatnonzero(goal_ok):
                extra += [(goal_vertex(int(i)), int(ids[j])) for j in tree.query_ball_point(self.goals_xy[i],
                                                                                            self.attach_radius_m)]
        for i in np.flatnonzero(goal_ok):
            for j in np.flatnonzero(goal_ok):
                near = np.hypot(*(self.goals_xy[i] - self.goals_xy[j])) <= self.attach_radius_m
                if i < j and (j == i + 1 or near):
                    extra.append((goal_vertex(int(i)), goal_vertex(int(j))))
        if extra:
            pairs = np.vstack([pairs, np.array(extra, dtype=np.int64)])
        self._add_checked_edges(g, positions, pairs, grid, clearance)
        uf = UnionFind(g.nodes)
        for u, v in g.edges:
            uf.union(u, v)
        wg = WorkerGraph(g, positions, uf, goal_ok)
        self._reuse_bridges(wg)
        self._repair(wg, grid, clearance)
        return wg

    def _reuse_bridges(self, wg: WorkerGraph) -> None:
        """Bridges found by earlier builds whose ends are still vertices: they stay free until a free cell near
        them turns occupied (:meth:`forget_free` drops them then), so the components do not depend on which
        bridges this build's budget reaches first."""
        for (u, v), path in self._bridges.items():
            if u in wg.positions and v in wg.positions and np.allclose(path[0], wg.positions[u]) \
                    and np.allclose(path[-1], wg.positions[v]):
                length = float(np.hypot(*np.diff(path, axis=0).T).sum())
                wg.graph.add_edge(u, v, weight=length, path=path, bridge=True)
                wg.components.union(u, v)

    def _vertex_states(self, grid, clearance, node_ids: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Which G_S nodes are worker vertices (free turning in place); cached by node id once free."""
        known = np.isin(node_ids, self._free_vertices)
        todo = np.flatnonzero(~known)
        if todo.size:
            ok = classify_rotations(grid, self.spec, self.masks, poses[todo, 0], poses[todo, 1], clearance) == T_FREE
            known[todo[ok]] = True
            self._free_vertices = np.union1d(self._free_vertices, node_ids[todo[ok]])
        return known

    def _add_checked_edges(self, g, positions, pairs: np.ndarray, grid, clearance) -> None:
        if pairs.shape[0] == 0:
            return
        keys = pairs[:, 0] * _KEY + pairs[:, 1]
        known = np.isin(keys, self._free_edges)
        todo = np.flatnonzero(~known)
        if todo.size:
            a = np.array([positions[int(u)] for u in pairs[todo, 0]])
            b = np.array([positions[int(v)] for v in pairs[todo, 1]])
            ok = classify_segments(grid, self.spec, self.masks, a, b, clearance) == T_FREE
            known[todo[ok]] = True
            keys_all = np.concatenate([self._free_edges, keys[todo[ok]]])
            xy_all = np.vstack([self._free_edge_xy, np.hstack([a[ok], b[ok]])])
            self._free_edges, first = np.unique(keys_all, return_index=True)      # kept sorted, for np.isin
            self._free_edge_xy = xy_all[first]
        chosen = pairs[known]
        pu = np.array([positions[int(u)] for u in chosen[:, 0]]).reshape(-1, 2)
        pv = np.array([positions[int(v)] for v in chosen[:, 1]]).reshape(-1, 2)
        w = np.hypot(*(pu - pv).T)
        g.add_edges_from((int(u), int(v), {"weight": float(d)}) for (u, v), d in zip(chosen.tolist(), w))

    def _repair(self, wg: WorkerGraph, grid, clearance) -> None:
        """Bridge nearby components with a worker planner on the observed map (connectivity repair).

        Only pairs that involve a goal-containing component are tried, nearest first, at most
        ``max_bridges_per_build`` per build; a successful bridge is a worker edge carrying its waypoints.
        """
        for _ in range(self.max_bridges_per_build):
            pair = self._closest_goal_pair(wg)
            if pair is None:
                return
            u, v = pair
            wg.bridge_attempts += 1
            path = self.plan(grid, clearance, np.array(wg.positions[u]), np.array(wg.positions[v]))
            key = ("bridge", min(u, v), max(u, v))
            if path is None:
                self._edge_cache[key] = "failed"
                continue
            length = float(np.hypot(*np.diff(path, axis=0).T).sum())
            path = path if u < v else path[::-1].copy()
            wg.graph.add_edge(u, v, weight=length, path=path, bridge=True)
            wg.components.union(u, v)
            wg.bridges += 1
            self._bridges[(min(u, v), max(u, v))] = path

    def _closest_goal_pair(self, wg: WorkerGraph) -> tuple[int, int] | None:
        sets = list(wg.components.to_sets())
        if len(sets) < 2:
            return None
        goal_roots = {wg.components[goal_vertex(int(i))] for i in np.flatnonzero(wg.goal_ok)}
        best = None
        trees = [(s, np.array(sorted(s)), cKDTree(np.array([wg.positions[v] for v in sorted(s)]))) for s in sets]
        for i, (si, vi, ti) in enumerate(trees):
            if wg.components[next(iter(si))] not in goal_roots:
                continue
            for j, (sj, vj, tj) in enumerate(trees):
                if j == i or (j < i and wg.components[next(iter(sj))] in goal_roots):
                    continue
                d, k = ti.query(tj.data, distance_upper_bound=self.bridge_radius_m)
                finite = np.isfinite(d)
                for jj in np.flatnonzero(finite)[np.argsort(d[finite])]:
                    u, v = int(vi[k[jj]]), int(vj[jj])
                    if self._edge_cache.get(("bridge", min(u, v), max(u, v))) == "failed":
                        continue
                    if best is None or d[jj] < best[0]:
                        best = (float(d[jj]), u, v)
                    break
        return None if best is None else (best[1], best[2])

    def plan(self, grid, clearance, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray | None:
        """Worker local planner: the straight segment when its swept footprint is free, else a heading lattice
        in a window around the two ends.

        States are (cell, heading). The worker drives straight to the cell its heading's lattice vector points at
        where its footprint at that heading is free in both cells (and, for a knight's move, in the two cells its
        centre line crosses between them), and turns in place at cells where turning is free (its circumscribed
        disk), or between two neighbouring headings where the footprint swept over that arc is free. So it can
        pass a door narrower than its turning disk, straight. The shortest path (Dijkstra of scipy: A* with a
        zero heuristic) is simplified by line-of-sight shortcuts and certified by the exact swept check. The
        lattice of the 8 neighbour directions is searched first; when it has no certified path, the 16 headings
        of ``_MOVES`` (as the oracle's drive lattice), which also turn a corridor corner just wide enough for the
        worker at 26.6 deg steps. Both ends must be cells where the worker can turn (they are G_W vertices).
        Returns waypoints (k, 2) [m] or None.
        """
        spec = self.spec
        ends = np.array([start_xy, goal_xy], dtype=float)
        if classify_segments(grid, spec, self.masks, ends[:1], ends[1:], clearance)[0] == T_FREE:
            return ends                                   # the straight sweep is free: no lattice needed
        win = self._plan_window(start_xy, goal_xy)
        (r0, r1), (c0, c1) = spec.cell_of(ends[:, 0], ends[:, 1])
        rows, cols = np.mgrid[win.row0:win.row1, win.col0:win.col1]
        h, w = rows.shape
        x, y = spec.center_of(rows.ravel(), cols.ravel())
        flat = rows.ravel() * spec.cols + cols.ravel()
        turn_ok = self._lattice_classes(_TURN, grid, clearance, flat, x, y) == T_FREE
        s = (r0 - win.row0) * w + (c0 - win.col0)
        t = (r1 - win.row0) * w + (c1 - win.col0)
        if not (turn_ok[s] and turn_ok[t]):
            return None
        # only cells that are free themselves and where the worker cannot turn need the heading masks
        todo = np.flatnonzero(~turn_ok & (grid[rows.ravel(), cols.ravel()] == FREE))
        free = np.repeat(turn_ok[None, :], _HEADINGS, axis=0)
        lattice = _PlanLattice(h, w, spec.resolution_m, turn_ok, free, lambda k, cells: self._lattice_classes(
            k, grid, clearance, flat[cells], x[cells], y[cells]) == T_FREE)
        lattices = ((range(0, _HEADINGS, 2), _SECTOR45), (range(_HEADINGS), _SECTOR))
        for headings, sector in lattices[:2 if self.fine_headings else 1]:
            for k in headings:                            # the classes are kept between plans (forget_free)
                free[k, todo] = lattice.fits(k, todo)
            # every move keeps to cells 8-connected where the worker fits at some heading: ends apart in them
            # have no path, and the lattice is not built (most failed bridges face each other through a wall)
            fits_somewhere = free[list(headings)].any(axis=0).reshape(h, w)
            regions, _ = ndimage.label(fits_somewhere, structure=np.ones((3, 3), dtype=bool))
            if regions.reshape(-1)[s] != regions.reshape(-1)[t]:
                continue                                  # (the finer lattice has more cells to try)
            cells = lattice.path(list(headings), sector, s, t, all_turns=sector == _SECTOR45)
            if cells is None:
                continue                                  # the finer lattice can only find more
            cx, cy = spec.center_of(cells // w + win.row0, cells % w + win.col0)
            pts = np.column_stack([cx, cy])
            pts[0], pts[-1] = start_xy, goal_xy
            # keep the ends of straight runs only, then shortcut across them
            step = np.diff(pts, axis=0)
            bend = np.ones(pts.shape[0], dtype=bool)
            bend[1:-1] = np.any(np.abs(step[1:] - step[:-1]) > 1e-9, axis=1)
            path = self._shortcut(grid, clearance, pts[bend])
            segs, turns = path_sweep_state(grid, spec, self.masks, path, clearance)
            if (segs == T_FREE).all() and (turns == T_FREE).all():
                return path
        return None

    def _plan_window(self, start_xy, goal_xy) -> Window:
        """The cells the planner's lattice covers between two ends: their box with room for a detour (half the
        gap, at least two footprint reaches, at most half the bridging radius)."""
        spec = self.spec
        (r0, r1), (c0, c1) = spec.cell_of(np.array([start_xy[0], goal_xy[0]]), np.array([start_xy[1], goal_xy[1]]))
        gap = float(np.hypot(*(np.asarray(goal_xy) - np.asarray(start_xy))))
        pad_m = min(0.5 * self.bridge_radius_m, max(2.0 * self.masks.reach_m, 0.5 * gap))
        pad = int(math.ceil(pad_m / spec.resolution_m))
        return Window(min(r0, r1), min(c0, c1), max(r0, r1) + 1, max(c0, c1) + 1).padded(pad, spec)

    def _shortcut(self, grid, clearance, pts: np.ndarray) -> np.ndarray:
        """Greedy line-of-sight simplification: from each kept point jump to the farthest point with a free sweep."""
        keep = [0]
        n = pts.shape[0]
        while keep[-1] < n - 1:
            i = keep[-1]
            cand = np.arange(i + 1, n)
            states = classify_segments(grid, self.spec, self.masks, np.repeat(pts[i:i + 1], cand.size, axis=0),
                                       pts[cand], clearance)
            free = cand[states == T_FREE]
            keep.append(int(free.max()) if free.size else i + 1)
        return pts[keep]
