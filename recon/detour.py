"""Optimistic worker connections: where a detour between two goal components could still run.

Phase 2 must observe the places that decide whether the worker can get from one goal component to the next.
Planning under the free-space assumption (as D* Lite navigates unknown terrain) names them: the worker's
inscribed disk may stand wherever no observed obstacle is within its radius (scoutworker.recon.infeasibility's possible
cells, unknown cells included), and the shortest disk paths between the components through those cells are
the cheapest connections the map still allows. Their unknown cells are what the scout must look at: each
observation either confirms a stretch of the connection or closes it, and the next shortest one takes over.
When none is left the goals are separated (``infeasible_proven``).

The disk is a loose test for a rectangular worker, and the proof's margins make it looser (a disk fits any
opening within two cell diagonals of its diameter). With the worker's masks, a corridor cell whose
surroundings are all observed is closed when no pose of the validator's worker fits there at any heading: a
doorway narrower than the worker, seen whole, stops drawing the scout, and the next shortest connection
takes over. Such a cell can hold no pose of a certified route, so the test only steers; the proof keeps the
disk.

Distances run on a coarse copy of the possible cells, 8-connected, so a decision pays for a small graph. A coarse
cell is passable when any of its fine cells is possible (optimistic), and coarse cells are no wider than keeps
possible cells on the two sides of a one-cell wall in blocks that are not neighbours, unless the map is so large
that the coarse graph would exceed its node cap; then neighbouring blocks may hold possible cells on either side
of a wall, and the coarse graph steps through it or cuts a corner the disk cannot pass. With ``block_joins`` (the
planner setting ``detour_block_joins``; off, since it makes worker-as-scout travel more on urban_large and on a
held-out map, docs/maps.md), wider blocks are joined only where a fine step (8-neighbours) joins a possible cell
of one to a possible cell of the other, so every fine path still runs along coarse edges and neither happens on a
block's side. A wall thinner than a block that runs inside one is crossed either way: the band may point at an
opening that is not there, until the cells on one side of the wall are no longer possible.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .footprint import FootprintMasks
from .grid import FREE, OCCUPIED, UNKNOWN, GridSpec
from .infeasibility import PossibleRegions

#: Off the map, in the fit test's copy of the grid (no cell value: closed like an occupied cell, not unknown).
_OFF_MAP = np.int8(-2)

#: Steps of the coarse graph (one of each opposite pair): 4- and 8-neighbours.
_STEPS = ((0, 1), (1, 0), (1, 1), (1, -1))


def sound_block_cells(spec: GridSpec, radius_m: float) -> int:
    """The widest block (fine cells per side) whose coarse neighbours cannot join possible cells on the two sides
    of a one-cell wall. Possible cells keep ``radius - sqrt(2) res`` from every obstacle cell, so two on opposite
    sides of a wall are at least twice that apart; any two cells of coarse neighbours lie within sqrt(8) blocks
    of each other, so blocks that small cannot join them."""
    res = spec.resolution_m
    return max(1, int(math.floor(2 * (radius_m - math.sqrt(2) * res) / (math.sqrt(8) * res) - 1e-9)))


def block_cells(spec: GridSpec, radius_m: float, max_nodes: int) -> int:
    """Fine cells per coarse cell side: the sound size (:func:`sound_block_cells`), or wider where the map is so
    large that the coarse graph would exceed ``max_nodes``."""
    cap = int(math.ceil(math.sqrt(spec.rows * spec.cols / max(1, max_nodes))))
    return max(sound_block_cells(spec, radius_m), cap)


def _on_shortest(da: np.ndarray, db: np.ndarray, best: float) -> np.ndarray:
    """The cells on a path no longer than the shortest, ``best``, to a quarter block (equal lengths up to
    rounding), from the distances to both ends."""
    return da + db <= best + 0.25


class DetourBands:
    """Shortest optimistic disk paths between goal components, as bands of fine cells; see the module text.

    The coarse graph's edges are laid out once; when the possible cells change (``version``) only their
    weights are refreshed (inf where an end closed), and distances from a source set are kept until then.
    """

    def __init__(self, spec: GridSpec, radius_m: float, *, max_nodes: int = 65536,
                 masks: FootprintMasks | None = None, block_joins: bool = False):
        self.spec = spec
        self._fit = _FitTest(spec, masks) if masks is not None and masks.footprint.heading_dependent else None
        self.b = block_cells(spec, radius_m, max_nodes)
        # blocks wider than the sound size may hold possible cells on both sides of a wall: test their joins
        # (``block_joins``, the planner setting ``detour_block_joins``; off by default, see the module text)
        self._test_joins = block_joins and self.b > sound_block_cells(spec, radius_m)
        self.shape = (-(-spec.rows // self.b), -(-spec.cols // self.b))
        cr, cc = self.shape
        idx = np.arange(cr * cc).reshape(cr, cc)
        srcs, dsts, ws = [], [], []
        self._pair_start = [0]                                     # each step's first pair (one per edge, undirected)
        for dr, dc in _STEPS:
            a = (slice(0, cr - dr), slice(max(0, -dc), cc - max(0, dc)))
            b = (slice(dr, cr), slice(max(0, dc), cc - max(0, -dc)))
            srcs.append(idx[a].reshape(-1))
            dsts.append(idx[b].reshape(-1))
            ws.append(np.full(srcs[-1].size, math.hypot(dr, dc)))
            self._pair_start.append(self._pair_start[-1] + srcs[-1].size)
        # both directions stored, so the searches run directed (an undirected one transposes the graph each call)
        src, dst, w = np.concatenate(srcs + dsts), np.concatenate(dsts + srcs), np.concatenate(ws + ws)
        pairs = self._pair_start[-1]
        order = np.lexsort((dst, src))                             # CSR order, so weights can be set in place
        self._src, self._dst, self._w = src[order], dst[order], w[order]
        if self._test_joins:                                       # each pair's two edges, and which are open
            self._edges_of_pair = np.argsort((np.arange(2 * pairs) % pairs)[order], kind="stable").reshape(pairs, 2)
            self._pair_open = np.ones(pairs, dtype=bool)
        n = cr * cc
        self._graph = csr_matrix((self._w.copy(), self._dst, np.searchsorted(self._src, np.arange(n + 1))),
                                 shape=(n, n))
        key = self._src * n + self._dst                            # sorted: CSR order
        self._reverse = np.searchsorted(key, self._dst * n + self._src)   # the edge back, for closing a node
        self._centres = np.stack(np.divmod(np.arange(n), cc), axis=1).astype(float)
        self._version: int | None = None                          # the possible cells' version weighted
        self._passable = np.zeros(0, dtype=bool)                   # coarse cells open, once weighted
        self._distances: dict[bytes, np.ndarray] = {}
        self._last: dict | None = None                             # the last band's coarse cells, for reuse
        self._closed_since = np.zeros(0, dtype=np.int64)           # coarse cells closed since the last band
        self._hint = 0.0                                           # the last length found, as a search limit

    # -- the coarse graph --------------------------------------------------------------------------------------
    def _open_blocks(self, possible: np.ndarray, R0: int, R1: int, C0: int, C1: int) -> np.ndarray:
        """The fine cells of blocks [R0, R1) x [C0, C1) a disk path may use (possible, and not a cell the
        worker is known to misfit), as (rows, b, cols, b); off the map is closed."""
        b = self.b
        padded = np.zeros(((R1 - R0) * b, (C1 - C0) * b), dtype=bool)
        part = possible[R0 * b:R1 * b, C0 * b:C1 * b]
        if self._fit is not None:
            part = part & ~self._fit.misfit[R0 * b:R1 * b, C0 * b:C1 * b]
        padded[:part.shape[0], :part.shape[1]] = part
        return padded.reshape(R1 - R0, b, C1 - C0, b)

    def _coarse(self, possible: np.ndarray,
                box: tuple[int, int, int, int] | None = None) -> tuple[np.ndarray, tuple[int, int]]:
        """Coarse cells holding a possible cell the worker is not known to misfit (flat), or only those of the
        blocks over the fine ``box``, as a (rows, cols) array with its first block (R0, C0)."""
        b = self.b
        r0, r1, c0, c1 = box if box is not None else (0, possible.shape[0], 0, possible.shape[1])
        R0, R1, C0, C1 = r0 // b, -(-r1 // b), c0 // b, -(-c1 // b)
        return np.asarray(self._open_blocks(possible, R0, R1, C0, C1).any(axis=(1, 3))), (R0, C0)

    def _joined(self, possible: np.ndarray, R0: int, R1: int, C0: int, C1: int) -> tuple[np.ndarray, np.ndarray]:
        """The pairs of neighbouring blocks with both blocks in [R0, R1) x [C0, C1), and for each whether a fine
        step (8-neighbours) joins an open cell of one to an open cell of the other. Every fine path runs through
        blocks joined so, so the coarse graph stays optimistic; without the test, blocks larger than the sound
        size (a large map's node cap) let the graph step through a thin wall or cut a building's corner."""
        o = self._open_blocks(possible, R0, R1, C0, C1)
        cr, cc = self.shape
        rows, cols = np.arange(R0, R1), np.arange(C0, C1)
        ids, joined = [], []

        def near(cells: np.ndarray, axis: int) -> np.ndarray:   # a cell or its neighbour along the block side
            out = cells.copy()
            lo, hi = [slice(None)] * cells.ndim, [slice(None)] * cells.ndim
            lo[axis], hi[axis] = slice(None, -1), slice(1, None)
            out[tuple(lo)] |= cells[tuple(hi)]
            out[tuple(hi)] |= cells[tuple(lo)]
            return out

        for k, (dr, dc) in enumerate(_STEPS):
            if dr == 0:          # right: the last column of A and the first of B, rows one apart at most
                ok = (o[:, :, :-1, -1] & near(o[:, :, 1:, 0], 1)).any(axis=1)
                ar, ac = rows, cols[:-1]
            elif dc == 0:        # down
                ok = (o[:-1, -1, :, :] & near(o[1:, 0, :, :], 2)).any(axis=2)
                ar, ac = rows[:-1], cols
            elif dc == 1:        # down and right: the corner cells
                ok = o[:-1, -1, :-1, -1] & o[1:, 0, 1:, 0]
                ar, ac = rows[:-1], cols[:-1]
            else:                # down and left
                ok = o[:-1, -1, 1:, 0] & o[1:, 0, :-1, -1]
                ar, ac = rows[:-1], cols[1:]
            width = cc - abs(dc)
            ids.append((self._pair_start[k] + ar[:, None] * width + (ac[None, :] - max(0, -dc))).reshape(-1))
            joined.append(ok.reshape(-1))
        return np.concatenate(ids), np.concatenate(joined)

    def _close_pairs(self, possible: np.ndarray, R0: int, R1: int, C0: int, C1: int) -> bool:
        """Test the pairs of blocks touching [R0, R1) x [C0, C1) (:meth:`_joined`) and close those no fine step
        joins any more; True when one closed. Blocks no wider than the sound size need no test (a one-cell wall
        already keeps its two sides in blocks that are not neighbours)."""
        if not self._test_joins:
            return False
        cr, cc = self.shape
        ids, joined = self._joined(possible, max(0, R0 - 1), min(cr, R1 + 1), max(0, C0 - 1), min(cc, C1 + 1))
        closed = ids[~joined & self._pair_open[ids]]
        if closed.size == 0:
            return False
        self._pair_open[closed] = False
        edges = self._edges_of_pair[closed].reshape(-1)
        self._graph.data[edges] = np.inf
        self._closed_since = np.concatenate([self._closed_since, self._src[edges]])
        self._distances = {}
        return True

    def _refresh(self, regions: PossibleRegions) -> None:
        """Bring the weights up to the possible cells. They only ever close, so only the blocks over the window
        that changed are looked at, a coarse cell that closed has its edges set to inf both ways, a pair of
        blocks no fine step joins any more has its edge set to inf, and nothing else changes."""
        if regions.version == self._version:
            return
        if self._version is None:
            ok = self._coarse(regions.possible)[0].reshape(-1)
            self._graph.data[:] = np.where(ok[self._src] & ok[self._dst], self._w, np.inf)
            self._passable = ok
            self._close_pairs(regions.possible, 0, self.shape[0], 0, self.shape[1])
            self._last = None
        else:
            ok = self._passable.copy()
            box = regions.changed_since(self._version)
            if box is not None:
                part, (R0, C0) = self._coarse(regions.possible, box)
                ok.reshape(self.shape)[R0:R0 + part.shape[0], C0:C0 + part.shape[1]] &= part
            self._close_coarse(np.flatnonzero(self._passable & ~ok))
            if box is not None:
                self._close_pairs(regions.possible, R0, R0 + part.shape[0], C0, C0 + part.shape[1])
        self._passable = ok
        self._version = regions.version
        self._distances = {}

    def _block(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """The coarse cells (flat) holding fine cells (rows, cols)."""
        return rows // self.b * self.shape[1] + cols // self.b

    def _sources(self, points_xy: np.ndarray) -> np.ndarray:
        r, c = self.spec.cell_of(points_xy[:, 0], points_xy[:, 1])
        inside = self.spec.in_bounds(r, c)
        cells = np.unique(self._block(r[inside], c[inside]))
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

        The last band is reused where that is exact (:meth:`_reuse`). Otherwise the search from ``sa`` runs out to
        a limit (from the straight-line distance, or the last length), doubled until it reaches ``sb``, and the
        one from ``sb`` out to the length found: exact, and only the disk the paths can use is searched. Each
        search starts only from the sources within its limit of the other end in a straight line (a path is no
        shorter): a large component far from the other end adds nothing to search from."""
        last = self._last
        kept = self._reuse(last, sa, sb) if last is not None else None
        self._closed_since = self._closed_since[:0]
        if kept is not None:
            return kept
        best = np.inf
        if sa.size and sb.size:
            gap_a, _ = cKDTree(self._centres[sb]).query(self._centres[sa])   # straight line to the other end
            gap_b, _ = cKDTree(self._centres[sa]).query(self._centres[sb])
            longest = math.sqrt(2) * float(self._passable.sum())          # no simple path is longer
            limit = max(1.5 * float(gap_a.min()), self._hint) + 2.0
            while True:
                limit = limit if limit < longest else np.inf
                da = self._distance_from(sa[gap_a <= limit], limit)
                best = float(da[sb].min())
                if np.isfinite(best) or not np.isfinite(limit):
                    break
                limit *= 2.0
        if not np.isfinite(best):
            self._last = None
            return np.zeros(self.shape, dtype=bool), best
        if limit < best + 0.5:
            limit = best + 0.5
            da = self._distance_from(sa[gap_a <= limit], limit)
        db = self._distance_from(sb[gap_b <= best + 0.5], limit=best + 0.5)   # cells on paths as short
        coarse = _on_shortest(da, db, best)
        self._hint = best
        # the sources left out of each search, for the bound its distances give (:meth:`_reuse`)
        self._last = {"sa": sa, "sb": sb, "coarse": coarse, "best": best, "da": da, "db": db,
                      "unsearched_a": sa[gap_a > limit], "unsearched_b": sb[gap_b > best + 0.5]}
        return coarse.reshape(self.shape), best

    def _reuse(self, last: dict, sa: np.ndarray, sb: np.ndarray) -> tuple[np.ndarray, float] | None:
        """The band from the last one where that is exact, else None. Cells only ever close, so the last
        searches' distances are lower bounds of today's, and a path no longer than the last shortest lies in
        the last band. Hence, when the sources only grew (one end at a time) and the new ones lie farther than
        the band's slack from the other end, no new path is as short; and when cells of the band closed, the
        paths left of the same length, if any, are found within the band alone, a graph of a few blocks."""
        best = last["best"]
        for now, then, other_now, other_then, reach, unsearched in (
                (sa, last["sa"], sb, last["sb"], last["db"], last["unsearched_b"]),
                (sb, last["sb"], sa, last["sa"], last["da"], last["unsearched_a"])):
            if np.array_equal(now, then):
                continue
            if reach is None or not np.array_equal(other_now, other_then) or not np.isin(then, now).all():
                return None                                  # a source gone, both ends grew, or no bound kept
            new = np.setdiff1d(now, then)
            if (reach[new] <= best + 0.25).any():
                return None                                  # a new source may start a path as short
            if unsearched.size and (cKDTree(self._centres[unsearched]).query(self._centres[new])[0]
                                    <= best + 0.25).any():
                return None                                  # ... to a source the search left out
        coarse = last["coarse"]
        if coarse[self._closed_since].any():
            cells = np.flatnonzero(coarse & self._passable)
            at = np.full(coarse.size, -1, dtype=np.int64)
            at[cells] = np.arange(cells.size)
            ia, ib = at[sa], at[sb]
            ia, ib = ia[ia >= 0], ib[ib >= 0]
            if ia.size == 0 or ib.size == 0:
                return None
            sub = self._graph[cells][:, cells]
            da = dijkstra(sub, directed=True, indices=ia, min_only=True, limit=best + 0.5)
            if not da[ib].min() <= best * (1 + 1e-12):
                return None                                  # every shortest path closed: search the graph
            db = dijkstra(sub, directed=True, indices=ib, min_only=True, limit=best + 0.5)
            coarse = np.zeros(coarse.size, dtype=bool)
            coarse[cells[_on_shortest(da, db, best)]] = True
        # distances from an end that grew no longer bound those from its sources
        self._last = dict(last, sa=sa, sb=sb, coarse=coarse,
                          da=last["da"] if np.array_equal(sa, last["sa"]) else None,
                          db=last["db"] if np.array_equal(sb, last["sb"]) else None)
        return coarse.reshape(self.shape), best

    def _close_misfits(self, coarse: np.ndarray, possible: np.ndarray, grid: np.ndarray) -> bool:
        """Test the possible cells of the band's blocks for the worker's fit (see the module text) and close the
        blocks left without a cell it fits in; True when one closed (the band must be searched again)."""
        b, fit = self.b, self._fit
        assert fit is not None                              # called with the fit test only
        rs, cs = np.nonzero(coarse)
        di, dj = np.divmod(np.arange(b * b), b)
        fine_r = (rs[:, None] * b + di[None, :]).reshape(-1)
        fine_c = (cs[:, None] * b + dj[None, :]).reshape(-1)
        inside = (fine_r < self.spec.rows) & (fine_c < self.spec.cols)
        fine_r, fine_c = fine_r[inside], fine_c[inside]
        keep = possible[fine_r, fine_c]
        fit.test(grid, fine_r[keep] * self.spec.cols + fine_c[keep])
        ok = (keep & ~fit.misfit[fine_r, fine_c]).reshape(-1)
        block = np.repeat(rs * self.shape[1] + cs, b * b)[inside]
        alive = np.zeros(self._passable.size, dtype=bool)
        alive[block[ok]] = True
        closed = np.unique(block[~alive[block]])
        if closed.size:
            self._close_coarse(closed)
        joins_closed = self._close_pairs(possible, int(rs.min()), int(rs.max()) + 1, int(cs.min()), int(cs.max()) + 1)
        return bool(closed.size) or joins_closed

    def _close_coarse(self, closed: np.ndarray) -> None:
        """Close coarse cells: their edges to inf both ways, kept distances dropped."""
        indptr = self._graph.indptr
        starts, counts = indptr[closed], indptr[closed + 1] - indptr[closed]
        out = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
        self._graph.data[out] = np.inf
        self._graph.data[self._reverse[out]] = np.inf
        self._passable[closed] = False
        self._closed_since = np.concatenate([self._closed_since, closed])
        self._distances = {}

    def occupied_from_free(self, cells: np.ndarray) -> None:
        """Observed free cells (flat) turned occupied: the worker's fit is tested again around them (a cell the
        worker fitted in may no longer fit; a misfit stays one)."""
        if self._fit is not None and cells.size:
            self._fit.forget(cells)

    # -- distances ---------------------------------------------------------------------------------------------
    def distance_to(self, regions: PossibleRegions, targets_flat: np.ndarray, points_xy: np.ndarray,
                    limit_m: float = np.inf) -> np.ndarray:
        """The optimistic disk distance [m] from each point of ``points_xy`` to the nearest of the fine cells
        ``targets_flat``, along the coarse graph (inf where no disk path joins them, or where it is longer than
        ``limit_m``, the search's reach): how far a robot of this disk must go round the obstacles observed so far,
        unknown cells counting as open. Blocks are whole coarse cells, so a distance is short of the fine one by
        up to a block diagonal at each end."""
        self._refresh(regions)
        r, c = np.divmod(np.asarray(targets_flat, dtype=np.int64), self.spec.cols)
        cells = np.unique(self._block(r, c))
        step_m = self.b * self.spec.resolution_m
        d = self._distance_from(cells[self._passable[cells]], limit_m / step_m)
        pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
        pr, pc = self.spec.cell_of(pts[:, 0], pts[:, 1])
        inside = self.spec.in_bounds(pr, pc)
        out = np.full(pts.shape[0], np.inf)
        out[inside] = d[self._block(pr[inside], pc[inside])]
        return out * step_m

    def longest_m(self) -> float:
        """No disk path on the coarse graph is longer [m] (a bound for :meth:`distance_to`'s reach)."""
        return math.sqrt(2) * float(max(1, self._passable.sum())) * self.b * self.spec.resolution_m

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
        while True:
            coarse, best = self._coarse_band(sa, sb)
            if not np.isfinite(best) or self._fit is None or not self._close_misfits(coarse, possible, grid):
                break
            sa, sb = sa[self._passable[sa]], sb[self._passable[sb]]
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
        if self._fit is not None:
            centre &= ~self._fit.misfit[r0:r1, c0:c1]
        # the worker's sweep: within ``width_m`` of the centre without crossing an occupied cell (geodesic
        # dilation), so cells behind a wall the corridor runs along are not part of it
        steps = int(round(width_m / spec.resolution_m))
        if steps:
            centre = ndimage.binary_dilation(centre, iterations=steps, mask=grid[r0:r1, c0:c1] != OCCUPIED)
        r, c = np.nonzero(centre)
        return (r + r0) * spec.cols + (c + c0), best * b * spec.resolution_m


class _FitTest:
    """Where no pose of the worker fits at any heading (see the module text), for cells whose surroundings are
    observed. A misfit is final, since occupied cells stay occupied; a fit holds until a free cell around it turns
    occupied (:meth:`forget`), and is not tested again before.

    A cell misfits when, at every heading bin, the cells that every mask of the bin covers (whatever the pose's
    place in the cell) hold an occupied cell: then every pose of the cell's bins meets one, and no pose the
    validator samples lies in the cell."""

    def __init__(self, spec: GridSpec, masks: FootprintMasks):
        self.spec = spec
        h, n = masks.heading_bins, masks.subcells
        cores = []
        for k in range(h):
            bins = [set(map(tuple, masks.offsets[k, sy, sx, :masks.lengths[k, sy, sx]].tolist()))
                    for sy in range(n) for sx in range(n)]
            cores.append(sorted(set.intersection(*bins)))
        width = max(len(c) for c in cores)
        self._cores = np.array([c + [c[0]] * (width - len(c)) for c in cores], dtype=np.int64)   # (H, M, 2)
        self._around = np.array(sorted(set().union(*map(set, cores))), dtype=np.int64)   # every cell tested
        self.misfit = np.zeros(spec.shape, dtype=bool)
        self._done = np.zeros(spec.shape, dtype=bool)

    def test(self, grid: np.ndarray, cells: np.ndarray) -> None:
        """Test the cells (flat) not tested yet whose surroundings hold no unknown cell (into :attr:`misfit`)."""
        spec = self.spec
        r, c = np.divmod(cells, spec.cols)
        todo = ~self._done[r, c] & (grid[r, c] == FREE)        # an unknown cell's surroundings are not observed
        r, c = r[todo], c[todo]
        if r.size == 0:
            return
        # the cells' box grown by the masks' reach, copied once with the map edge as a value of its own, so each
        # gather is one flat take
        reach = int(np.abs(self._around).max())
        r0, c0 = int(r.min()) - reach, int(c.min()) - reach
        h, w = int(r.max()) + reach + 1 - r0, int(c.max()) + reach + 1 - c0
        box = np.full((h, w), _OFF_MAP, dtype=grid.dtype)
        g0, g1 = max(0, r0), min(spec.rows, r0 + h)
        k0, k1 = max(0, c0), min(spec.cols, c0 + w)
        box[g0 - r0:g1 - r0, k0 - c0:k1 - c0] = grid[g0:g1, k0:k1]
        flat, at = box.reshape(-1), (r - r0) * w + (c - c0)
        around = self._around[:, 0] * w + self._around[:, 1]
        known = np.ones(r.size, dtype=bool)
        for part in np.array_split(np.arange(r.size), max(1, r.size // 256)):
            known[part] = ~(flat[at[part, None] + around[None, :]] == UNKNOWN).any(axis=1)
        r, c, at = r[known], c[known], at[known]
        if r.size == 0:
            return
        self._done[r, c] = True
        misfit = np.ones(r.size, dtype=bool)
        cores = self._cores[:, :, 0] * w + self._cores[:, :, 1]
        for k in range(cores.shape[0]):
            still = np.flatnonzero(misfit)
            if still.size == 0:
                break
            values = flat[at[still, None] + cores[k][None, :]]
            hit = (values == OCCUPIED) | (values == _OFF_MAP)          # the map edge is closed
            misfit[still[~hit.any(axis=1)]] = False
        self.misfit[r[misfit], c[misfit]] = True

    def forget(self, cells: np.ndarray) -> None:
        """Cells (flat) turned occupied: test again the cells whose masks may cover them, but the misfits."""
        r, c = np.divmod(np.asarray(cells, dtype=np.int64), self.spec.cols)
        reach = int(np.abs(self._around).max())
        r0, r1 = max(0, int(r.min()) - reach), min(self.spec.rows, int(r.max()) + reach + 1)
        c0, c1 = max(0, int(c.min()) - reach), min(self.spec.cols, int(c.max()) + reach + 1)
        self._done[r0:r1, c0:c1] &= self.misfit[r0:r1, c0:c1]      # their box: a few more tests, never fewer
