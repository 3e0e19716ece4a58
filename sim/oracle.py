"""Ground truth of the real-map suite, sharing no code with the planner: can the worker drive the ordered goals?

Two verdicts, each a proof in one direction, so that a case is labelled only when the truth is certain:

- **feasible** (:func:`drive_lattice`): the worker drives like the project's worker, turning in place and
  driving straight along its heading. States are lattice cells x 16 grid headings (the directions of the
  lattice vectors (1, 0), (2, 1), (1, 1), ...); a forward move goes to the cell one lattice vector ahead, a turn
  to the next heading. A move is kept only when its exactly swept footprint (:mod:`scoutworker.sim.collision`) overlaps
  no obstacle cell, so two states in one component are joined by a real collision-free motion.
- **infeasible** (:func:`disk_regions`): the worker's inscribed disk lies inside its footprint at every heading,
  so wherever the worker can go, that disk can. Cells are kept where a disk of the inscribed radius less half a
  cell diagonal could stand, 8-connected: a superset of the disk's free space, so goals in different regions
  cannot be joined by any worker motion.

A case neither proves is ambiguous (the worker would pass within a lattice cell of an obstacle) and the suite
sampler leaves it out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, signal
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .collision import (
    CellGrid,
    footprint_polygon,
    path_collision,
    placed,
    segment_piece,
    squares_overlapped,
    turn_pieces,
)
from .scenario import FootprintSpec

#: The 16 lattice headings, as (dx, dy) lattice vectors in counter-clockwise order.
DIRECTIONS = np.array([(1, 0), (2, 1), (1, 1), (1, 2), (0, 1), (-1, 2), (-1, 1), (-2, 1),
                       (-1, 0), (-2, -1), (-1, -1), (-1, -2), (0, -1), (1, -2), (1, -1), (2, -1)])


def pooled_obstacles(grid: CellGrid, factor: int) -> np.ndarray:
    """Obstacles on a lattice ``factor`` times coarser: a lattice cell is an obstacle when any world cell in it is
    (beyond the map edge counts as obstacle)."""
    rows, cols = grid.obstacles.shape
    pr, pc = -(-rows // factor) * factor, -(-cols // factor) * factor
    padded = np.ones((pr, pc), dtype=bool)
    padded[:rows, :cols] = grid.obstacles
    return padded.reshape(pr // factor, factor, pc // factor, factor).any(axis=(1, 3))


def _kernel(pieces, spacing_m: float) -> np.ndarray:
    """Lattice offsets (2n+1, 2n+1) [row, col] whose cell square the pieces overlap (offsets from the start cell)."""
    extent = max(float(np.abs(p).max()) + g for p, g in pieces)
    n = int(math.ceil(extent / spacing_m)) + 1
    d = np.arange(-n, n + 1) * spacing_m
    cy, cx = np.meshgrid(d, d, indexing="ij")
    centres = np.column_stack([cx.ravel(), cy.ravel()])
    hit = np.zeros(centres.shape[0], dtype=bool)
    for points, grow in pieces:
        hit |= squares_overlapped(points, grow, centres, spacing_m / 2)
    return hit.reshape(cy.shape)


def _blocked(obstacles: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Cells from which the kernel's offsets meet an obstacle (outside the lattice is an obstacle)."""
    n = kernel.shape[0] // 2
    padded = np.pad(obstacles, n, constant_values=True).astype(np.float32)
    hits = signal.correlate(padded, kernel.astype(np.float32), mode="valid", method="fft")
    return hits > 0.5


@dataclass(frozen=True)
class DriveLattice:
    """Components of the worker's drive lattice: ``labels[d, row, col]`` (-1 where the state collides); lattice
    cell (row, col) has its centre at ``origin + ((col + 0.5) h, (row + 0.5) h)``, ``h = spacing_m``."""

    labels: np.ndarray
    spacing_m: float
    origin_xy_m: tuple[float, float]

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        return (int(math.floor((y_m - self.origin_xy_m[1]) / self.spacing_m)),
                int(math.floor((x_m - self.origin_xy_m[0]) / self.spacing_m)))

    def centre_of(self, row: int, col: int) -> tuple[float, float]:
        return (self.origin_xy_m[0] + (col + 0.5) * self.spacing_m, self.origin_xy_m[1] + (row + 0.5) * self.spacing_m)

    def labels_at(self, x_m: float, y_m: float) -> set[int]:
        """Components of the free states at the lattice cell holding (x, y)."""
        r, c = self.cell_of(x_m, y_m)
        if not (0 <= r < self.labels.shape[1] and 0 <= c < self.labels.shape[2]):
            return set()
        return {int(v) for v in self.labels[:, r, c] if v >= 0}


@dataclass(frozen=True)
class DriveGraph:
    """The drive lattice as a graph: ``free[d, row, col]`` states whose footprint is free, ``adjacency`` (CSR,
    directed: the worker drives forwards only, and turns either way) joining state
    ``d * rows * cols + row * cols + col`` to its successors, weighted by the distance driven [m] (a turn in place
    weighs a micrometre: scipy reads a zero as no edge)."""

    free: np.ndarray
    adjacency: object
    spacing_m: float
    origin_xy_m: tuple[float, float]

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        return (int(math.floor((y_m - self.origin_xy_m[1]) / self.spacing_m)),
                int(math.floor((x_m - self.origin_xy_m[0]) / self.spacing_m)))


def drive_graph(grid: CellGrid, footprint: FootprintSpec, *, factor: int = 1) -> DriveGraph:
    """The worker's drive lattice on ``grid``, ``factor`` world cells per lattice cell (obstacles pooled)."""
    h = grid.resolution_m * factor
    obstacles = pooled_obstacles(grid, factor)
    rows, cols = obstacles.shape
    polygon = footprint_polygon(footprint)
    invariant = footprint.kind == "disk"
    headings = np.arctan2(DIRECTIONS[:, 1], DIRECTIONS[:, 0])
    nd, n = len(DIRECTIONS), rows * cols
    free = np.zeros((nd, rows, cols), dtype=bool)
    src, dst, weight = [], [], []
    index = np.arange(n).reshape(rows, cols)
    for d, (vx, vy) in enumerate(DIRECTIONS):
        yaw = float(headings[d])
        free[d] = ~_blocked(obstacles, _kernel([(placed(polygon, 0.0, 0.0, yaw), 0.0)], h))
        forward = ~_blocked(obstacles, _kernel([segment_piece(polygon, (0.0, 0.0), (vx * h, vy * h))], h))
        r, c = np.nonzero(forward)
        src.append(d * n + index[r, c])
        dst.append(d * n + index[r + vy, c + vx])
        weight.append(np.full(r.size, math.hypot(vx, vy) * h))
        nxt = (d + 1) % nd
        turn = ~_blocked(obstacles, _kernel(turn_pieces(polygon, 0.0, 0.0, yaw, float(headings[nxt]), invariant), h))
        r, c = np.nonzero(turn)                   # a turn goes either way
        src += [d * n + index[r, c], nxt * n + index[r, c]]
        dst += [nxt * n + index[r, c], d * n + index[r, c]]
        weight += [np.full(r.size, 1e-6)] * 2
    src, dst, weight = np.concatenate(src), np.concatenate(dst), np.concatenate(weight)
    adjacency = coo_matrix((weight, (src, dst)), shape=(nd * n, nd * n)).tocsr()
    return DriveGraph(free, adjacency, h, tuple(grid.origin_xy_m))


def drive_lattice(grid: CellGrid, footprint: FootprintSpec, *, factor: int = 1) -> DriveLattice:
    """The strongly connected components of :func:`drive_graph`: states each reachable from the other driving
    forwards. The footprints are centrally symmetric, so a forward drive from A to B, run backwards with every
    heading turned round, is a forward drive from B to A at the opposite headings; at places where the worker can
    turn round (the suite's goals) reachability is mutual and a component is exactly what one state reaches."""
    graph = drive_graph(grid, footprint, factor=factor)
    nd, rows, cols = graph.free.shape
    _, labels = connected_components(graph.adjacency, directed=True, connection="strong")
    labels = labels.reshape(nd, rows, cols).astype(np.int64)
    labels[~graph.free] = -1
    return DriveLattice(labels, graph.spacing_m, graph.origin_xy_m)


def clearance_m(grid: CellGrid) -> np.ndarray:
    """Distance [m] from each world cell centre to the nearest obstacle cell centre (the map edge included)."""
    padded = np.pad(grid.obstacles, 1, constant_values=True)
    return ndimage.distance_transform_edt(~padded)[1:-1, 1:-1] * grid.resolution_m


@dataclass(frozen=True)
class DiskRegions:
    """8-connected regions where a disk might stand: ``labels[row, col]`` (0 = nowhere) on a lattice of
    ``spacing_m`` [m] aligned with the world grid."""

    labels: np.ndarray
    spacing_m: float
    origin_xy_m: tuple[float, float]

    def label_at(self, x_m: float, y_m: float) -> int:
        r = int(math.floor((y_m - self.origin_xy_m[1]) / self.spacing_m))
        c = int(math.floor((x_m - self.origin_xy_m[0]) / self.spacing_m))
        inside = 0 <= r < self.labels.shape[0] and 0 <= c < self.labels.shape[1]
        return int(self.labels[r, c]) if inside else 0


def disk_regions(grid: CellGrid, radius_m: float) -> DiskRegions:
    """Where a disk of ``radius_m`` might stand, and which places it might join (see the module docstring).

    The world cells are split ``s`` times per side so that half a subcell diagonal is at most a tenth of the
    radius. A free disk centre p is within half a subcell diagonal of its subcell's centre c, and every obstacle
    subcell centre q lies in an obstacle square, so |c - q| >= |p - q| - h/sqrt(2) >= radius - h/sqrt(2): the
    subcells kept are a superset of the free disk centres, and a continuous motion moves between 8-neighbours.
    """
    res = grid.resolution_m
    s = max(1, int(math.ceil(res / math.sqrt(2) / (0.1 * radius_m))))
    fine = np.repeat(np.repeat(grid.obstacles, s, axis=0), s, axis=1)
    h = res / s
    padded = np.pad(fine, 1, constant_values=True)
    distance = ndimage.distance_transform_edt(~padded)[1:-1, 1:-1] * h
    possible = distance >= radius_m - h / math.sqrt(2)
    labels, _ = ndimage.label(possible, structure=np.ones((3, 3), dtype=bool))
    return DiskRegions(labels, h, tuple(grid.origin_xy_m))


def inscribed_radius_m(footprint: FootprintSpec) -> float:
    return footprint.radius_m if footprint.kind == "disk" else min(footprint.length_m, footprint.width_m) / 2


def circumscribed_radius_m(footprint: FootprintSpec) -> float:
    return footprint.radius_m if footprint.kind == "disk" else math.hypot(footprint.length_m, footprint.width_m) / 2


def route_verdict(lattice: DriveLattice, regions: DiskRegions, points_xy) -> str:
    """Whether the worker can drive from points_xy[0] through the others in order: ``"feasible"``,
    ``"infeasible"`` or ``"ambiguous"`` (neither proof holds; see the module docstring)."""
    common = None
    for x, y in points_xy:
        at = lattice.labels_at(x, y)
        common = at if common is None else common & at
    if common:
        return "feasible"
    labels = {regions.label_at(x, y) for x, y in points_xy}
    return "infeasible" if len(labels) > 1 or 0 in labels else "ambiguous"


def certify_route(grid: CellGrid, footprint: FootprintSpec, route_xy) -> str | None:
    """The ground-truth sweep of a returned route: None when the worker footprint, turning in place at every
    vertex and driving straight along each segment, overlaps no obstacle cell; else where it first does."""
    pts = np.asarray(route_xy, dtype=float).reshape(-1, 2)
    keep = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-9]
    pts = pts[keep]
    if pts.shape[0] < 2:
        return None
    d = np.diff(pts, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    path = np.column_stack([pts[1:], yaw])
    hit = path_collision(grid, footprint, (pts[0, 0], pts[0, 1], yaw[0]), path)
    return None if hit is None else f"{hit.what} {hit.index} at {pts[min(hit.index, len(pts) - 1)].round(3).tolist()}"
