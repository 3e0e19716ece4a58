"""What a viewpoint can observe: cells in range and field of view whose line of sight no occupied cell blocks."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .grid import OCCUPIED, GridSpec
from .mapping import beam_angles
from .raycast import traverse

#: Bound on the (poses x beams x cells) arrays of one batch, in elements: keeps a large refresh at tens of MB.
_BATCH_ELEMENTS = 4_000_000


@dataclass(frozen=True, eq=False)          # hashed by identity: one cached table per sensor
class RayTable:
    """The cells an exact traversal crosses from a cell centre, for ``n`` directions evenly spread on the circle.

    ``dr``/``dc`` (n, S) are row/column offsets from the origin cell in order along each ray; a ray shorter than
    S repeats its last cell, which changes neither what it sees nor where it is blocked. ``reach`` bounds the
    offsets in cells. A ray from any cell centre crosses the same offsets, so predicting Vis(v) for many
    viewpoints is a gather from this table instead of a traversal each.
    """

    n: int
    dr: np.ndarray
    dc: np.ndarray
    reach: int

    @property
    def step_rad(self) -> float:
        return 2 * math.pi / self.n

    @property
    def window(self) -> int:
        """Side of the square of cells the rays of one origin stay in."""
        return 2 * self.reach + 1

    def local_flat(self) -> np.ndarray:
        """(n, S) flat offsets into a ``window`` x ``window`` square centred on the origin."""
        return (self.dr + self.reach) * self.window + (self.dc + self.reach)

    def padded_flat(self, cols: int) -> np.ndarray:
        """(n, S) flat offsets into a grid of ``cols`` columns padded by ``reach`` on every side."""
        return self.dr * (cols + 2 * self.reach) + self.dc


@lru_cache(maxsize=16)
def ray_table(resolution_m: float, range_m: float, n_dirs: int) -> RayTable:
    """The table of ``n_dirs`` rays of length ``range_m`` on a grid of ``resolution_m`` (built once, cached)."""
    m = int(math.ceil(range_m / resolution_m)) + 2
    centre = m + 1
    local = GridSpec(2 * m + 3, 2 * m + 3, resolution_m, (-(centre + 0.5) * resolution_m,) * 2)
    cells = traverse(local, np.zeros(2), np.arange(n_dirs) * (2 * math.pi / n_dirs), range_m)
    count = cells.valid.sum(axis=1)
    order = np.argsort(~cells.valid, axis=1, kind="stable")[:, :int(count.max())]  # valid entries first, in order
    order = np.take_along_axis(order, np.minimum(np.arange(order.shape[1])[None, :], count[:, None] - 1), 1)
    return RayTable(n_dirs, (np.take_along_axis(cells.row, order, 1) - centre).astype(np.int64),
                    (np.take_along_axis(cells.col, order, 1) - centre).astype(np.int64), m)


@lru_cache(maxsize=16)
def _offsets(table: RayTable, cols: int) -> tuple[np.ndarray, np.ndarray]:
    return table.padded_flat(cols), table.local_flat()


def directions_for(fov_rad: float, beams: int) -> int:
    """Table size for a sensor: at least four table directions per beam spacing, a multiple of 8 so that the axis
    and diagonal directions are exact."""
    per_circle = beams * 2 * math.pi / max(fov_rad, 1e-9) if fov_rad < 2 * math.pi - 1e-9 else beams
    return 8 * max(1, math.ceil(per_circle / 2))


def visible_cells(grid: np.ndarray, spec: GridSpec, poses: np.ndarray, *, range_m: float, fov_rad: float,
                  beams: int) -> list[np.ndarray]:
    """Flat indices of the cells each viewpoint would observe, one sorted array per pose.

    Line of sight is blocked by occupied cells only and passes through unknown cells: the paper's visible set
    Vis(q; r, phi). That is optimistic about unknown space on purpose: a viewpoint behind which the map is unknown
    may see far, and after the visit the real walls prune what the next decision expects. The blocking cell itself
    counts as seen (it is occupied, so it is never a target); the map edge blocks too. Poses are (N, 3): x [m],
    y [m], yaw [rad].

    This is a prediction for the gains, not a scan: rays start at the centre of the pose's cell (viewpoints are
    sampled at cell centres) and each beam direction is rounded to the nearest of the :func:`directions_for`
    table directions (at most 1/8 of the beam spacing off), which makes it a gather from :func:`ray_table`. The
    simulated and real scans are traced exactly from the true pose (:mod:`recon.mapping`).
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    if poses.shape[0] == 0:
        return []
    table = ray_table(float(spec.resolution_m), float(range_m), directions_for(fov_rad, beams))
    rel = beam_angles(0.0, fov_rad, beams)
    per_pose = rel.size * table.dr.shape[1]
    batch = max(1, _BATCH_ELEMENTS // per_pose)
    out: list[np.ndarray] = []
    for i in range(0, poses.shape[0], batch):            # batches of poses, each fully vectorised
        out.extend(_visible_batch(grid, spec, poses[i:i + batch], rel, table))
    return out


def _visible_batch(grid, spec: GridSpec, poses: np.ndarray, rel: np.ndarray, table: RayTable) -> list[np.ndarray]:
    n, pad = poses.shape[0], table.reach
    # 0 free or unknown, 1 occupied, 2 beyond the map edge (blocks, and is not seen)
    code = np.pad((grid == OCCUPIED).astype(np.uint8), pad, constant_values=2).reshape(-1)
    r0, c0 = spec.cell_of(poses[:, 0], poses[:, 1])
    k = np.rint((poses[:, 2:3] + rel[None, :]) / table.step_rad).astype(np.int64) % table.n     # (n, B)
    to_padded, to_local = _offsets(table, spec.cols)
    base = (r0 + pad) * (spec.cols + 2 * pad) + (c0 + pad)
    seen_code = code[base[:, None, None] + to_padded[k]]                                       # (n, B, S)
    hit = seen_code > 0
    last = np.where(hit.any(axis=2), np.argmax(hit, axis=2), hit.shape[2])
    keep = (np.arange(hit.shape[2]) <= last[..., None]) & (seen_code < 2)
    # deduplicate by marking each pose's cells in its own window: nonzero() returns them sorted by pose, row, col
    w2 = table.window ** 2
    marks = np.zeros(n * w2, dtype=bool)
    marks[(np.arange(n)[:, None, None] * w2 + to_local[k])[keep]] = True
    idx = np.flatnonzero(marks)
    who, loc = np.divmod(idx, w2)
    lr, lc = np.divmod(loc, table.window)
    flat = (r0[who] + lr - pad) * spec.cols + (c0[who] + lc - pad)
    return np.split(flat, np.searchsorted(who, np.arange(1, n)))
