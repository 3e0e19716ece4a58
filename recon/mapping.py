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
                   range_max_m: float, *, whole_cells: bool | np.ndarray = False,
                   free_range_m: float = np.inf) -> Window:
    """Mark cells free along every beam and occupied at its return; returns the window that may have changed.

    A beam marks free every cell it crosses before its return (``t_in < range``) and occupied the cell just past
    the return point. A cell once seen occupied stays occupied (static world). Beams with ``inf`` range are free
    up to ``range_max_m``. ``grid`` (int8, ternary) is changed in place.

    ``whole_cells``: a cell is marked free only when no part of it is in a shadow of this scan, that is every beam
    that crosses it leaves it before its return, and it is not on the edge beam of a sector sensor. A beam that
    passes through a corner of a cell says nothing of the rest of it: where the world is finer than the map (or
    not aligned with it, or continuous, as for a real robot) the rest may hold an obstacle in the shadow of
    another, and a scout planning through that cell would collide. The rule is not a proof: an obstacle smaller
    than the gap between two beams that both cross the cell can still be missed (beams are lines). Where every map
    cell lies inside one world cell, the default rule is exact and sees more. ``free_range_m`` closes that gap
    for obstacles of a known least size: beyond it (where neighbouring beams lie farther apart than the least
    obstacle) a beam marks nothing free, only its return occupied. ``whole_cells`` may also be a bool grid of the
    map's shape: the cells the rule (and the free range) applies to, the others keep the default rule.
    """
    ranges = np.asarray(ranges_m, dtype=float)
    angles = np.asarray(angles_rad, dtype=float)
    hit = np.isfinite(ranges) & (ranges <= range_max_m)
    reach = np.where(hit, ranges, range_max_m)
    cells = traverse(spec, np.array(pose[:2], dtype=float), angles, range_max_m)
    free = cells.inside & (cells.t_in_m < reach[:, None] - MIN_SEGMENT_M)
    mask = whole_cells if isinstance(whole_cells, np.ndarray) else None
    if mask is not None or whole_cells:
        strict = _whole_cells(spec, cells, np.where(hit, reach, reach - MIN_SEGMENT_M), free,
                              sector=len(angles) > 1 and not _full_circle(angles))
        strict &= cells.t_out_m <= free_range_m
        if mask is None:
            free = strict
        else:
            applies = np.zeros(free.shape, dtype=bool)
            applies[cells.inside] = mask[cells.row[cells.inside], cells.col[cells.inside]]
            free = np.where(applies, strict, free)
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


def _full_circle(angles: np.ndarray) -> bool:
    """True when the beams spread evenly round the whole circle (no edge beams)."""
    span = (angles[-1] - angles[0]) * len(angles) / (len(angles) - 1)
    return bool(span >= 2 * np.pi - 1e-6)


def _whole_cells(spec: GridSpec, cells, reach: np.ndarray, free: np.ndarray, *, sector: bool) -> np.ndarray:
    """``free`` restricted to the cells every crossing beam traversed whole (see :func:`integrate_scan`).

    ``reach`` [m] is where each beam's knowledge ends: its return, or just short of the range limit for a beam
    without one (the traversal stops there, so the cell it ends in was seen only in part)."""
    crossed = cells.valid & cells.inside
    whole = crossed & (cells.t_out_m <= reach[:, None] + MIN_SEGMENT_M / 2)
    if sector:                                   # the wedge's edge beams bound cells the sensor saw only in part
        whole[[0, -1]] = False
    flat = spec.flat(cells.row[crossed], cells.col[crossed])
    partial = np.bincount(flat, weights=~whole[crossed], minlength=spec.rows * spec.cols)
    ok = np.zeros(crossed.shape, dtype=bool)
    ok[crossed] = partial[flat] == 0
    return free & ok


def beam_angles(yaw_rad: float, fov_rad: float, beams: int) -> np.ndarray:
    """Beam directions [rad] of a sensor with field of view ``fov_rad`` centred on ``yaw_rad``.

    A full circle spreads ``beams`` beams without repeating the first; a sector includes both edges.
    """
    if fov_rad >= 2 * np.pi - 1e-9:
        return yaw_rad + np.arange(beams) * (2 * np.pi / beams)
    if beams == 1:
        return np.array([yaw_rad])
    return yaw_rad + np.linspace(-fov_rad / 2, fov_rad / 2, beams)
