"""Robot footprints and their heading- and subcell-binned cell masks (after Nav2 Smac's collision checker)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .errors import InvalidFootprint


@dataclass(frozen=True)
class Disk:
    """A round robot of ``radius_m`` [m] centred on its reference point."""

    radius_m: float

    def __post_init__(self):
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise InvalidFootprint("radius", self.radius_m)

    @property
    def inscribed_radius_m(self) -> float:
        return self.radius_m

    @property
    def circumscribed_radius_m(self) -> float:
        return self.radius_m

    @property
    def heading_dependent(self) -> bool:
        return False


@dataclass(frozen=True)
class Rectangle:
    """A rectangular robot ``length_m`` along its heading and ``width_m`` across, centred on its reference point."""

    length_m: float
    width_m: float

    def __post_init__(self):
        for name in ("length_m", "width_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InvalidFootprint(name[:-2], value)

    @property
    def inscribed_radius_m(self) -> float:
        return 0.5 * min(self.length_m, self.width_m)

    @property
    def circumscribed_radius_m(self) -> float:
        return 0.5 * math.hypot(self.length_m, self.width_m)

    @property
    def heading_dependent(self) -> bool:
        return True

    def corners(self, x_m: float, y_m: float, yaw_rad: float) -> np.ndarray:
        """The four corners (4, 2) [m] of the footprint at a pose, counter-clockwise."""
        a, b = 0.5 * self.length_m, 0.5 * self.width_m
        local = np.array([[a, b], [-a, b], [-a, -b], [a, -b]])
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        return local @ np.array([[c, s], [-s, c]]) + (x_m, y_m)


Footprint = Disk | Rectangle


def footprint_from_spec(kind: str, *, radius_m=None, length_m=None, width_m=None) -> Footprint:
    """Build a footprint from the scenario's ``{type: disk, radius}`` / ``{type: rectangle, length, width}``."""
    if kind == "disk":
        return Disk(float(radius_m))
    if kind == "rectangle":
        return Rectangle(float(length_m), float(width_m))
    raise ValueError(f"unknown footprint type {kind!r} (disk | rectangle)")


class FootprintMasks:
    """Cell masks of a footprint, computed once, for every heading bin and subcell position bin.

    A robot at ``(x, y, yaw)`` covers the cells ``cell_of(x, y) + offsets[h, sy, sx]`` where ``h`` is the heading
    bin of ``yaw`` and ``(sy, sx)`` the bin of the position inside its cell (``subcells`` bins per axis). Each mask
    is *conservative*: it holds every cell that the footprint touches for **any** pose in its bin, because the
    footprint is grown by the heading sweep over half a bin (``2 r_c sin(h/4)``), by half a subcell bin and by
    ``margin_m`` (half the sampling step of swept checks). A pose judged free with these masks is free.

    Parameters
    ----------
    footprint : Disk | Rectangle
    resolution_m : float
        Grid resolution [m].
    heading_bins : int
        Number of heading bins over [0, 2 pi); a disk uses one.
    subcells : int
        Position bins per axis inside a cell.
    margin_m : float
        Extra clearance [m]; swept checks sample poses every ``2 * margin_m``.
    """

    def __init__(self, footprint: Footprint, resolution_m: float, *, heading_bins: int = 72,
                 subcells: int = 4, margin_m: float | None = None):
        self.footprint = footprint
        self.resolution_m = float(resolution_m)
        self.heading_bins = heading_bins if footprint.heading_dependent else 1
        self.subcells = subcells
        self.margin_m = self.resolution_m / 8 if margin_m is None else float(margin_m)
        self.sample_step_m = 2 * self.margin_m
        self.offsets, self.lengths = self._build()
        self._flat: dict[int, np.ndarray] = {}

    @cached_property
    def rotation(self) -> "FootprintMasks":
        """Masks of turning in place: the union of the footprint over every heading is its circumscribed disk."""
        fp = self.footprint
        if not isinstance(fp, Rectangle):                # a disk covers the same cells at every heading
            return self
        # the disk must hold the heading masks, which are grown by the heading sweep: use the grown rectangle
        grow = self.heading_inflation_m
        radius = math.hypot(0.5 * fp.length_m + grow, 0.5 * fp.width_m + grow)
        return FootprintMasks(Disk(radius), self.resolution_m, subcells=self.subcells, margin_m=self.margin_m)

    @cached_property
    def reach_m(self) -> float:
        """The farthest a covered cell's centre can be from the pose [m] (bounds every mask)."""
        res = self.resolution_m
        grow = self.margin_m + self.heading_inflation_m
        fp = self.footprint
        if isinstance(fp, Disk):
            grown = fp.radius_m + grow
        else:                                            # the grown rectangle's corner
            grown = math.hypot(0.5 * fp.length_m + grow, 0.5 * fp.width_m + grow)
        # a covered cell's square (grown by half a subcell bin) meets the grown footprint at the bin centre, and
        # the pose lies within half a subcell diagonal of that centre
        return grown + (res / 2 + res / (2 * self.subcells)) * math.sqrt(2) + res / self.subcells * math.sqrt(0.5)

    @cached_property
    def heading_inflation_m(self) -> float:
        """How far a footprint point moves over half a heading bin [m]."""
        if not self.footprint.heading_dependent:
            return 0.0
        half_bin = math.pi / self.heading_bins
        return 2 * self.footprint.circumscribed_radius_m * math.sin(half_bin / 2)

    def _build(self) -> tuple[np.ndarray, np.ndarray]:
        res, n = self.resolution_m, self.subcells
        sub = res / n
        grow = self.margin_m + self.heading_inflation_m
        reach = int(math.ceil((self.footprint.circumscribed_radius_m + grow) / res)) + 1
        d = np.arange(-reach, reach + 1)
        dr, dc = (a.ravel() for a in np.meshgrid(d, d, indexing="ij"))
        masks = []
        for h in range(self.heading_bins):
            yaw = 2 * math.pi * h / self.heading_bins
            for sy in range(n):
                for sx in range(n):
                    # subcell-bin centre relative to the cell centre, and the cell squares relative to it
                    py, px = (sy + 0.5) * sub - res / 2, (sx + 0.5) * sub - res / 2
                    cy, cx = dr * res - py, dc * res - px
                    half = res / 2 + sub / 2          # cell square grown by half a subcell bin
                    masks.append(self._touches(cx, cy, half, yaw, grow))
        lengths = np.array([m.sum() for m in masks])
        width = int(lengths.max())
        offsets = np.zeros((len(masks), width, 2), dtype=np.int32)
        for i, m in enumerate(masks):
            cells = np.stack([dr[m], dc[m]], axis=1)
            offsets[i, : len(cells)] = cells
            offsets[i, len(cells):] = cells[0]            # padding repeats a real cell: no effect on any/all
        shape = (self.heading_bins, n, n)
        return offsets.reshape(*shape, width, 2), lengths.reshape(shape)

    def _touches(self, cx, cy, half, yaw, grow) -> np.ndarray:
        """Which axis-aligned squares (centres cx, cy, half-size half) intersect the grown footprint at yaw."""
        fp = self.footprint
        if isinstance(fp, Disk):
            gx = np.maximum(np.abs(cx) - half, 0.0)
            gy = np.maximum(np.abs(cy) - half, 0.0)
            return np.hypot(gx, gy) < fp.radius_m + grow
        a, b = 0.5 * fp.length_m + grow, 0.5 * fp.width_m + grow
        c, s = math.cos(yaw), math.sin(yaw)
        # separating-axis test, world axes then the rectangle's axes
        ext_x = a * abs(c) + b * abs(s)
        ext_y = a * abs(s) + b * abs(c)
        sep = (np.abs(cx) >= half + ext_x) | (np.abs(cy) >= half + ext_y)
        along = cx * c + cy * s
        across = -cx * s + cy * c
        box_u = half * (abs(c) + abs(s))
        sep |= (np.abs(along) >= a + box_u) | (np.abs(across) >= b + box_u)
        return ~sep

    def bins(self, x_m, y_m, yaw_rad, origin_xy_m=(0.0, 0.0)):
        """(row, col, heading bin, subcell row bin, subcell col bin) of poses."""
        res, n = self.resolution_m, self.subcells
        fx = (np.asarray(x_m, dtype=float) - origin_xy_m[0]) / res
        fy = (np.asarray(y_m, dtype=float) - origin_xy_m[1]) / res
        col, row = np.floor(fx), np.floor(fy)
        sx = np.minimum(((fx - col) * n).astype(np.int64), n - 1)
        sy = np.minimum(((fy - row) * n).astype(np.int64), n - 1)
        h = np.round(np.asarray(yaw_rad, dtype=float) / (2 * math.pi) * self.heading_bins).astype(np.int64)
        h %= self.heading_bins
        return row.astype(np.int64), col.astype(np.int64), h, sy, sx

    @cached_property
    def reach_cells(self) -> int:
        """The largest row or column offset of any mask cell from the pose's cell."""
        return int(np.abs(self.offsets).max())

    def flat_offsets(self, cols: int) -> np.ndarray:
        """The masks as flat offsets ``dr * cols + dc`` into a row-major grid of ``cols`` columns, (H, n, n, M)."""
        held = self._flat.get(cols)
        if held is None:
            held = self._flat[cols] = self.offsets[..., 0].astype(np.int64) * cols + self.offsets[..., 1]
        return held

    def cells(self, x_m, y_m, yaw_rad, origin_xy_m=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
        """Covered cells of N poses: (rows, cols), each (N, M) (padded rows repeat a covered cell)."""
        row, col, h, sy, sx = self.bins(np.atleast_1d(x_m), np.atleast_1d(y_m), np.atleast_1d(yaw_rad),
                                        origin_xy_m)
        off = self.offsets[h, sy, sx]                      # (N, M, 2)
        return row[:, None] + off[..., 0], col[:, None] + off[..., 1]
