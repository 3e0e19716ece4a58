"""Vis(v) of every G_S viewpoint: the informative part of what each one sees, as sorted cell lists and as one
sparse matrix, kept up to date as the map changes."""

from __future__ import annotations

from typing import cast

import numpy as np
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from .grid import GridSpec, Window, informative_cells, with_room
from .visibility import occlude, visible_fans


class VisSets:
    """``cells[v]`` (sorted int32 flat indices) keeps the informative part of Vis(v): the cells that were unknown or
    frontier when it was computed.

    Every gain weighs only cells that are unknown or frontier now (targets, facing frontiers, the informative
    test), and such a cell was unknown or frontier then too (a known cell never becomes unknown again, and a cell
    with an unknown neighbour now had it then), so the gains are exactly those of the whole Vis(v) while the
    sparse products run over a fraction of the cells. Beside each set it keeps what shrinking it needs: how many
    ray entries see each cell, and how many entries of each beam are seen.
    """

    #: Shrink fans for new walls instead of casting them again (False: always cast; tests compare the two).
    shrink_fans = True

    def __init__(self, spec: GridSpec, sensor) -> None:
        self.spec = spec
        self.sensor = sensor
        self.cells: list[np.ndarray] = []
        self._count: list[np.ndarray] = []                 # per cell of cells[v]: how many of v's ray entries see it
        self._seen: list[np.ndarray | None] = []           # per beam of v: how many ray entries it sees
        self._size_buf = np.zeros(0, dtype=np.int64)      # cells[v].size, grown by doubling
        self._matrix: csr_matrix | None = None
        self._ones = np.empty(0, dtype=np.float32)

    def __len__(self) -> int:
        return len(self.cells)

    @property
    def sizes(self) -> np.ndarray:
        """(n,) the size of each cells[v]."""
        return self._size_buf[: len(self.cells)]

    def add(self) -> None:
        """A new viewpoint, which sees nothing until it is refreshed."""
        n = len(self.cells)
        self._size_buf = with_room(self._size_buf, n + 1)
        self._size_buf[n] = 0
        self.cells.append(np.empty(0, dtype=np.int32))
        self._count.append(np.empty(0, dtype=np.int32))
        self._seen.append(None)

    def index(self) -> tuple[np.ndarray, np.ndarray]:
        """All Vis(v) concatenated: (cells, owner node id), read off :meth:`matrix`'s CSR arrays."""
        m = self.matrix()
        return m.indices, np.repeat(np.arange(m.shape[0]), np.diff(m.indptr))

    def matrix(self) -> csr_matrix:
        """Vis as a sparse (nodes x cells) 0/1 matrix: a gain summed over Vis(v) for every v is one product.

        Built without sorting: each Vis(v) is already sorted and unique, so the CSR arrays are the concatenation.
        """
        if self._matrix is None or self._matrix.shape[0] != len(self.cells):
            indptr = np.zeros(len(self.cells) + 1, dtype=np.int32)        # int32 indices: scipy needs no copy
            np.cumsum(self.sizes, out=indptr[1:])
            cells = np.concatenate(self.cells) if self.cells else np.empty(0, dtype=np.int32)
            if self._ones.size < cells.size:            # the matrix's data: ones, shared between rebuilds
                self._ones = np.ones(2 * cells.size, dtype=np.float32)
            self._matrix = csr_matrix((self._ones[: cells.size], cells, indptr),
                                          shape=(len(self.cells), self.spec.rows * self.spec.cols))
        return self._matrix

    def refresh(self, grid, frontier, poses: np.ndarray, window: Window, new_ids: list[int], new_occupied=None,
                occupied_from_free=None, informative=None) -> None:
        """Recompute Vis(v) where the map change may have changed it.

        New nodes, and nodes within range of a known-free cell that turned occupied, are cast in full. A node that
        sees a newly occupied cell it held as unknown only loses what that cell now hides: its fan is shrunk
        (:func:`scoutworker.recon.visibility.occlude`) from the beam prefixes kept beside Vis(v), which gives exactly
        what a full cast would, with no ray cast again.
        """
        r = self.sensor.range_m
        p = poses
        full = np.zeros(len(self.cells), dtype=bool)
        full[np.asarray(new_ids, dtype=np.int64)] = True
        pair_node = pair_cell = np.empty(0, dtype=np.int64)
        if new_occupied is not None:
            if new_occupied.size:
                # nodes added since the matrix was built have an empty Vis yet (and are cast as new anyway)
                held = self._matrix if self._matrix is not None else self.matrix()
                # Vis(v) holds cells within range of v only: test just the rows of nodes near the new cells
                orow, ocol = np.divmod(new_occupied, self.spec.cols)
                ox, oy = self.spec.center_of(orow, ocol)
                q, grow = p[: held.shape[0]], r + 2 * self.spec.resolution_m
                cand = np.flatnonzero((q[:, 0] >= ox.min() - grow) & (q[:, 0] <= ox.max() + grow) &
                                      (q[:, 1] >= oy.min() - grow) & (q[:, 1] <= oy.max() + grow))
                if cand.size:
                    sub = held[cand]
                    hit = np.zeros(self.spec.rows * self.spec.cols, dtype=bool)
                    hit[new_occupied] = True
                    on = hit[sub.indices]
                    pair_node = np.repeat(cand, np.diff(sub.indptr))[on]
                    pair_cell = sub.indices[on].astype(np.int64)
            if occupied_from_free is not None and occupied_from_free.size:
                fr, fc = np.divmod(occupied_from_free, self.spec.cols)
                d, _ = cKDTree(np.column_stack(self.spec.center_of(fr, fc))).query(p[:, :2], distance_upper_bound=r)
                full |= np.isfinite(d)
        else:
            x0, y0 = self.spec.center_of(window.row0, window.col0)
            x1, y1 = self.spec.center_of(window.row1 - 1, window.col1 - 1)
            full |= (p[:, 0] >= x0 - r) & (p[:, 0] <= x1 + r) & (p[:, 1] >= y0 - r) & (p[:, 1] <= y1 + r)
        shrink = np.zeros(len(self.cells), dtype=bool)
        shrink[pair_node] = True
        if not self.shrink_fans:
            full |= shrink
        shrink &= ~full
        if informative is None:
            informative = informative_cells(grid, np.flatnonzero(frontier.reshape(-1)))
        ids = np.flatnonzero(full)
        if ids.size:
            fans = visible_fans(grid, self.spec, p[ids], range_m=r, fov_rad=self.sensor.fov_rad,
                                beams=self.sensor.beams)
            for i, nid in enumerate(ids.tolist()):
                cells = fans.cells[i]
                kept = informative[cells] != 0
                self._store(nid, cells[kept], fans.counts[i][kept], fans.seen[i])
        ids = np.flatnonzero(shrink)
        if ids.size:
            mine = shrink[pair_node]
            self._shrink(ids, poses, pair_node[mine], pair_cell[mine], informative)
        if (full | shrink).any():
            self._matrix = None

    def _store(self, nid: int, cells: np.ndarray, counts: np.ndarray, seen: np.ndarray) -> None:
        self.cells[nid] = cells.astype(np.int32)            # flat indices < 2**31 cells
        self._count[nid] = counts
        self._seen[nid] = seen
        self.sizes[nid] = cells.size

    def _shrink(self, ids: np.ndarray, poses: np.ndarray, pair_node: np.ndarray, pair_cell: np.ndarray,
                informative) -> None:
        """Shrink the fans of nodes ``ids`` for the newly occupied cells each sees (pairs of node id and cell)."""
        rank = np.full(len(self.cells), -1, dtype=np.int64)
        rank[ids] = np.arange(ids.size)
        seen = np.stack(cast(list[np.ndarray], [self._seen[int(i)] for i in ids]))   # ids have been cast
        new_seen, lost_node, lost_cell = occlude(self.spec, poses[ids], seen, rank[pair_node], pair_cell,
                                                 range_m=self.sensor.range_m, fov_rad=self.sensor.fov_rad,
                                                 beams=self.sensor.beams)
        size = self.spec.rows * self.spec.cols
        cells = np.concatenate([self.cells[int(i)] for i in ids]).astype(np.int64)
        counts = np.concatenate([self._count[int(i)] for i in ids]).astype(np.int64)
        owner = np.repeat(np.arange(ids.size), self.sizes[ids])
        keys = owner * size + cells                       # sorted: by node, then by cell
        lost = lost_node * size + lost_cell
        pos = np.minimum(np.searchsorted(keys, lost), keys.size - 1)
        found = keys[pos] == lost                         # entries on cells left out of the informative part drop
        counts -= np.bincount(pos[found], minlength=keys.size)
        kept = (counts > 0) & (informative[cells] != 0)
        per_node = np.cumsum(np.bincount(owner[kept], minlength=ids.size))[:-1]
        for nid, c, k, s in zip(ids.tolist(), np.split(cells[kept], per_node),
                                np.split(counts[kept].astype(np.int32), per_node), new_seen):
            self._store(nid, c, k, s)
