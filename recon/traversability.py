"""Traversability T(q) of a footprint on the ternary map: free, unknown or obstructed; poses, segments, paths."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from .footprint import FootprintMasks
from .grid import FREE, OCCUPIED, GridSpec, Window

#: Traversability classes, ordered so that the class of a set of poses is the maximum of its members.
T_FREE, T_UNKNOWN, T_OBSTRUCTED = np.uint8(0), np.uint8(1), np.uint8(2)

_CHUNK = 1 << 21        # (pose, cell) pairs gathered at once: bounds memory on long sweeps


class ClearanceField:
    """Distances [m] from each cell centre to the nearest non-free and the nearest occupied cell centre.

    The Smac-style shortcut of :func:`classify_poses`: a pose whose cell is farther from every non-free cell than
    the footprint can reach is free at any heading, one whose cell is nearer an occupied cell than the inscribed
    radius is obstructed, and only the poses in between need the exact mask. Distances are capped at ``cap_m``
    (beyond the cap nothing changes the answer), so an update only recomputes the changed window grown by the cap.
    Cells beyond the map edge count as occupied.
    """

    def __init__(self, grid: np.ndarray, spec: GridSpec, cap_m: float):
        self.spec = spec
        self.cap_m = float(cap_m)
        self.pad = int(math.ceil(self.cap_m / spec.resolution_m)) + 1
        self.nonfree_m = np.empty(grid.shape, dtype=np.float32)
        self.occupied_m = np.empty(grid.shape, dtype=np.float32)
        self.update(grid, Window(0, 0, spec.rows, spec.cols))

    def update(self, grid: np.ndarray, window: Window) -> None:
        """Recompute the fields where a change inside ``window`` can reach (the window grown by the cap)."""
        if window.empty:
            return
        inner = window.padded(self.pad, self.spec)
        for r in range(inner.row0, inner.row1, _TILE):            # over tiles, not cells
            for c in range(inner.col0, inner.col1, _TILE):
                self._update_tile(grid, Window(r, c, min(r + _TILE, inner.row1), min(c + _TILE, inner.col1)))

    def _update_tile(self, grid: np.ndarray, inner: Window) -> None:
        """The fields over ``inner`` from the cells within the cap of it: nearer ones than the cap are all there, so
        the distances up to the cap are those of the whole map."""
        outer = inner.padded(self.pad, self.spec)
        rows, cols = self.spec.shape
        # the world ends at the map edge: a ring of occupied cells on the sides of the block that are the edge
        edge = ((int(outer.row0 == 0), int(outer.row1 == rows)), (int(outer.col0 == 0), int(outer.col1 == cols)))
        block = np.pad(grid[outer.slices], edge, constant_values=OCCUPIED)
        r0, c0 = inner.row0 - outer.row0 + edge[0][0], inner.col0 - outer.col0 + edge[1][0]
        sl = (slice(r0, r0 + inner.row1 - inner.row0), slice(c0, c0 + inner.col1 - inner.col0))
        res = self.spec.resolution_m
        for target, blocked in ((self.nonfree_m, block != FREE), (self.occupied_m, block == OCCUPIED)):
            if not blocked.any():
                target[inner.slices] = self.cap_m                 # nothing within the cap
            elif blocked[sl].all():
                target[inner.slices] = 0.0
            else:
                target[inner.slices] = np.minimum(ndimage.distance_transform_edt(~blocked)[sl] * res, self.cap_m)


#: Side [cells] of the tiles an update is computed in: the distance transform's float64 output and its index
#: workspace stay within a few MB however large the window (the whole map, when the field is made).
_TILE = 512


def clearance_cap_m(masks: FootprintMasks) -> float:
    """The distance beyond which a clearance value no longer changes a pose's class [m]."""
    return masks.reach_m + 2 * masks.resolution_m


def classify_poses(grid: np.ndarray, spec: GridSpec, masks: FootprintMasks, x_m, y_m, yaw_rad,
                   clearance: ClearanceField | None = None) -> np.ndarray:
    """T(q) for N poses: free when the footprint covers only free cells, obstructed when it touches an occupied
    cell or leaves the map, unknown otherwise. Returns uint8 (N,).

    With a :class:`ClearanceField` of the same grid, poses far from anything non-free or deep in an obstacle are
    decided from the distances alone; the answer is the same as without it.
    """
    x = np.atleast_1d(np.asarray(x_m, dtype=float))
    y = np.atleast_1d(np.asarray(y_m, dtype=float))
    yaw = np.broadcast_to(np.asarray(yaw_rad, dtype=float), x.shape)
    out = _shortcut(spec, masks, x, y, clearance)
    todo = np.flatnonzero(out == _UNDECIDED)
    if todo.shape[0]:
        out[todo] = _classify_exact(grid, spec, masks, x[todo], y[todo], yaw[todo])
    return out


_UNDECIDED = np.uint8(255)


def _shortcut(spec, masks, x, y, clearance) -> np.ndarray:
    """Classes decided by the clearance field alone; ``_UNDECIDED`` where the exact mask is needed."""
    out = np.full(x.shape[0], _UNDECIDED, dtype=np.uint8)
    if clearance is None or not x.shape[0]:
        return out
    row, col = spec.cell_of(x, y)
    inside = spec.in_bounds(row, col)
    rr, cc = np.clip(row, 0, spec.rows - 1), np.clip(col, 0, spec.cols - 1)
    half_diag = spec.resolution_m * math.sqrt(0.5)
    sure_free = inside & (clearance.nonfree_m[rr, cc] > masks.reach_m + 2 * half_diag)
    sure_hit = ~inside | (clearance.occupied_m[rr, cc] < masks.footprint.inscribed_radius_m - 2 * half_diag)
    out[sure_free] = T_FREE
    out[sure_hit & ~sure_free] = T_OBSTRUCTED
    return out


def _classify_exact(grid, spec, masks, x, y, yaw) -> np.ndarray:
    """T of each pose from its footprint mask: the worst cell decides (occupied > unknown > free).

    Poses whose mask stays inside the grid read the cells with one flat gather; the few near the map edge, where
    cells beyond the edge count as occupied, go through the bounds-checked path.
    """
    out = np.empty(x.shape[0], dtype=np.uint8)
    if not x.shape[0]:
        return out
    row, col, h, sy, sx = masks.bins(x, y, yaw, spec.origin_xy_m)
    m = masks.reach_cells
    interior = (row >= m) & (row < spec.rows - m) & (col >= m) & (col < spec.cols - m)
    inner, edge = np.flatnonzero(interior), np.flatnonzero(~interior)
    flat_grid, flat_off = grid.reshape(-1), masks.flat_offsets(spec.cols)
    step = max(1, _CHUNK // masks.offsets.shape[-2])
    for s in range(0, inner.shape[0], step):           # chunks bound the (poses x cells) gather
        i = inner[s:s + step]
        vals = flat_grid[(row[i] * spec.cols + col[i])[:, None] + flat_off[h[i], sy[i], sx[i]]]
        out[i] = _worst(vals.max(axis=1), vals.min(axis=1))
    for s in range(0, edge.shape[0], step):
        i = edge[s:s + step]
        off = masks.offsets[h[i], sy[i], sx[i]]
        rows, cols = row[i, None] + off[..., 0], col[i, None] + off[..., 1]
        vals = grid[np.clip(rows, 0, spec.rows - 1), np.clip(cols, 0, spec.cols - 1)]
        vals = np.where(spec.in_bounds(rows, cols), vals, OCCUPIED)
        out[i] = _worst(vals.max(axis=1), vals.min(axis=1))
    return out


def _worst(high: np.ndarray, low: np.ndarray) -> np.ndarray:
    """Class from the largest and smallest cell value under a footprint (-1 unknown, 0 free, 100 occupied)."""
    return np.where(high == OCCUPIED, T_OBSTRUCTED, np.where(low == FREE, T_FREE, T_UNKNOWN)).astype(np.uint8)


def classify_rotations(grid, spec, masks: FootprintMasks, x_m, y_m, clearance=None) -> np.ndarray:
    """T of turning in place through every heading at N positions: the footprint swept over all headings is its
    circumscribed disk, checked with the disk's own masks (free only if the whole disk is free)."""
    x = np.atleast_1d(np.asarray(x_m, dtype=float))
    return classify_poses(grid, spec, masks.rotation, x, y_m, np.zeros(x.shape[0]), clearance)


def segment_samples(starts: np.ndarray, ends: np.ndarray, step_m: float):
    """Poses every ``step_m`` (endpoints included) along straight segments, heading along each segment.

    Returns (x, y, yaw, segment index) flat arrays; a zero-length segment gives its start with yaw 0.
    """
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    ends = np.asarray(ends, dtype=float).reshape(-1, 2)
    delta = ends - starts
    length = np.hypot(delta[:, 0], delta[:, 1])
    n = np.ceil(length / step_m).astype(np.int64) + 1
    seg = np.repeat(np.arange(len(n)), n)
    first = np.cumsum(n) - n
    k = np.arange(seg.shape[0]) - first[seg]
    frac = np.where(n[seg] > 1, k / np.maximum(n[seg] - 1, 1), 0.0)
    x = starts[seg, 0] + frac * delta[seg, 0]
    y = starts[seg, 1] + frac * delta[seg, 1]
    yaw = np.arctan2(delta[seg, 1], delta[seg, 0])
    return x, y, yaw, seg


def classify_segments(grid, spec, masks: FootprintMasks, starts, ends, clearance=None) -> np.ndarray:
    """T of the swept footprint along each straight segment, heading along the segment. Returns uint8 (E,)."""
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    if starts.shape[0] == 0:
        return np.empty(0, dtype=np.uint8)
    x, y, yaw, seg = segment_samples(starts, ends, masks.sample_step_m)
    states = _shortcut(spec, masks, x, y, clearance)
    # a segment with one pose surely obstructed is obstructed: skip the exact check of its other poses
    hit = np.zeros(starts.shape[0], dtype=bool)
    hit[seg[states == T_OBSTRUCTED]] = True
    todo = np.flatnonzero((states == _UNDECIDED) & ~hit[seg])
    if todo.shape[0]:
        states[todo] = _classify_exact(grid, spec, masks, x[todo], y[todo], yaw[todo])
    states[states == _UNDECIDED] = T_OBSTRUCTED          # only poses of segments already known to be obstructed
    # every segment has at least one sample and ``seg`` is sorted: the class of a segment is its samples' maximum
    return np.maximum.reduceat(states, np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]]))


def path_sweep_state(grid, spec, masks: FootprintMasks, waypoints_xy: np.ndarray,
                     clearance=None) -> tuple[np.ndarray, np.ndarray]:
    """T of every segment of a polyline and of the turn in place at each interior waypoint.

    The turn from heading a to heading b sweeps the headings of the shorter arc between them, one bin at a time.
    Returns (segment states (n-1,), turn states (n-2,)).
    """
    wp = np.asarray(waypoints_xy, dtype=float).reshape(-1, 2)
    seg_states = classify_segments(grid, spec, masks, wp[:-1], wp[1:], clearance)
    if wp.shape[0] < 3:
        return seg_states, np.empty(0, dtype=np.uint8)
    d = np.diff(wp, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    a, b = heading[:-1], heading[1:]
    turn = (b - a + math.pi) % (2 * math.pi) - math.pi
    bin_w = 2 * math.pi / masks.heading_bins
    steps = np.ceil(np.abs(turn) / bin_w).astype(np.int64) + 1
    idx = np.repeat(np.arange(len(a)), steps)
    first = np.cumsum(steps) - steps
    k = np.arange(idx.shape[0]) - first[idx]
    yaw = a[idx] + turn[idx] * np.where(steps[idx] > 1, k / np.maximum(steps[idx] - 1, 1), 0.0)
    states = classify_poses(grid, spec, masks, wp[1:-1][idx, 0], wp[1:-1][idx, 1], yaw, clearance)
    return seg_states, np.maximum.reduceat(states, first)      # every turn has at least one heading sample
