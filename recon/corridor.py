"""The preferred worker route sigma and its swept worker corridor R_sigma; Phase 1 targets and coverage."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .footprint import FootprintMasks
from .grid import FREE, OCCUPIED, UNKNOWN, GridSpec, Window
from .traversability import segment_samples


def preferred_route(worker_start_xy, goals_xy) -> np.ndarray:
    """sigma: the straight segments g0 -> g1 -> ... -> gm as waypoints (m+1, 2) [m]."""
    return np.vstack([np.asarray(worker_start_xy, dtype=float)[:2], np.asarray(goals_xy, dtype=float).reshape(-1, 2)])


def route_corridor(spec: GridSpec, masks: FootprintMasks, route_xy: np.ndarray) -> np.ndarray:
    """Flat indices (sorted, unique, in-map) of R_sigma = union of Sweep_w(sigma_i), heading along each segment."""
    x, y, yaw, _ = segment_samples(route_xy[:-1], route_xy[1:], masks.sample_step_m)
    rows, cols = masks.cells(x, y, yaw, spec.origin_xy_m)
    ok = spec.in_bounds(rows, cols)
    return np.unique(spec.flat(rows[ok], cols[ok]))


def sealed_unknown(grid: np.ndarray, window: Window) -> np.ndarray:
    """Unknown cells of ``window`` that can never be observed: 4-connected unknown regions with no free neighbour.

    Such a region is enclosed by occupied cells (the inside of a solid obstacle), so no line of sight reaches it.
    Regions that touch the window's edge inside the map are treated as open (they may continue outside).
    Returns a boolean array of the window's shape.
    """
    block = grid[window.slices]
    unknown = block == UNKNOWN
    labels, n = ndimage.label(unknown)
    if n == 0:
        return np.zeros(block.shape, dtype=bool)
    free = block == FREE
    near_free = ndimage.binary_dilation(free, structure=ndimage.generate_binary_structure(2, 1))
    open_label = np.zeros(n + 1, dtype=bool)
    open_label[np.unique(labels[near_free & unknown])] = True
    # a region is sealed only when something encloses it: one with no occupied neighbour is simply unexplored
    near_occupied = ndimage.binary_dilation(block == OCCUPIED, structure=ndimage.generate_binary_structure(2, 1))
    enclosed = np.zeros(n + 1, dtype=bool)
    enclosed[np.unique(labels[near_occupied & unknown])] = True
    open_label |= ~enclosed
    rows, cols = grid.shape
    edge = np.zeros(block.shape, dtype=bool)
    if window.row0 > 0:
        edge[0, :] = True
    if window.row1 < rows:
        edge[-1, :] = True
    if window.col0 > 0:
        edge[:, 0] = True
    if window.col1 < cols:
        edge[:, -1] = True
    open_label[np.unique(labels[edge & unknown])] = True
    open_label[0] = True
    return ~open_label[labels]


class CorridorTargets:
    """Phase 1 bookkeeping: U_1 (unobserved, observable corridor cells) and the corridor coverage."""

    def __init__(self, spec: GridSpec, corridor_flat: np.ndarray, pad_cells: int):
        self.spec = spec
        self.corridor = corridor_flat
        rows, cols = np.divmod(corridor_flat, spec.cols)
        self.window = Window.bounding(rows, cols).padded(pad_cells, spec)

    def targets(self, grid: np.ndarray) -> np.ndarray:
        """U_1 as flat indices: corridor cells still unknown, minus those sealed inside obstacles."""
        flat_grid = grid.reshape(-1)
        unknown = self.corridor[flat_grid[self.corridor] == UNKNOWN]
        if unknown.size == 0:
            return unknown
        sealed = sealed_unknown(grid, self.window)
        r, c = np.divmod(unknown, self.spec.cols)
        return unknown[~sealed[r - self.window.row0, c - self.window.col0]]

    def coverage(self, grid: np.ndarray, targets: np.ndarray | None = None) -> float:
        """Observed fraction of the observable corridor: 1 - |U_1| / |R_sigma minus sealed cells|."""
        if targets is None:
            targets = self.targets(grid)
        flat_grid = grid.reshape(-1)
        unknown_total = int((flat_grid[self.corridor] == UNKNOWN).sum())
        sealed = unknown_total - targets.size
        observable = self.corridor.size - sealed
        return 1.0 if observable <= 0 else 1.0 - targets.size / observable
