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


@lru_cache(maxsize=16)
def _to_grid(table: RayTable, cols: int) -> np.ndarray:
    """(window**2,) flat offset in a grid of ``cols`` columns of each cell of the ``window`` square centred on the
    origin cell."""
    lr, lc = np.divmod(np.arange(table.window ** 2), table.window)
    return (lr - table.reach) * cols + (lc - table.reach)


def directions_for(fov_rad: float, beams: int) -> int:
    """Table size for a sensor: at least four table directions per beam spacing, a multiple of 8 so that the axis
    and diagonal directions are exact."""
    per_circle = beams * 2 * math.pi / max(fov_rad, 1e-9) if fov_rad < 2 * math.pi - 1e-9 else beams
    return 8 * max(1, math.ceil(per_circle / 2))


@dataclass(frozen=True)
class Fans:
    """What a batch of viewpoints sees, kept so that it can shrink when cells become occupied (:func:`occlude`).

    ``seen`` (n, B) is how many entries of each beam's table ray are seen (the blocking occupied cell included, a
    cell beyond the map edge not); ``cells`` the sorted flat indices each viewpoint sees and ``counts`` how many
    seen ray entries fall on each (int32, aligned).
    """

    seen: np.ndarray
    cells: list[np.ndarray]
    counts: list[np.ndarray]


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
    simulated and real scans are traced exactly from the true pose (:mod:`scoutworker.recon.mapping`).
    """
    return visible_fans(grid, spec, poses, range_m=range_m, fov_rad=fov_rad, beams=beams).cells


def visible_fans(grid: np.ndarray, spec: GridSpec, poses: np.ndarray, *, range_m: float, fov_rad: float,
                 beams: int) -> Fans:
    """:func:`visible_cells` with what :func:`occlude` needs to update it (see :class:`Fans`)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    table = ray_table(float(spec.resolution_m), float(range_m), directions_for(fov_rad, beams))
    rel = beam_angles(0.0, fov_rad, beams)
    per_pose = rel.size * table.dr.shape[1]
    batch = max(1, _BATCH_ELEMENTS // per_pose)
    seen, cells, counts = [np.empty((0, rel.size), dtype=np.int16)], [], []
    for i in range(0, poses.shape[0], batch):            # batches of poses, each fully vectorised
        b_seen, b_cells, b_counts = _fan_batch(grid, spec, poses[i:i + batch], rel, table)
        seen.append(b_seen)
        cells.extend(b_cells)
        counts.extend(b_counts)
    return Fans(np.concatenate(seen), cells, counts)


def _fan_batch(grid, spec: GridSpec, poses: np.ndarray, rel: np.ndarray, table: RayTable):
    n, pad = poses.shape[0], table.reach
    r0, c0 = spec.cell_of(poses[:, 0], poses[:, 1])
    # the window the batch's rays can reach, coded 0 free or unknown, 1 occupied, 2 beyond the map edge (blocks,
    # and is not seen): the batch's own neighbourhood, not the whole grid
    lo_r, lo_c = int(r0.min()) - pad, int(c0.min()) - pad
    hi_r, hi_c = int(r0.max()) + pad + 1, int(c0.max()) + pad + 1
    width = hi_c - lo_c
    window = np.full((hi_r - lo_r, width), 2, dtype=np.uint8)
    gr0, gr1, gc0, gc1 = max(lo_r, 0), min(hi_r, spec.rows), max(lo_c, 0), min(hi_c, spec.cols)
    if gr0 < gr1 and gc0 < gc1:
        window[gr0 - lo_r:gr1 - lo_r, gc0 - lo_c:gc1 - lo_c] = grid[gr0:gr1, gc0:gc1] == OCCUPIED
    code = window.reshape(-1)
    k = _rays(poses[:, 2:3], rel[None, :], table)                                              # (n, B)
    to_padded, to_local = _offsets(table, width - 2 * pad)                  # rows of the window, ``width`` apart
    base = (r0 - lo_r) * width + (c0 - lo_c)
    seen_code = code[base[:, None, None] + to_padded[k]]                                       # (n, B, S)
    hit = seen_code > 0
    last = np.where(hit.any(axis=2), np.argmax(hit, axis=2), hit.shape[2])
    keep = (np.arange(hit.shape[2]) <= last[..., None]) & (seen_code < 2)                      # a prefix per ray
    # count the seen entries of each pose's cells in its own window: flatnonzero() gives them by pose, row, col
    w2 = table.window ** 2
    where = (np.arange(n)[:, None, None] * w2 + to_local[k])[keep]
    tally = np.bincount(where, minlength=n * w2)
    idx = np.flatnonzero(tally.astype(bool))             # nonzero() over bools is several times its speed on int64
    who, loc = np.divmod(idx, w2)
    flat = (r0[who] * spec.cols + c0[who]) + _to_grid(table, spec.cols)[loc]
    cuts = np.searchsorted(who, np.arange(1, n))
    return keep.sum(axis=2).astype(np.int16), np.split(flat, cuts), np.split(tally[idx].astype(np.int32), cuts)


def occlude(spec: GridSpec, poses: np.ndarray, seen: np.ndarray, pair_pose: np.ndarray, pair_cell: np.ndarray, *,
            range_m: float, fov_rad: float, beams: int):
    """Shrink fans (:class:`Fans`) for cells that became occupied, without casting their rays again.

    Line of sight only ever shrinks: occupied cells stay occupied, and free or unknown cells both let it pass. A
    beam whose seen prefix holds a newly occupied cell is cut just after it; every other beam is unchanged.
    ``pair_pose``/``pair_cell`` give each viewpoint (an index into ``poses``) with each newly occupied cell it sees.
    Returns the new ``seen`` and the ray entries no longer seen, as (pose index, flat cell) arrays: a cell leaves a
    viewpoint's Vis when its count of seen entries drops to zero.
    """
    table = ray_table(float(spec.resolution_m), float(range_m), directions_for(fov_rad, beams))
    rel = beam_angles(0.0, fov_rad, beams)
    inv_ptr, inv_ray, inv_step = _inverse(table)
    n_beams, pad, w = rel.size, table.reach, table.window
    r0, c0 = spec.cell_of(poses[:, 0], poses[:, 1])
    pr, pc = np.divmod(pair_cell, spec.cols)
    loc = (pr - r0[pair_pose] + pad) * w + (pc - c0[pair_pose] + pad)
    # every table entry (ray, step) that passes each pair's cell, as seen from that pair's viewpoint
    who, ent = _expand(pair_pose, inv_ptr[loc], inv_ptr[loc + 1])
    beam = _beam_of(poses[who, 2], inv_ray[ent], rel, table)
    step = inv_step[ent]
    ok = beam >= 0
    who, beam, step = who[ok], beam[ok], step[ok]
    ok = step < seen[who, beam]
    old = seen.reshape(-1).astype(np.int64)
    first = old.copy()                                  # a beam that passes no new wall keeps its prefix
    np.minimum.at(first, who[ok] * n_beams + beam[ok], step[ok] + 1)      # over the pairs' entries, not cells
    new_seen = np.minimum(old, first)
    cut = np.flatnonzero(new_seen < old)
    lost_pose, lost_entry = _expand(cut, new_seen[cut], old[cut])
    node, b = np.divmod(lost_pose, n_beams)
    ray = _rays(poses[node, 2], rel[b], table)
    cells = (r0[node] + table.dr[ray, lost_entry]) * spec.cols + (c0[node] + table.dc[ray, lost_entry])
    return new_seen.reshape(seen.shape).astype(np.int16), node, cells


def _rays(yaw: np.ndarray, rel: np.ndarray, table: RayTable) -> np.ndarray:
    """The table ray of each beam: its direction (heading + offset) rounded to the table."""
    return np.rint((yaw + rel) / table.step_rad).astype(np.int64) % table.n


def _beam_of(yaw: np.ndarray, ray: np.ndarray, rel: np.ndarray, table: RayTable) -> np.ndarray:
    """Which beam of a pose with heading ``yaw`` has table ray ``ray`` (-1 for none), elementwise.

    The beams are at least four table directions apart, so only the beam nearest to the ray's direction can round
    to it: the nearest counter-clockwise from the first beam, or the first beam itself for a ray just short of it.
    The candidate is checked with the very expression that chose the rays (:func:`_rays`).
    """
    n_beams = rel.size
    spacing = (rel[-1] - rel[0]) / (n_beams - 1) if n_beams > 1 else 2 * math.pi
    ahead = (ray * table.step_rad - yaw - rel[0]) % (2 * math.pi)      # from the first beam, counter-clockwise
    beam = np.clip(np.rint(ahead / spacing).astype(np.int64), 0, n_beams - 1)
    first = _rays(yaw, rel[0], table) == ray
    return np.where(_rays(yaw, rel[beam], table) == ray, beam, np.where(first, 0, -1))


def _expand(owner: np.ndarray, start: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ragged ranges [start, stop) of each owner, flattened: (owner repeated, value)."""
    size = np.maximum(stop - start, 0)
    total = int(size.sum())
    owners = np.repeat(owner, size)
    offset = np.repeat(start - (np.cumsum(size) - size), size)
    return owners, offset + np.arange(total)


@lru_cache(maxsize=16)
def _inverse(table: RayTable) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The table by cell: for each cell of the local window (CSR pointer), the (ray, step) entries that cross it."""
    local = table.local_flat()
    order = np.argsort(local.reshape(-1), kind="stable")
    ray, step = np.divmod(order, local.shape[1])
    ptr = np.zeros(table.window ** 2 + 1, dtype=np.int64)
    np.cumsum(np.bincount(local.reshape(-1), minlength=table.window ** 2), out=ptr[1:])
    return ptr, ray, step
