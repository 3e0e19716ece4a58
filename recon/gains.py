"""Task-aware viewpoint gains psi(v; U): route coverage, frontier visibility, Euclidean distance (three tiers)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .grid import UNKNOWN, GridSpec


def frontier_facing_weights(grid: np.ndarray, spec: GridSpec, frontier_flat: np.ndarray,
                            targets_flat: np.ndarray, *, max_distance_m: float = np.inf) -> np.ndarray:
    """Weight 1/(1+d_f)^2 of each frontier cell that faces U, 0 for the others; d_f in metres.

    A frontier farther than ``max_distance_m`` (the sensor range) from every target faces nothing: looking past
    it cannot reveal a target from there.

    "Facing" is our reading of the paper: a frontier cell f faces its nearest target u when the unknown space
    behind f opens towards u, i.e. the outward normal of f (the sum of unit vectors to its unknown 4-neighbours)
    has a positive dot product with u - f; a target within one cell of f (f is next to, or is, a target) always
    faces. d_f is the distance from f to that nearest target.
    """
    out = np.zeros(frontier_flat.shape[0])
    if frontier_flat.size == 0 or targets_flat.size == 0:
        return out
    fr, fc = np.divmod(frontier_flat, spec.cols)
    tr, tc = np.divmod(targets_flat, spec.cols)
    tree = cKDTree(np.column_stack([tr, tc]))
    d_cells, nearest = tree.query(np.column_stack([fr, fc]))
    pad = np.pad(grid == UNKNOWN, 1, constant_values=False)
    nr = pad[fr + 2, fc + 1].astype(float) - pad[fr, fc + 1]     # +row neighbour unknown minus -row neighbour
    nc = pad[fr + 1, fc + 2].astype(float) - pad[fr + 1, fc]
    dot = nr * (tr[nearest] - fr) + nc * (tc[nearest] - fc)
    d_m = d_cells * spec.resolution_m
    faces = ((dot > 0) | (d_cells <= 1.5)) & (d_m <= max_distance_m)
    out[faces] = 1.0 / (1.0 + d_m[faces]) ** 2
    return out


def tiered_gain(coverage: np.ndarray, frontier: np.ndarray, d_min_m: np.ndarray, *, beta: float,
                gamma: float) -> np.ndarray:
    """psi = psi_C if psi_C > 0, else beta psi_F if psi_F > 0, else gamma / (1 + d_min)^2 (eq. gain)."""
    euclid = gamma / (1.0 + np.asarray(d_min_m, dtype=float)) ** 2
    return np.where(coverage > 0, coverage, np.where(frontier > 0, beta * frontier, euclid))


def viewpoint_gains(grid: np.ndarray, spec: GridSpec, vis, n_nodes: int, node_xy: np.ndarray,
                    frontier_flat: np.ndarray, targets_flat: np.ndarray, *, beta: float, gamma: float,
                    coverage_tier: bool = True, with_tier: bool = False, facing_range_m: float = np.inf):
    """psi(v; U) for every node at once.

    ``vis`` is the sparse (nodes x cells) matrix of the Vis(v) sets (:meth:`ScoutGraph.vis_matrix`), so every sum
    over Vis(v) is one sparse product. A node that observes no unknown cell and no frontier cell carries no
    information and gets 0 whatever its distance to U (otherwise the Euclidean tier would send the scout to
    viewpoints that cannot reveal anything). With ``U`` empty every gain is 0. ``coverage_tier=False`` disables the
    route-coverage tier (Phase 2, whose targets are frontier cells). ``with_tier=True`` also returns each node's
    tier (3 route coverage, 2 frontier visibility, 1 Euclidean distance, 0 no gain) and d_min [m]. ``facing_range_m`` bounds
    how far a frontier may be from a target to face it.
    """
    if targets_flat.size == 0 or n_nodes == 0:
        zero = np.zeros(n_nodes)
        return (zero, np.zeros(n_nodes, dtype=np.int64), np.full(n_nodes, np.inf)) if with_tier else zero
    size = spec.rows * spec.cols
    is_target = np.zeros(size, dtype=np.float32)
    is_target[targets_flat] = 1.0                                           # U
    weight = np.zeros(size, dtype=np.float32)
    weight[frontier_flat] = frontier_facing_weights(grid, spec, frontier_flat, targets_flat,
                                                    max_distance_m=facing_range_m)
    informative_cell = (grid.reshape(-1) == UNKNOWN).astype(np.float32)     # informative: unknown ...
    informative_cell[frontier_flat] = 1.0                                   # ... or frontier
    cov = vis @ is_target if coverage_tier else np.zeros(n_nodes)
    front, informative = vis @ weight, (vis @ informative_cell) > 0
    tr, tc = np.divmod(targets_flat, spec.cols)
    tx, ty = spec.center_of(tr, tc)
    d_min, _ = cKDTree(np.column_stack([tx, ty])).query(node_xy)
    psi = np.where(informative, tiered_gain(cov, front, d_min, beta=beta, gamma=gamma), 0.0)
    if not with_tier:
        return psi
    tier = np.where(cov > 0, 3, np.where(front > 0, 2, 1))
    return psi, np.where(psi > 0, tier, 0), d_min
