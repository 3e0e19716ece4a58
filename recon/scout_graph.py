"""The scout graph G_S: viewpoints in observed scout-free space, scout-safe straight edges, what each one sees."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .footprint import FootprintMasks
from .grid import FREE, GridSpec, Window, with_room
from .traversability import T_FREE, T_OBSTRUCTED, T_UNKNOWN, ClearanceField, classify_rotations, classify_segments
from .vis_sets import VisSets


@dataclass(frozen=True)
class SensorModel:
    """Range [m], field of view [rad] centred on the heading, and the beams used to predict what a viewpoint sees."""

    range_m: float
    fov_rad: float
    beams: int


#: The most cells of a sampling area whose nearest frontier cells the scout graph keeps (16 MB).
_NEAR_KEPT_CELLS = 1 << 20


class ScoutGraph:
    """G_S = (V_S, E_S) with v = (q_v, iota_v, psi_v) and the cells Vis(v) each viewpoint observes.

    Nodes are never deleted once they are scout-free: visited and zero-gain nodes keep the graph's reachability.
    ``update`` touches only what the changed map window can affect: candidates are sampled near frontier cells of
    that window, edges are tried from new nodes and retried where a pending (unknown) edge crosses the window, and
    Vis(v) is recomputed for nodes whose line of sight a newly occupied cell may block.

    ``vis[v]`` keeps the informative part of Vis(v) (:class:`scoutworker.recon.vis_sets.VisSets`).
    """

    def __init__(self, spec: GridSpec, masks: FootprintMasks, sensor: SensorModel, *, spacing_m: float,
                 candidates_per_update: int, rng: np.random.Generator):
        self.spec = spec
        self.masks = masks
        self.sensor = sensor
        self.spacing_m = float(spacing_m)
        self.sample_radius_m = 0.5 * sensor.range_m
        # edges reach 3 spacings, and at least past the band candidates are sampled in (within half the range of a
        # frontier): a first scan in the open has its frontier about one range away, and its candidates would
        # otherwise all lie beyond the start's edges whenever the range is over 6 spacings (a 10 m sensor at the
        # default 1 m spacing), which ends the mission at its first decision. The paper's settings (5 m at 1 m,
        # 20 m at 4 m) have 3 spacings = 0.6 x range.
        self.edge_radius_m = max(3.0 * self.spacing_m, 3.0 * sensor.range_m / 5.0)
        self.candidates_per_update = int(candidates_per_update)
        self.rng = rng
        self._n = 0                                        # nodes; the buffers below grow by doubling
        self._pose_buf = np.zeros((0, 3))
        self._visited_buf = np.zeros(0, dtype=bool)
        self._vis = VisSets(spec, sensor)
        self._pending: set[tuple[int, int]] = set()
        self._edges = np.zeros((0, 2), dtype=np.int64)     # E_S in insertion order (u < v), grown by doubling
        self._edge_w = np.empty(0)                         # their lengths [m]
        self._edge_row: dict[tuple[int, int], int] = {}   # (u, v) -> its row; len() = |E_S|
        self._adjacency: csr_matrix | None = None
        self._kdtree: cKDTree | None = None
        self._tried: set[tuple[int, int]] = set()
        # the last resampling's area, frontier and cells near it (_near_frontier)
        self._near: tuple[tuple[int, int, int, int, float], bytes, tuple[np.ndarray, ...]] | None = None

    # -- nodes -------------------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return self._n

    @property
    def poses(self) -> np.ndarray:
        """(n, 3) viewpoint poses x [m], y [m], yaw [rad], by node id (a view: copy it to keep it)."""
        return self._pose_buf[: self._n]

    @property
    def visited(self) -> np.ndarray:
        """(n,) whether each node was visited or refused (a view: copy it to keep it)."""
        return self._visited_buf[: self._n]

    def add_node(self, pose, *, visited: bool = False) -> int:
        """Add a viewpoint and return its id (ids are 0, 1, 2, ... in insertion order)."""
        nid = len(self)
        self._pose_buf, self._visited_buf = with_room(self._pose_buf, nid + 1), with_room(self._visited_buf, nid + 1)
        self._pose_buf[nid] = np.asarray(pose, dtype=float).reshape(3)
        self._visited_buf[nid] = visited
        self._n += 1
        self._vis.add()
        self._adjacency = None
        return nid

    def add_edge(self, u: int, v: int, weight_m: float | None = None) -> None:
        """Add a scout-safe edge; its weight is the straight distance [m] unless given."""
        if weight_m is None:
            weight_m = float(np.hypot(*(self.poses[u, :2] - self.poses[v, :2])))
        key = (min(u, v), max(u, v))
        row = self._edge_row.get(key)
        if row is None:
            row = self._edge_row[key] = len(self._edge_row)
            self._edges, self._edge_w = with_room(self._edges, row + 1), with_room(self._edge_w, row + 1)
            self._edges[row] = key
        self._edge_w[row] = weight_m
        self._adjacency = None

    def mark_visited(self, nid: int) -> None:
        self.visited[nid] = True

    @property
    def vis(self) -> list[np.ndarray]:
        """Vis(v) of each node, its informative part (:class:`scoutworker.recon.vis_sets.VisSets`)."""
        return self._vis.cells

    def vis_index(self) -> tuple[np.ndarray, np.ndarray]:
        """All Vis(v) concatenated: (cells, owner node id)."""
        return self._vis.index()

    def vis_matrix(self) -> csr_matrix:
        """Vis as a sparse (nodes x cells) 0/1 matrix: a gain summed over Vis(v) for every v is one product."""
        return self._vis.matrix()

    # -- update ------------------------------------------------------------------------------------------------
    def update(self, grid: np.ndarray, clearance: ClearanceField, window: Window, frontier: np.ndarray,
               new_occupied: np.ndarray | None = None, occupied_from_free: np.ndarray | None = None, *,
               informative: np.ndarray | None = None) -> list[int]:
        """Bring G_S up to date after the map changed inside ``window``; returns the ids of new nodes.

        ``new_occupied`` (flat indices of cells that became occupied) lets the visibility refresh skip every node
        whose Vis(v) holds none of them: line of sight is blocked by occupied cells only, so Vis(v) changes only
        when a cell it sees becomes occupied. Without it every node in sensor range of the window is refreshed.
        A cell that was known free before it became occupied (``occupied_from_free``, a subset) may be missing
        from the informative part we keep, so every node within sensor range of one is refreshed. ``informative``
        (flat, nonzero where a cell is unknown or frontier) may be passed when the caller keeps it.
        """
        if window.empty:
            return []
        new_ids = self._sample_candidates(grid, clearance, window, frontier)
        self._connect(grid, clearance, window, new_ids)
        self._vis.refresh(grid, frontier, self.poses, window, new_ids, new_occupied, occupied_from_free, informative)
        return new_ids

    def resample_near(self, grid: np.ndarray, clearance: ClearanceField, seeds_flat: np.ndarray,
                      frontier: np.ndarray, *, informative: np.ndarray | None = None) -> list[int]:
        """Sample viewpoints near given cells (unresolved targets no candidate observes) and wire them in.

        Sampling near newly exposed frontiers alone can leave a target that every remaining candidate misses (its
        neighbourhood was sampled before, and the nodes there are visited); this gives such targets their own
        candidates. Returns the new node ids.
        """
        if seeds_flat.size == 0:
            return []
        seeds = np.zeros(self.spec.shape, dtype=bool)
        rows, cols = np.divmod(seeds_flat, self.spec.cols)
        seeds[rows, cols] = True
        window = Window.bounding(rows, cols)
        new_ids = self._sample_candidates(grid, clearance, window, seeds, keep=True)
        self._connect(grid, clearance, window, new_ids)
        self._vis.refresh(grid, frontier, self.poses, window, new_ids, np.empty(0, dtype=np.int64), None, informative)
        return new_ids

    def add_visited(self, grid: np.ndarray, clearance: ClearanceField, frontier: np.ndarray, pose, *,
                    informative: np.ndarray | None = None) -> int:
        """Add a visited viewpoint at ``pose`` where the scout is (not one of ours: a recorded drive's), with the
        edges and the Vis(v) of a new node; returns its id."""
        nid = self.add_node(pose, visited=True)
        row, col = self.spec.cell_of(float(pose[0]), float(pose[1]))
        window = Window.bounding(np.array([row]), np.array([col]))
        self._connect(grid, clearance, window, [nid])
        self._vis.refresh(grid, frontier, self.poses, window, [nid], np.empty(0, dtype=np.int64), None, informative)
        return nid

    def _sample_candidates(self, grid, clearance, window: Window, frontier: np.ndarray,
                           keep: bool = False) -> list[int]:
        spec = self.spec
        reach = int(math.ceil(self.sample_radius_m / spec.resolution_m))
        area = window.padded(reach, spec)
        front = frontier[area.slices]
        if not front.any():
            return []
        # free cells within the sampling radius of a frontier cell of the changed area
        rows, cols, near_r, near_c = self._near_frontier(area, front, keep)
        free = grid[area.slices][rows, cols] == FREE
        rows, cols, near_r, near_c = rows[free], cols[free], near_r[free], near_c[free]
        if rows.size == 0:
            return []
        x, y = spec.center_of(rows + area.row0, cols + area.col0)
        fx, fy = spec.center_of(near_r + area.row0, near_c + area.col0)
        yaw = np.arctan2(fy - y, fx - x)                 # a viewpoint looks at its nearest frontier cell
        pick = self._first_not_redundant(x, y, yaw, self.rng.permutation(rows.size), 8 * self.candidates_per_update)
        rows, cols, x, y, fx, fy, yaw = (a[pick] for a in (rows, cols, x, y, fx, fy, yaw))
        ok = classify_rotations(grid, spec, self.masks, x, y, clearance) == T_FREE
        x, y, fx, fy, yaw = x[ok], y[ok], fx[ok], fy[ok], yaw[ok]
        # greedy thinning in random order: a candidate conflicts with an earlier kept one it would duplicate
        conflict = (np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :]) < self.spacing_m) & \
            self._same_view(yaw[:, None] - yaw[None, :])
        blocked = np.zeros(x.shape[0], dtype=bool)
        chosen: list[int] = []
        for i in range(x.shape[0]):                      # over at most 8 K candidates, not over cells
            if len(chosen) >= self.candidates_per_update:
                break
            if blocked[i]:
                continue
            blocked |= conflict[i]
            chosen.append(self.add_node((x[i], y[i], yaw[i])))
        return chosen

    def _near_frontier(self, area: Window, front: np.ndarray, keep: bool) -> tuple[np.ndarray, ...]:
        """The cells of ``area`` within the sampling radius of a cell of ``front`` (in row-major order), and the
        nearest such cell of each (rows and columns within ``area``), by a distance transform of the area.

        It depends on ``area`` and ``front`` alone, so the last resampling's (``keep``) is kept: a resampling near
        the same targets as the last one (most decisions of a Phase 1 whose targets no viewpoint sees) needs no
        transform. The sampling after each scan, near the frontier it changed, neither reads nor replaces it: its
        area is new every time."""
        key = (area.row0, area.row1, area.col0, area.col1, self.sample_radius_m)
        packed = np.packbits(front).tobytes() if keep else b""
        if keep and self._near is not None and self._near[0] == key and self._near[1] == packed:
            return self._near[2]
        dist, (near_r, near_c) = ndimage.distance_transform_edt(~front, return_indices=True)
        rows, cols = np.nonzero(dist * self.spec.resolution_m <= self.sample_radius_m)
        out = (rows.astype(np.int32), cols.astype(np.int32), near_r[rows, cols], near_c[rows, cols])
        # kept only while small (16 bytes a cell): a resampling over every frontier of a large map is not
        if keep:
            self._near = (key, packed, out) if rows.size <= _NEAR_KEPT_CELLS else None
        return out

    def _first_not_redundant(self, x, y, yaw, order: np.ndarray, count: int) -> np.ndarray:
        """The first ``count`` entries of ``order`` (a random permutation) whose candidate is not redundant: a
        uniform sample of the non-redundant candidates, tested in chunks that double in size, so a large area
        costs a few small queries instead of one over every eligible cell."""
        picked: list[np.ndarray] = []
        have, start, chunk = 0, 0, 4 * max(count, 1)
        while have < count and start < order.size:      # over chunks, O(log(cells)) of them
            part = order[start:start + chunk]
            part = part[~self._redundant(x[part], y[part], yaw[part])][: count - have]
            picked.append(part)
            have += part.size
            start += chunk
            chunk *= 2
        return np.concatenate(picked) if picked else np.empty(0, dtype=np.int64)

    def _redundant(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """A candidate within the spacing of an existing viewpoint that looks the same way (within half the field
        of view; any way for a full-circle sensor) would observe nothing new. Every node within the spacing is
        checked, by one pair query between two k-d trees."""
        out = np.zeros(x.shape[0], dtype=bool)
        if not len(self) or x.size == 0:
            return out
        cand = cKDTree(np.column_stack([x, y]), balanced_tree=False, compact_nodes=False)
        pairs = cand.sparse_distance_matrix(self._tree(), self.spacing_m * (1 - 1e-12), output_type="ndarray")
        same_way = self._same_view(yaw[pairs["i"]] - self.poses[pairs["j"], 2])
        out[pairs["i"][same_way]] = True
        return out

    def _same_view(self, delta_yaw: np.ndarray) -> np.ndarray:
        """Two headings look the same way: within half the field of view, or always for a full-circle sensor."""
        if self.sensor.fov_rad >= 2 * math.pi - 1e-9:
            return np.ones(np.shape(delta_yaw), dtype=bool)
        return _angle(delta_yaw) < self.sensor.fov_rad / 2

    def _tree(self) -> cKDTree:
        """A k-d tree of the node positions, rebuilt only after nodes were added."""
        if self._kdtree is None or self._kdtree.n != len(self):
            self._kdtree = cKDTree(self.poses[:, :2])
        return self._kdtree

    def _connect(self, grid, clearance, window: Window, new_ids: list[int]) -> None:
        if len(self) < 2:
            return
        tree = self._tree()
        pairs: set[tuple[int, int]] = set()
        for nid in new_ids:
            for other in tree.query_ball_point(self.poses[nid, :2], self.edge_radius_m):
                if other != nid:
                    pairs.add((min(nid, other), max(nid, other)))
        # pending edges whose segment passes the changed area may have become decidable
        grow = self.masks.reach_m
        x0, y0 = self.spec.center_of(window.row0, window.col0)
        x1, y1 = self.spec.center_of(window.row1 - 1, window.col1 - 1)
        for u, v in self._pending:
            (ax, ay), (bx, by) = self.poses[u, :2], self.poses[v, :2]
            if min(ax, bx) - grow <= x1 and max(ax, bx) + grow >= x0 and min(ay, by) - grow <= y1 and \
                    max(ay, by) + grow >= y0:
                pairs.add((u, v))
        pairs -= {p for p in pairs if p in self._tried and p not in self._pending}
        if not pairs:
            return
        todo = sorted(pairs)
        ends = np.array(todo)
        states = classify_segments(grid, self.spec, self.masks, self.poses[ends[:, 0], :2], self.poses[ends[:, 1], :2],
                                   clearance)
        for (u, v), state in zip(todo, states):
            self._tried.add((u, v))
            if state == T_FREE:
                self.add_edge(u, v)
                self._pending.discard((u, v))
            elif state == T_UNKNOWN:
                self._pending.add((u, v))
            else:
                self._pending.discard((u, v))

    # -- queries -----------------------------------------------------------------------------------------------
    def distances_from(self, source: int) -> tuple[np.ndarray, np.ndarray]:
        """d*(v) [m] of every node from ``source`` (inf where unreachable) and the shortest-path predecessors
        (-9999 at the source and unreachable nodes): one Dijkstra over the CSR adjacency (scipy.sparse.csgraph)."""
        return dijkstra(self.adjacency(), directed=False, indices=source, return_predecessors=True)

    @staticmethod
    def path_to(pred: np.ndarray, target: int) -> list[int]:
        """The node path from the Dijkstra source to ``target`` through the predecessors of :meth:`distances_from`."""
        path = [int(target)]
        while pred[path[-1]] >= 0:                     # over the path's nodes, not cells
            path.append(int(pred[path[-1]]))
        return path[::-1]

    def adjacency(self) -> csr_matrix:
        """E_S as a sparse matrix of edge lengths [m], upper triangle (u < v), for the undirected searches of
        scipy.sparse.csgraph (cached until the graph changes)."""
        if self._adjacency is None:
            n = len(self)
            e = self.edges_array()
            w = self.edge_lengths_m()
            # one entry per edge (u < v): the undirected Dijkstra of scipy.sparse.csgraph reads both directions
            self._adjacency = csr_matrix((w, (e[:, 0], e[:, 1])), shape=(n, n))
        return self._adjacency

    def path_poses(self, node_path: list[int]) -> np.ndarray:
        """Poses (n, 3) of a node path: heading along each segment, the target's own heading at the end."""
        pts = self.poses[node_path, :2]
        out = np.zeros((len(node_path), 3))
        out[:, :2] = pts
        if len(node_path) > 1:
            d = np.diff(pts, axis=0)
            out[:-1, 2] = np.arctan2(d[:, 1], d[:, 0])
        out[-1, 2] = self.poses[node_path[-1], 2]
        return out

    def edges_array(self) -> np.ndarray:
        """E_S as (e, 2) node ids (u < v), in the order the edges were added."""
        return self._edges[: len(self._edge_row)].copy()

    def edge_lengths_m(self) -> np.ndarray:
        """The length [m] of each edge of :meth:`edges_array`, in the same order."""
        return self._edge_w[: len(self._edge_row)].copy()


def _angle(delta):
    """Absolute angle difference folded into [0, pi]."""
    return np.abs((np.asarray(delta) + np.pi) % (2 * np.pi) - np.pi)


__all__ = ["ScoutGraph", "SensorModel", "T_FREE", "T_OBSTRUCTED", "T_UNKNOWN"]
