"""Exact footprint geometry on the ground truth: swept footprints as convex pieces tested against obstacle cells.

The simulator decides whether the robot may drive a path, and the benchmark's oracle certifies routes, with
this module alone: it shares no code with the planner (``recon``), whose footprint masks are deliberately
conservative. Here a motion collides only when the footprint really overlaps an obstacle cell's square:

- a straight segment with the heading along it sweeps the convex hull of the footprint at its two ends (a
  convex shape translated sweeps exactly that hull);
- a turn in place is split into steps of at most ``TURN_STEP_RAD``; each step sweeps a region inside the hull
  of the footprint at its two headings grown by the step's sagitta (every footprint point moves on an arc
  that stays within the sagitta of its chord);
- a disk is its circumscribed regular ``DISK_SIDES``-gon (0.12 % larger in radius).

A footprint that only touches an obstacle square along an edge does not collide; everything beyond the map
edge is an obstacle, as in :class:`scoutworker.sim.world.SimpleSim`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from .scenario import FootprintSpec

#: Sides of the polygon that stands in for a disk footprint.
DISK_SIDES = 64
#: The largest heading step of a turn in place [rad]; its sagitta is at most 0.1 % of the footprint radius.
TURN_STEP_RAD = math.radians(5.0)
_TOUCH = 1e-9                      # overlaps thinner than this [m] are contact, not collision


@dataclass(frozen=True)
class CellGrid:
    """The obstacle cells of a ground-truth grid: ``obstacles[row, col]``, row 0 at the bottom; cell (0, 0) has
    its lower-left corner at ``origin_xy_m`` and cells are ``resolution_m`` [m] squares."""

    obstacles: np.ndarray
    resolution_m: float
    origin_xy_m: tuple[float, float] = (0.0, 0.0)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the grid [m]."""
        ox, oy = self.origin_xy_m
        rows, cols = self.obstacles.shape
        return ox, oy, ox + cols * self.resolution_m, oy + rows * self.resolution_m


def footprint_polygon(spec: FootprintSpec) -> np.ndarray:
    """Body-frame vertices (k, 2) [m] of a footprint, counter-clockwise; x along the heading."""
    if spec.kind == "disk":
        r = spec.radius_m / math.cos(math.pi / DISK_SIDES)
        a = 2 * math.pi * np.arange(DISK_SIDES) / DISK_SIDES
        return np.column_stack([r * np.cos(a), r * np.sin(a)])
    hl, hw = spec.length_m / 2, spec.width_m / 2
    return np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]], dtype=float)


def placed(polygon: np.ndarray, x_m: float, y_m: float, yaw_rad: float) -> np.ndarray:
    """The polygon at pose (x, y, yaw) in the map frame."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return polygon @ np.array([[c, s], [-s, c]]) + (x_m, y_m)


def _turn(a_rad: float, b_rad: float) -> float:
    """The shorter signed turn from heading a to heading b, in [-pi, pi)."""
    return (b_rad - a_rad + math.pi) % (2 * math.pi) - math.pi


def turn_pieces(polygon: np.ndarray, x_m: float, y_m: float, a_rad: float, b_rad: float,
                rotation_invariant: bool = False) -> list[tuple[np.ndarray, float]]:
    """Convex pieces (points, grow [m]) that cover turning in place at (x, y) from heading a to b (shorter way)."""
    delta = _turn(a_rad, b_rad)
    if rotation_invariant or abs(delta) < 1e-12:
        return [(placed(polygon, x_m, y_m, a_rad), 0.0)]
    steps = max(1, math.ceil(abs(delta) / TURN_STEP_RAD))
    step = delta / steps
    radius = float(np.hypot(*polygon.T).max())
    sagitta = radius * (1 - math.cos(step / 2))
    yaws = a_rad + step * np.arange(steps + 1)
    return [(np.vstack([placed(polygon, x_m, y_m, yaws[i]), placed(polygon, x_m, y_m, yaws[i + 1])]), sagitta)
            for i in range(steps)]


def segment_piece(polygon: np.ndarray, p0, p1) -> tuple[np.ndarray, float]:
    """The convex piece swept by driving straight from p0 to p1 with the heading along the segment."""
    yaw = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
    return np.vstack([placed(polygon, p0[0], p0[1], yaw), placed(polygon, p1[0], p1[1], yaw)]), 0.0


def squares_overlapped(points: np.ndarray, grow_m: float, centres: np.ndarray, half_m: float) -> np.ndarray:
    """Which axis-aligned squares (centres (n, 2), half side ``half_m`` [m]) overlap the convex hull of ``points``
    grown by ``grow_m`` [m]; bool (n,).

    Separating axes: the grid axes and the hull's edge normals; a square overlaps when it overlaps the (grown)
    hull on every axis, by more than contact.
    """
    hull = points[ConvexHull(points).vertices] if points.shape[0] > 3 else points
    edges = np.roll(hull, -1, axis=0) - hull
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    length = np.hypot(*normals.T)
    axes = np.vstack([[1.0, 0.0], [0.0, 1.0], normals[length > 0] / length[length > 0, None]])
    proj = hull @ axes.T
    pmin, pmax = proj.min(axis=0) - grow_m, proj.max(axis=0) + grow_m
    centre = centres @ axes.T
    half = half_m * (np.abs(axes[:, 0]) + np.abs(axes[:, 1]))
    return ((centre + half > pmin + _TOUCH) & (centre - half < pmax - _TOUCH)).all(axis=1)


def piece_collides(grid: CellGrid, points: np.ndarray, grow_m: float = 0.0) -> bool:
    """True when the convex hull of ``points``, grown by ``grow_m`` [m], overlaps an obstacle cell or leaves the
    map."""
    x0, y0, x1, y1 = grid.extent_m
    lo, hi = points.min(axis=0) - grow_m, points.max(axis=0) + grow_m
    if lo[0] < x0 - _TOUCH or lo[1] < y0 - _TOUCH or hi[0] > x1 + _TOUCH or hi[1] > y1 + _TOUCH:
        return True
    res = grid.resolution_m
    ox, oy = grid.origin_xy_m
    rows, cols = grid.obstacles.shape
    c0, r0 = max(0, math.floor((lo[0] - ox) / res)), max(0, math.floor((lo[1] - oy) / res))
    c1, r1 = min(cols, math.floor((hi[0] - ox) / res) + 1), min(rows, math.floor((hi[1] - oy) / res) + 1)
    r, c = np.nonzero(grid.obstacles[r0:r1, c0:c1])
    if r.size == 0:
        return False
    centres = np.column_stack([ox + (c + c0 + 0.5) * res, oy + (r + r0 + 0.5) * res])
    return bool(squares_overlapped(points, grow_m, centres, res / 2).any())


@dataclass(frozen=True)
class PathCollision:
    """Where a path first collides: ``what`` is "segment" or "turn", ``index`` the segment or waypoint index."""

    what: str
    index: int


def path_collision(grid: CellGrid, footprint: FootprintSpec, start_pose, path: np.ndarray) -> PathCollision | None:
    """The first collision of driving ``path`` (n, 3) from ``start_pose`` (x, y, yaw), or None when it is free.

    The robot turns in place from its yaw to the first segment's heading, drives each segment straight with
    its heading along it, turns at every waypoint to the next segment's heading and, at the end, to the yaw of
    the last pose. Waypoints equal to the previous position are skipped (no heading to drive along).
    """
    polygon = footprint_polygon(footprint)
    invariant = footprint.kind == "disk"
    pts = np.vstack([np.asarray(start_pose[:2], dtype=float), np.asarray(path, dtype=float)[:, :2]])
    yaw = float(start_pose[2])
    for k in range(pts.shape[0] - 1):
        p0, p1 = pts[k], pts[k + 1]
        if math.hypot(p1[0] - p0[0], p1[1] - p0[1]) < 1e-12:
            continue
        heading = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
        if any(piece_collides(grid, pts_, g) for pts_, g in turn_pieces(polygon, *p0, yaw, heading, invariant)):
            return PathCollision("turn", k)
        if piece_collides(grid, *segment_piece(polygon, p0, p1)):
            return PathCollision("segment", k)
        yaw = heading
    if len(path):
        end = np.asarray(path, dtype=float)[-1]
        if any(piece_collides(grid, pts_, g) for pts_, g in turn_pieces(polygon, end[0], end[1], yaw, float(end[2]),
                                                                         invariant)):
            return PathCollision("turn", pts.shape[0] - 1)
    return None


def pose_collides(grid: CellGrid, footprint: FootprintSpec, x_m: float, y_m: float, yaw_rad: float) -> bool:
    """True when the footprint at (x, y, yaw) overlaps an obstacle cell or leaves the map."""
    return piece_collides(grid, placed(footprint_polygon(footprint), x_m, y_m, yaw_rad))
