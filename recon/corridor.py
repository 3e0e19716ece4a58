"""The preferred worker route sigma and its swept worker corridor R_sigma; Phase 1 targets and coverage."""

from __future__ import annotations

import numpy as np

from .footprint import FootprintMasks
from .grid import OCCUPIED, UNKNOWN, GridSpec, unique_int
from .traversability import segment_samples


def preferred_route(worker_start_xy, goals_xy) -> np.ndarray:
    """sigma: the straight segments g0 -> g1 -> ... -> gm as waypoints (m+1, 2) [m]."""
    return np.vstack([np.asarray(worker_start_xy, dtype=float)[:2], np.asarray(goals_xy, dtype=float).reshape(-1, 2)])


def route_corridor(spec: GridSpec, masks: FootprintMasks, route_xy: np.ndarray) -> np.ndarray:
    """Flat indices (sorted, unique, in-map) of R_sigma = union of Sweep_w(sigma_i), heading along each segment."""
    x, y, yaw, _ = segment_samples(route_xy[:-1], route_xy[1:], masks.sample_step_m)
    rows, cols = masks.cells(x, y, yaw, spec.origin_xy_m)
    ok = spec.in_bounds(rows, cols)
    return unique_int(spec.flat(rows[ok], cols[ok]))


def turning_cells(spec: GridSpec, masks: FootprintMasks, points_xy: np.ndarray) -> np.ndarray:
    """Flat indices (sorted, in-map) the worker covers when turning in place at the given points."""
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    rows, cols = masks.rotation.cells(pts[:, 0], pts[:, 1], np.zeros(pts.shape[0]), spec.origin_xy_m)
    ok = spec.in_bounds(rows, cols)
    return unique_int(spec.flat(rows[ok], cols[ok]))


def segment_corridors(spec: GridSpec, masks: FootprintMasks, route_xy: np.ndarray) -> list[np.ndarray]:
    """Per segment sigma_i: Sweep_w(sigma_i) plus the cells of turning in place at both of its goals, as sorted
    flat indices. The worker turns in place at goal vertices (our motion model), so validating sigma_i needs those
    cells observed too."""
    out = []
    for i in range(route_xy.shape[0] - 1):
        sweep = route_corridor(spec, masks, route_xy[i:i + 2])
        out.append(unique_int(np.concatenate([sweep, turning_cells(spec, masks, route_xy[i:i + 2])])))
    return out


class CorridorTargets:
    """Phase 1 bookkeeping: U_1 and the corridor coverage.

    Phase 1 validates the preferred route segment by segment. A segment whose corridor holds an observed occupied
    cell is refuted: the straight worker sweep along it is obstructed whatever the rest of its corridor holds, so
    its remaining unknown cells cannot change the verdict and are no longer targets (they count as resolved in
    the coverage). This is also what keeps cells that can never be observed from holding the phase open: an
    unknown pocket inside a solid obstacle that the corridor crosses is enclosed by occupied cells, and the
    corridor band, which starts in free space, must cross that enclosure, so the segment is refuted.

    U_1 = unknown cells of the corridors of the segments not refuted;
    coverage = 1 - |U_1| / |R_sigma|.
    """

    def __init__(self, spec: GridSpec, segments: list[np.ndarray], *, refute: bool = True):
        self.spec = spec
        self.refute = refute                 # False: the paper as written, every corridor cell is a target
        self.segments = [np.asarray(s, dtype=np.int64) for s in segments]
        self.corridor = unique_int(np.concatenate(self.segments)) if self.segments else np.empty(0, np.int64)

    def refuted(self, grid: np.ndarray) -> np.ndarray:
        """Per segment: True when its corridor holds an observed occupied cell (never, with ``refute`` off)."""
        if not self.refute:
            return np.zeros(len(self.segments), dtype=bool)
        flat = grid.reshape(-1)
        return np.array([bool((flat[s] == OCCUPIED).any()) for s in self.segments], dtype=bool)

    def targets(self, grid: np.ndarray, refuted: np.ndarray | None = None) -> np.ndarray:
        """U_1 as sorted flat indices (``refuted``: :meth:`refuted` of ``grid``, when the caller has it)."""
        flat = grid.reshape(-1)
        refuted = self.refuted(grid) if refuted is None else refuted
        open_segments = [s for s, r in zip(self.segments, refuted) if not r]
        if not open_segments:
            return np.empty(0, dtype=np.int64)
        cells = unique_int(np.concatenate(open_segments))
        return cells[flat[cells] == UNKNOWN]

    def coverage(self, grid: np.ndarray, targets: np.ndarray | None = None) -> float:
        """Resolved fraction of R_sigma: observed cells and the cells of refuted segments."""
        if targets is None:
            targets = self.targets(grid)
        return 1.0 if self.corridor.size == 0 else 1.0 - targets.size / self.corridor.size
