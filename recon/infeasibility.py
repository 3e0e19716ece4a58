"""A proof that the ordered goals cannot be joined by any worker motion, from the observed map alone.

The worker's inscribed disk lies inside its footprint at every heading, so wherever the worker can go, that
disk can. Every occupied cell of the map holds a point of a real obstacle (a beam's return), somewhere in the
cell; unknown cells may be free. A disk centre p is possibly free when no occupied cell lies wholly within the
disk's radius of p. On the grid, p is within half a cell diagonal of its cell's centre c, and the obstacle
point within half a diagonal of the occupied cell's centre, so a possibly free p has its c at least
``radius - sqrt(2) res`` from every occupied cell centre. The cells kept, 8-connected, hold every path of the
worker's disk through space not yet shown closed: two goals in different regions are separated by observed
obstacles the worker cannot cross, whatever the unknown cells hide.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from .grid import OCCUPIED, GridSpec

_EIGHT = np.ones((3, 3), dtype=bool)          # 8-connected regions


def _apart(region: np.ndarray, label: np.ndarray) -> np.ndarray:
    """For cells given by their ``region`` and their ``label`` in a later labelling: does the cell's region carry
    more than one label (it fell apart)?"""
    pairs = np.unique(np.stack([region, label]), axis=1)
    values, counts = np.unique(pairs[0], return_counts=True)
    return np.isin(region, values[counts > 1])


def _threshold_m(radius_m: float, resolution_m: float) -> float:
    # 1 mm for the return's cell: the mapper marks the cell just past the return point
    return radius_m - math.sqrt(2) * resolution_m - 1e-3


def possible_regions(grid: np.ndarray, spec: GridSpec, radius_m: float) -> np.ndarray:
    """Labels (int32, 0 = nowhere) of the 8-connected regions where a disk of ``radius_m`` might stand; the map
    edge is closed."""
    closed = np.pad(grid == OCCUPIED, 1, constant_values=True)
    distance = ndimage.distance_transform_edt(~closed)[1:-1, 1:-1] * spec.resolution_m
    possible = distance >= _threshold_m(radius_m, spec.resolution_m)
    labels, _ = ndimage.label(possible, structure=_EIGHT)
    return labels.astype(np.int32, copy=False)


class PossibleRegions:
    """:func:`possible_regions` kept up to date cell by cell: occupied cells never become free again, so a new
    one only removes the cells within the threshold of it, and nothing else changes.

    Regions only ever shrink or split. Given ``watched`` cells (flat indices: the goals), ``splits`` counts the
    changes that may have cut a region in two where it matters, found inside the change alone: the box of the cells
    it closes grown by a ring of one cell (the sides that are not the map edge), in which a region now reaches
    the ring in two or more pieces, or leaves a watched cell in a piece that does not reach it. A path from a cell
    outside that grown box enters and leaves it through the ring, which the change does not close, so where no
    region of the box split, every two cells still joined before are joined now; a piece closed off inside the
    box changes nothing elsewhere. While ``splits`` stands, the regions of the watched cells stand too (a watched
    cell closed aside), so the whole map need not be labelled again. Without watched cells nothing is counted."""

    def __init__(self, spec: GridSpec, radius_m: float, watched: np.ndarray | None = None):
        self.spec = spec
        self.splits = 0
        self._watched: np.ndarray | None = None
        if watched is not None:
            self._watched = np.zeros(spec.shape, dtype=bool)
            self._watched.reshape(-1)[np.asarray(watched, dtype=np.int64)] = True
        threshold = _threshold_m(radius_m, spec.resolution_m)
        t = threshold / spec.resolution_m                                      # in cells
        n = max(0, int(math.ceil(t)))
        d = np.arange(-n, n + 1)
        dr, dc = np.meshgrid(d, d, indexing="ij")
        self._kernel = np.hypot(dr, dc) * spec.resolution_m < threshold       # the fresh test, term for term
        self._n = n
        # the map edge closes the cells within the threshold of it: a cell's distance to the edge is that to the
        # nearest side, a whole number of cells (as a distance transform of the map padded by a closed ring gives
        # it), so no whole-map transform or float copy is needed
        rows, cols = spec.shape
        near_side = [np.minimum(np.arange(k) + 1, k - np.arange(k)) * spec.resolution_m >= threshold
                     for k in (rows, cols)]
        self.possible = np.logical_and.outer(*near_side) if t > 0 else np.ones(spec.shape, dtype=bool)
        self._labels: np.ndarray | None = None
        self.version = 0                                          # bumped whenever ``possible`` changes
        self._boxes: list[tuple[int, int, int, int]] = []         # the window each version changed, in order

    def close(self, occupied_flat: np.ndarray) -> None:
        """Cells that turned occupied (flat indices): remove every cell within the threshold of them."""
        if occupied_flat.size == 0 or not self._kernel.any():
            return
        r, c = np.divmod(np.asarray(occupied_flat, dtype=np.int64), self.spec.cols)
        n = self._n
        r0, r1 = max(0, int(r.min()) - n), min(self.spec.rows, int(r.max()) + n + 1)
        c0, c1 = max(0, int(c.min()) - n), min(self.spec.cols, int(c.max()) + n + 1)
        seeds = np.zeros((r1 - r0, c1 - c0), dtype=bool)
        seeds[r - r0, c - c0] = True
        near = ndimage.binary_dilation(seeds, structure=self._kernel)
        window = self.possible[r0:r1, c0:c1]
        if (window & near).any():
            if self._watched is not None and self._may_split(r0, r1, c0, c1, near):
                self.splits += 1
            window &= ~near
            self._labels = None
            self.version += 1
            self._boxes.append((r0, r1, c0, c1))

    def _may_split(self, r0: int, r1: int, c0: int, c1: int, near: np.ndarray) -> bool:
        """Whether removing ``near`` (the window r0:r1, c0:c1) may split a region (see the class text): labels of
        the window and a one-cell ring round it, before and after."""
        rows, cols = self.spec.shape
        R0, R1, C0, C1 = max(0, r0 - 1), min(rows, r1 + 1), max(0, c0 - 1), min(cols, c1 + 1)
        before = self.possible[R0:R1, C0:C1]
        gone = np.zeros(before.shape, dtype=bool)
        gone[r0 - R0:r1 - R0, c0 - C0:c1 - C0] = near
        after = before & ~gone
        lb, _ = ndimage.label(before, structure=_EIGHT)
        la, _ = ndimage.label(after, structure=_EIGHT)
        # the ring: the window's sides that are not the map edge (nothing enters there), outside the removed box
        ring = self._sides(R0, R1, C0, C1)
        # the pieces that reach the ring, by the region they were part of: two of one region may be a split
        at = ring & after
        pieces, first = np.unique(np.stack([lb[at], la[at]]), axis=1, return_index=True)
        split = _apart(pieces[0], pieces[1])
        if split.any():
            rr, cc = np.nonzero(at)
            if not self._joined_round(r0, r1, c0, c1, near, pieces[0][split], rr[first[split]] + R0,
                                      cc[first[split]] + C0):
                return True
        # a piece closed off inside the window (no cell on the ring) that holds a watched cell
        assert self._watched is not None                   # called only with watched cells
        watched = self._watched[R0:R1, C0:C1] & after
        if watched.any():
            reaching = np.zeros(int(la.max()) + 1, dtype=bool)
            reaching[la[at]] = True
            if not reaching[la[watched]].all():
                return True
        return False

    def _sides(self, R0: int, R1: int, C0: int, C1: int) -> np.ndarray:
        """The cells of the box rows R0:R1, cols C0:C1 on its sides that are not the map edge: where a path from
        outside the box enters it."""
        rows, cols = self.spec.shape
        sides = np.zeros((R1 - R0, C1 - C0), dtype=bool)
        sides[0, :] |= R0 > 0
        sides[-1, :] |= R1 < rows
        sides[:, 0] |= C0 > 0
        sides[:, -1] |= C1 < cols
        return sides

    def _joined_round(self, r0: int, r1: int, c0: int, c1: int, near: np.ndarray, region: np.ndarray,
                      rows: np.ndarray, cols: np.ndarray) -> bool:
        """Whether the pieces (a cell of each: ``rows``, ``cols``) of each region (``region``, its label in the
        small window) are still joined round the change where it matters: labels of ever larger boxes about it,
        after the change, out to the whole map. Pieces joined inside a box are joined. A piece closed off inside
        a box (it reaches none of the box's sides that are not the map edge) is a split only if it holds a watched
        cell, and is set aside otherwise. Pieces still apart across the whole map are a split."""
        assert self._watched is not None
        n_rows, n_cols = self.spec.shape
        grow = 2 * max(r1 - r0, c1 - c0)
        while True:
            R0, R1 = max(0, r0 - grow), min(n_rows, r1 + grow)
            C0, C1 = max(0, c0 - grow), min(n_cols, c1 + grow)
            after = self.possible[R0:R1, C0:C1].copy()
            after[r0 - R0:r1 - R0, c0 - C0:c1 - C0] &= ~near
            labels, n = ndimage.label(after, structure=_EIGHT)
            open_ = np.zeros(n + 1, dtype=bool)
            open_[labels[self._sides(R0, R1, C0, C1)]] = True
            got = labels[rows - R0, cols - C0]
            closed = ~open_[got]
            if closed.any():
                watched = np.zeros(n + 1, dtype=bool)
                watched[labels[self._watched[R0:R1, C0:C1] & after]] = True
                if watched[got[closed]].any():
                    return False                           # a watched cell closed off
                region, rows, cols, got = region[~closed], rows[~closed], cols[~closed], got[~closed]
            if not _apart(region, got).any():                 # every region's remaining pieces under one label
                return True
            if (R0, R1, C0, C1) == (0, n_rows, 0, n_cols):
                return False
            grow *= 2

    def changed_since(self, version: int) -> tuple[int, int, int, int] | None:
        """The box (rows r0:r1, cols c0:c1) holding every cell that closed after ``version``; None when none did."""
        boxes = self._boxes[max(0, version):]
        if not boxes:
            return None
        b = np.array(boxes)
        return int(b[:, 0].min()), int(b[:, 1].max()), int(b[:, 2].min()), int(b[:, 3].max())

    def labels(self) -> np.ndarray:
        """The regions' labels (int32, 0 = nowhere), recomputed only after a change."""
        if self._labels is None:
            labels, _ = ndimage.label(self.possible, structure=_EIGHT)
            self._labels = labels.astype(np.int32, copy=False)
        return self._labels


def separated_goals(labels: np.ndarray, spec: GridSpec, goals_xy: np.ndarray) -> list[tuple[int, int]]:
    """Consecutive goal pairs (i, i+1) (0 = the worker start) proven not joinable: their regions differ, or a
    goal has none."""
    rows, cols = spec.cell_of(goals_xy[:, 0], goals_xy[:, 1])
    inside = spec.in_bounds(rows, cols)
    region = np.zeros(len(goals_xy), dtype=np.int64)
    region[inside] = labels[rows[inside], cols[inside]]
    return [(i, i + 1) for i in range(len(goals_xy) - 1)
            if region[i] == 0 or region[i + 1] == 0 or region[i] != region[i + 1]]
