"""Scan integration into the ternary occupancy grid, touching only the window the scan covers."""

from __future__ import annotations

import numpy as np

from .grid import FREE, OCCUPIED, GridSpec, Window
from .raycast import MIN_SEGMENT_M, first_hit, traverse


def scan_ranges(obstacles: np.ndarray, spec: GridSpec, pose, angles_rad: np.ndarray, range_max_m: float) -> np.ndarray:
    """Simulated lidar: the range [m] of each beam to the first obstacle cell (``inf`` when none within range).

    ``obstacles`` is the ground-truth boolean grid; the map edge is an obstacle.
    """
    cells = traverse(spec, np.array(pose[:2], dtype=float), angles_rad, range_max_m)
    idx, has = first_hit(cells, obstacles)
    t_hit = cells.t_in_m[np.arange(len(idx)), idx]
    return np.where(has, t_hit, np.inf)


def integrate_scan(grid: np.ndarray, spec: GridSpec, pose, angles_rad: np.ndarray, ranges_m: np.ndarray,
                   range_max_m: float) -> Window:
    """Mark cells free along every beam and occupied at its return; returns the window that may have changed.

    A beam marks free every cell it crosses before its return (``t_in < range``) and occupied the cell just past
    the return point. A cell once seen occupied stays occupied (static world), so where the map is coarser than
    the world a cell is free only when no part of it was seen occupied. Beams with ``inf`` range are free up to
    ``range_max_m``. ``grid`` (int8, ternary) is changed in place.
    """
    ranges = np.asarray(ranges_m, dtype=float)
    angles = np.asarray(angles_rad, dtype=float)
    hit = np.isfinite(ranges) & (ranges <= range_max_m)
    reach = np.where(hit, ranges, range_max_m)
    cells = traverse(spec, np.array(pose[:2], dtype=float), angles, range_max_m)
    free = cells.inside & (cells.t_in_m < reach[:, None] - MIN_SEGMENT_M)
    fr, fc = cells.row[free], cells.col[free]
    # the return lies on the boundary of the hit cell: step just past it
    t = ranges[hit] + MIN_SEGMENT_M
    hx = pose[0] + t * np.cos(angles[hit])
    hy = pose[1] + t * np.sin(angles[hit])
    hr, hc = spec.cell_of(hx, hy)
    ok = spec.in_bounds(hr, hc)
    hr, hc = hr[ok], hc[ok]
    sub = grid[fr, fc]
    grid[fr[sub != OCCUPIED], fc[sub != OCCUPIED]] = FREE
    grid[hr, hc] = OCCUPIED
    return Window.bounding(np.concatenate([fr, hr]), np.concatenate([fc, hc]))


def beam_angles(yaw_rad: float, fov_rad: float, beams: int) -> np.ndarray:
    """Beam directions [rad] of a sensor with field of view ``fov_rad`` centred on ``yaw_rad``.

    A full circle spreads ``beams`` beams without repeating the first; a sector includes both edges.
    """
    if fov_rad >= 2 * np.pi - 1e-9:
        return yaw_rad + np.arange(beams) * (2 * np.pi / beams)
    if beams == 1:
        return np.array([yaw_rad])
    return yaw_rad + np.linspace(-fov_rad / 2, fov_rad / 2, beams)
