"""Grid geometry and the ternary occupancy grid (unknown / free / occupied), ROS conventions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .cells import FREE, OCCUPIED, UNKNOWN  # noqa: F401  (the grid's cell values; scoutworker.recon.cells has them alone)


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a row-major grid whose row 0 is the bottom row (y grows with the row index).

    Cell ``(r, c)`` covers ``x in [ox + c*res, ox + (c+1)*res)`` and ``y in [oy + r*res, oy + (r+1)*res)``
    with ``(ox, oy) = origin_xy_m`` the lower-left corner of cell (0, 0) [m] and ``res`` [m/cell].
    """

    rows: int
    cols: int
    resolution_m: float
    origin_xy_m: tuple[float, float] = (0.0, 0.0)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) [m]."""
        return (self.cols * self.resolution_m, self.rows * self.resolution_m)

    def cell_of(self, x_m, y_m):
        """Cell indices (row, col) containing the points; arrays in, int arrays out (may be out of bounds)."""
        ox, oy = self.origin_xy_m
        col = np.floor((np.asarray(x_m, dtype=float) - ox) / self.resolution_m).astype(np.int64)
        row = np.floor((np.asarray(y_m, dtype=float) - oy) / self.resolution_m).astype(np.int64)
        return row, col

    def center_of(self, row, col):
        """World coordinates (x, y) [m] of cell centres."""
        ox, oy = self.origin_xy_m
        x = ox + (np.asarray(col, dtype=float) + 0.5) * self.resolution_m
        y = oy + (np.asarray(row, dtype=float) + 0.5) * self.resolution_m
        return x, y

    def in_bounds(self, row, col):
        """True where (row, col) is a cell of the grid."""
        row = np.asarray(row)
        col = np.asarray(col)
        return (row >= 0) & (row < self.rows) & (col >= 0) & (col < self.cols)

    def contains(self, x_m, y_m):
        """True where the world point lies on the grid."""
        return self.in_bounds(*self.cell_of(x_m, y_m))

    def flat(self, row, col):
        """Flat (row-major) index of in-bounds cells."""
        return np.asarray(row, dtype=np.int64) * self.cols + np.asarray(col, dtype=np.int64)


@dataclass(frozen=True)
class Window:
    """A half-open rectangle of cells ``[row0, row1) x [col0, col1)``."""

    row0: int
    col0: int
    row1: int
    col1: int

    @property
    def slices(self) -> tuple[slice, slice]:
        return (slice(self.row0, self.row1), slice(self.col0, self.col1))

    @property
    def empty(self) -> bool:
        return self.row1 <= self.row0 or self.col1 <= self.col0

    def padded(self, cells: int, spec: GridSpec) -> "Window":
        """This window grown by ``cells`` on every side, clipped to the grid."""
        return Window(
            max(0, self.row0 - cells),
            max(0, self.col0 - cells),
            min(spec.rows, self.row1 + cells),
            min(spec.cols, self.col1 + cells),
        )

    def union(self, other: "Window | None") -> "Window":
        if other is None or other.empty:
            return self
        if self.empty:
            return other
        return Window(
            min(self.row0, other.row0),
            min(self.col0, other.col0),
            max(self.row1, other.row1),
            max(self.col1, other.col1),
        )

    @staticmethod
    def bounding(rows: np.ndarray, cols: np.ndarray) -> "Window":
        """The smallest window holding every given cell (empty window for no cells)."""
        if len(rows) == 0:
            return Window(0, 0, 0, 0)
        return Window(int(rows.min()), int(cols.min()), int(rows.max()) + 1, int(cols.max()) + 1)


def frontier_mask(cells: np.ndarray) -> np.ndarray:
    """Frontier cells (Yamauchi 1997): free cells with at least one 4-neighbour that is unknown.

    Cells beyond the grid edge count as known, so the map border is never a frontier.
    """
    unknown = cells == UNKNOWN
    pad = np.pad(unknown, 1, constant_values=False)
    near_unknown = pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:]
    return (cells == FREE) & near_unknown


def observable_unknown(grid: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """The unknown flat ``cells`` a scan could still reach: those whose unknown 4-connected region, within the
    cells' box, touches a free cell or leaves the box inside the map. Inside an obstacle seen from outside,
    cells stay unknown for good, walled in by occupied ones (and the map edge)."""
    if cells.size == 0:
        return cells
    rows, cols = grid.shape
    r, c = np.divmod(cells, cols)
    r0, r1 = max(0, int(r.min()) - 1), min(rows, int(r.max()) + 2)
    c0, c1 = max(0, int(c.min()) - 1), min(cols, int(c.max()) + 2)
    box = grid[r0:r1, c0:c1]
    labels, _ = ndimage.label(box == UNKNOWN)
    pad = np.pad(box == FREE, 1, constant_values=False)
    seeds = pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:]      # a free 4-neighbour
    # the box's sides that lie inside the map: the region may go on beyond them
    seeds[0, :] |= r0 > 0
    seeds[-1, :] |= r1 < rows
    seeds[:, 0] |= c0 > 0
    seeds[:, -1] |= c1 < cols
    open_ = np.zeros(labels.max() + 1, dtype=bool)
    open_[labels[seeds]] = True
    open_[0] = False
    return cells[open_[labels[r - r0, c - c0]]]


def informative_cells(grid: np.ndarray, frontier_flat: np.ndarray) -> np.ndarray:
    """1 where a cell is unknown or frontier, else 0 (float32, flat): what a viewpoint can still learn from."""
    out = (grid.reshape(-1) == UNKNOWN).astype(np.float32)
    out[frontier_flat] = 1.0
    return out


def with_room(buf: np.ndarray, rows: int) -> np.ndarray:
    """``buf`` if it has ``rows`` rows, else a copy at least twice as long (zeros after the old rows): buffers that
    grow by one row at a time cost amortised O(1) per row."""
    if rows <= buf.shape[0]:
        return buf
    out = np.zeros((max(rows, 2 * buf.shape[0], 16), *buf.shape[1:]), dtype=buf.dtype)
    out[: buf.shape[0]] = buf
    return out


def unique_int(values: np.ndarray) -> np.ndarray:
    """Sorted unique values of an integer array.

    The same as ``np.unique`` for integers, by one sort and a neighbour comparison: on large index arrays this is
    tens of times faster than NumPy 2's hash-based ``np.unique``.
    """
    s = np.sort(np.asarray(values).ravel())
    if s.size < 2:
        return s
    keep = np.empty(s.size, dtype=bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]
