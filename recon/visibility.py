"""What a viewpoint can observe: cells in range and field of view whose line of sight no occupied cell blocks."""

from __future__ import annotations

import numpy as np

from .grid import OCCUPIED, GridSpec, unique_int
from .mapping import beam_angles
from .raycast import first_hit, traverse


def visible_cells(grid: np.ndarray, spec: GridSpec, poses: np.ndarray, *, range_m: float, fov_rad: float,
                  beams: int) -> list[np.ndarray]:
    """Flat indices of the cells each viewpoint would observe, one sorted array per pose.

    Line of sight is blocked by occupied cells only and passes through unknown cells: the paper's visible set
    Vis(q; r, phi). That is optimistic about unknown space on purpose: a viewpoint behind which the map is unknown
    may see far, and after the visit the real walls prune what the next decision expects. The blocking cell itself
    counts as seen (it is occupied, so it is never a target). Poses are (N, 3): x [m], y [m], yaw [rad].
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    n = poses.shape[0]
    if n == 0:
        return []
    rel = beam_angles(0.0, fov_rad, beams)
    angles = (poses[:, 2:3] + rel[None, :]).ravel()
    origins = np.repeat(poses[:, :2], rel.shape[0], axis=0)
    cells = traverse(spec, origins, angles, range_m)
    hit_idx, has = first_hit(cells, grid == OCCUPIED)
    order = np.arange(cells.row.shape[1])[None, :]
    last = np.where(has, hit_idx, cells.row.shape[1])
    keep = cells.inside & (order <= last[:, None])
    owner = np.repeat(np.arange(n), rel.shape[0])[:, None] * np.ones_like(order)
    flat = spec.flat(cells.row[keep], cells.col[keep])
    key = unique_int(owner[keep] * (spec.rows * spec.cols) + flat)
    who = key // (spec.rows * spec.cols)
    splits = np.searchsorted(who, np.arange(1, n))
    return np.split(key % (spec.rows * spec.cols), splits)
