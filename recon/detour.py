"""Optimistic worker connections: where a detour between two goal components could still run.

Phase 2 must observe the places that decide whether the worker can get from one goal component to the next.
Planning under the free-space assumption (as D* Lite navigates unknown terrain) names them: the worker's
inscribed disk may stand wherever no observed obstacle is within its radius (recon.infeasibility's possible
cells, unknown cells included), and the shortest disk paths between the components through those cells are
the cheapest connections the map still allows. Their unknown cells are what the scout must look at: each
observation either confirms a stretch of the connection or closes it, and the next shortest one takes over.
When none is left the goals are separated (``infeasible_proven``).

Distances run on a coarse copy of the possible cells, 8-connected, so a decision pays for a small graph. A coarse cell is passable when any of its fine cells is possible
(optimistic), and coarse cells are no wider than keeps possible cells on the two sides of a one-cell wall in
blocks that are not neighbours, unless the map is so large that the coarse graph would exceed its node cap.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .grid import OCCUPIED, GridSpec

#: Steps of the coarse graph (one of each opposite pair): 4- and 8-neighbours.
_STEPS = ((0, 1), (1, 0), (1, 1), (1, -1))


def block_cells(spec: GridSpec, radius_m: float, max_nodes: int) -> int:
    """Fine cells per coarse cell side. Possible cells keep ``radius - sqrt(2) res`` from every obstacle cell,
    so two on opposite sides of a wall are at least twice that apart; any two cells of coarse neighbours lie
    within sqrt(8) blocks of each other, so blocks that small cannot join them."""
    res = spec.resolution_m
    sound = int(math.floor(2 * (radius_m - math.sqrt(2) * res) / (math.sqrt(8) * res) - 1e-9))
    cap = int(math.ceil(math.sqrt(spec.rows * spec.cols / max(1, max_nodes))))
    return max(1, sound, cap)


class DetourBands:
    """Shortest optimistic disk paths between goal components, as bands of fine cells; see the module text.

    The coarse graph's edges are laid out once; when the possible cells change (``version``) only their
    weights are refreshed (inf where an end closed), and distances from a source set are kept until then.
    """

    def __init__(self, spec: GridSpec, radius_m: float, *, max_nodes: int = 65536):
        self.spec = spec
        self.b = block_cells(spec, radius_m, max_nodes)
        self.shape = (-(-spec.rows // self.b), -(-spec.cols // self.b))
        cr, cc = self.shape
        idx = np.arange(cr * cc).reshape(cr, cc)
        src, dst, w = [], [], []
        for dr, dc in _STEPS:
            a = (slice(0, cr - dr), slice(max(0, -dc), cc - max(0, dc)))
            b = (slice(dr, cr), slice(max(0, dc), cc - max(0, -dc)))
            src.append(idx[a].reshape(-1))
            dst.append(idx[b].reshape(-1))
            w.append(np.full(src[-1].size, math.hypot(dr, dc)))
        # both directions stored, so the searches run directed (an undirected one transposes the graph each call)
        src, dst, w = np.concatenate(src + dst), np.concatenate(dst + src), np.concatenate(w + w)
        order = np.lexsort((dst, src))                             # CSR order, so weights can be set in place
        self._src, self._dst, self._w = src, dst, w
        self._src, self._dst, self._w = self._src[order], self._dst[order], self._w[order]
        self._graph = csr_matrix((self._w.copy(), self._dst, np.searchsorted(self._src, np.arange(cr * cc + 1))),
                                 shape=(cr * cc, cr * cc))
        self._version: object = None
        self._passable: np.ndarray | None = None
        self._distances: dict[bytes, np.ndarray] = {}

    # -- the coarse graph --------------------------------------------------------------------------------------
    def _coarse(self, possible: np.ndarray) -> np.ndarray:
        b, (cr, cc) = self.b, self.shape
        padded = np.zeros((cr * b, cc * b), dtype=bool)
        padded[:possible.shape[0], :possible.shape[1]] = possible
        return padded.reshape(cr, b, cc, b).any(axis=(1, 3)).reshape(-1)

    def _refresh(self, possible: np.ndarray, version: object) -> None:
        if version == self._version and self._passable is not None:
            return
        ok = self._coarse(possible)
        self._graph.data[:] = np.where(ok[self._src] & ok[self._dst], self._w, np.inf)
        self._passable = ok
        self._version = version
        self._distances = {}

    def _sources(self, points_xy: np.ndarray) -> np.ndarray:
        r, c = self.spec.cell_of(points_xy[:, 0], points_xy[:, 1])
        inside = self.spec.in_bounds(r, c)
        cells = np.unique(r[inside] // self.b * self.shape[1] + c[inside] // self.b)
        return cells[self._passable[cells]]

    def _distance_from(self, cells: np.ndarray, limit: float = np.inf) -> np.ndarray:
        """Coarse-graph distance [coarse cells] from the nearest source cell, searched out to ``limit``; inf
        where it cannot reach (or lies beyond the limit)."""
        key = cells.tobytes() + np.float64(limit).tobytes()
        if key not in self._distances:
            if cells.size == 0:
                d = np.full(self._passable.size, np.inf)
            else:
                d = dijkstra(self._graph, directed=True, indices=cells, min_only=True, limit=limit)
            self._distances[key] = d
        return self._distances[key]

    # -- bands -------------------------------------------------------------------------------------------------
    def band(self, possible: np.ndarray, version: object, a_xy: np.ndarray, b_xy: np.ndarray,
             width_m: float, grid: np.ndarray) -> tuple[np.ndarray, float]:
        """The corridor of the shortest optimistic disk paths from the points ``a_xy`` to ``b_xy``: fine cells
        (flat indices) within ``width_m`` of a possible cell on one of them, not reached across an occupied
        cell of ``grid``, and the shortest length [m] (inf when there is none). Ties of the coarse metric make
        "the" shortest path a thin bundle of paths."""
        self._refresh(possible, version)
        sa = self._sources(np.asarray(a_xy, dtype=float).reshape(-1, 2))
        sb = self._sources(np.asarray(b_xy, dtype=float).reshape(-1, 2))
        da = self._distance_from(sa)
        best = float(da[sb].min()) if sb.size else np.inf
        if not np.isfinite(best):
            return np.empty(0, dtype=np.int64), np.inf
        db = self._distance_from(sb, limit=best + 0.5)     # only cells on a path no longer than the shortest
        coarse = (da + db <= best + 0.25).reshape(self.shape)    # a quarter block: equal lengths up to rounding
        # the box of those blocks grown by the width, in whole blocks; every block on it holds a possible cell
        b, spec = self.b, self.spec
        grow = -(-(int(math.ceil(width_m / spec.resolution_m)) + 1) // b)
        rs, cs = np.nonzero(coarse)
        R0, R1 = max(0, rs.min() - grow), min(self.shape[0], rs.max() + 1 + grow)
        C0, C1 = max(0, cs.min() - grow), min(self.shape[1], cs.max() + 1 + grow)
        r0, r1, c0, c1 = R0 * b, min(spec.rows, R1 * b), C0 * b, min(spec.cols, C1 * b)
        blocks = np.repeat(np.repeat(coarse[R0:R1, C0:C1], b, axis=0), b, axis=1)[:r1 - r0, :c1 - c0]
        centre = blocks & possible[r0:r1, c0:c1]
        # the worker's sweep: within ``width_m`` of the centre without crossing an occupied cell (geodesic
        # dilation), so cells behind a wall the corridor runs along are not part of it
        steps = int(round(width_m / spec.resolution_m))
        if steps:
            centre = ndimage.binary_dilation(centre, iterations=steps, mask=grid[r0:r1, c0:c1] != OCCUPIED)
        r, c = np.nonzero(centre)
        return (r + r0) * spec.cols + (c + c0), best * b * spec.resolution_m
