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
from scipy.spatial import cKDTree

from .grid import OCCUPIED, GridSpec
from .infeasibility import PossibleRegions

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
        n = cr * cc
        self._graph = csr_matrix((self._w.copy(), self._dst, np.searchsorted(self._src, np.arange(n + 1))),
                                 shape=(n, n))
        key = self._src * n + self._dst                            # sorted: CSR order
        self._reverse = np.searchsorted(key, self._dst * n + self._src)   # the edge back, for closing a node
        self._centres = np.stack(np.divmod(np.arange(n), cc), axis=1).astype(float)
        self._version: object = None
        self._passable: np.ndarray | None = None
        self._distances: dict[bytes, np.ndarray] = {}
        self._last: dict | None = None                             # the last band's coarse cells, for reuse
        self._closed_since = np.zeros(0, dtype=np.int64)           # coarse cells closed since the last band
        self._hint = 0.0                                           # the last length found, as a search limit

    # -- the coarse graph --------------------------------------------------------------------------------------
    def _coarse(self, possible: np.ndarray,
                box: tuple[int, int, int, int] | None = None) -> tuple[np.ndarray, tuple[int, int]]:
        """Coarse cells holding a possible cell (flat), or only those of the blocks over the fine ``box``, as a
        (rows, cols) array with its first block (R0, C0)."""
        b, (cr, cc) = self.b, self.shape
        r0, r1, c0, c1 = box if box is not None else (0, possible.shape[0], 0, possible.shape[1])
        R0, R1, C0, C1 = r0 // b, -(-r1 // b), c0 // b, -(-c1 // b)
        padded = np.zeros(((R1 - R0) * b, (C1 - C0) * b), dtype=bool)
        part = possible[R0 * b:R1 * b, C0 * b:C1 * b]
        padded[:part.shape[0], :part.shape[1]] = part
        return padded.reshape(R1 - R0, b, C1 - C0, b).any(axis=(1, 3)), (R0, C0)

    def _refresh(self, regions: PossibleRegions) -> None:
        """Bring the weights up to the possible cells. They only ever close, so only the blocks over the window
        that changed are looked at, a coarse cell that closed has its edges set to inf both ways, and nothing
        else changes."""
        if regions.version == self._version and self._passable is not None:
            return
        if self._passable is None:
            ok = self._coarse(regions.possible)[0].reshape(-1)
            self._graph.data[:] = np.where(ok[self._src] & ok[self._dst], self._w, np.inf)
            self._last = None
        else:
            ok = self._passable.copy()
            box = regions.changed_since(self._version)
            if box is not None:
                part, (R0, C0) = self._coarse(regions.possible, box)
                ok.reshape(self.shape)[R0:R0 + part.shape[0], C0:C0 + part.shape[1]] &= part
            closed = np.flatnonzero(self._passable & ~ok)
            indptr = self._graph.indptr
            starts, counts = indptr[closed], indptr[closed + 1] - indptr[closed]
            out = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
            self._graph.data[out] = np.inf
            self._graph.data[self._reverse[out]] = np.inf
            self._closed_since = np.concatenate([self._closed_since, closed])
        self._passable = ok
        self._version = regions.version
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

    def _coarse_band(self, sa: np.ndarray, sb: np.ndarray) -> tuple[np.ndarray, float]:
        """The coarse cells on the shortest paths from ``sa`` to ``sb`` (to a quarter block) and their length.

        The last band is kept while its sources are the same and none of its cells closed: closing cells off
        every shortest path removes no shortest path and adds none. Otherwise the search from ``sa`` runs out to a
        limit (from the straight-line distance, or the last length), doubled until it reaches ``sb``, and the
        one from ``sb`` out to the length found: exact, and only the disk the paths can use is searched."""
        key = sa.tobytes() + b"|" + sb.tobytes()
        last = self._last
        if last is not None and last["key"] == key and not last["coarse"][self._closed_since].any():
            self._closed_since = self._closed_since[:0]
            return last["coarse"].reshape(self.shape), last["best"]
        best = np.inf
        if sa.size and sb.size:
            gap, _ = cKDTree(self._centres[sb]).query(self._centres[sa])
            longest = math.sqrt(2) * float(self._passable.sum())          # no simple path is longer
            limit = max(1.5 * float(gap.min()), self._hint) + 2.0
            while True:
                limit = limit if limit < longest else np.inf
                da = self._distance_from(sa, limit)
                best = float(da[sb].min())
                if np.isfinite(best) or not np.isfinite(limit):
                    break
                limit *= 2.0
        if not np.isfinite(best):
            self._last = None
            return np.zeros(self.shape, dtype=bool), best
        if limit < best + 0.5:
            da = self._distance_from(sa, best + 0.5)
        db = self._distance_from(sb, limit=best + 0.5)     # only cells on a path no longer than the shortest
        coarse = da + db <= best + 0.25                     # a quarter block: equal lengths up to rounding
        self._hint = best
        self._last = {"key": key, "coarse": coarse, "best": best}
        self._closed_since = self._closed_since[:0]
        return coarse.reshape(self.shape), best

    # -- bands -------------------------------------------------------------------------------------------------
    def band(self, regions: PossibleRegions, a_xy: np.ndarray, b_xy: np.ndarray, width_m: float,
             grid: np.ndarray) -> tuple[np.ndarray, float]:
        """The corridor of the shortest optimistic disk paths from the points ``a_xy`` to ``b_xy``: fine cells
        (flat indices) within ``width_m`` of a possible cell on one of them, not reached across an occupied
        cell of ``grid``, and the shortest length [m] (inf when there is none). Ties of the coarse metric make
        "the" shortest path a thin bundle of paths."""
        self._refresh(regions)
        possible = regions.possible
        sa = self._sources(np.asarray(a_xy, dtype=float).reshape(-1, 2))
        sb = self._sources(np.asarray(b_xy, dtype=float).reshape(-1, 2))
        coarse, best = self._coarse_band(sa, sb)
        if not np.isfinite(best):
            return np.empty(0, dtype=np.int64), np.inf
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
