"""Task-aware viewpoint gains psi(v; U): route coverage, frontier visibility, Euclidean distance (three tiers)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .grid import UNKNOWN, GridSpec, informative_cells


def target_tree(spec: GridSpec, targets_flat: np.ndarray) -> cKDTree:
    """A k-d tree of the target cells in (row, col) cell units. Built unbalanced: a fresh target set every
    decision makes the build, not the queries, the cost, and this build is about twice as fast."""
    tr, tc = np.divmod(targets_flat, spec.cols)
    return cKDTree(np.column_stack([tr, tc]).astype(float), balanced_tree=False, compact_nodes=False)


class TargetTrees:
    """:func:`target_tree` of the last few target sets, built again only for a set not among them: during a mission
    U changes only where the scout observed it, and a decision evaluates the same U more than once."""

    def __init__(self, keep: int = 2):
        self._keep = keep
        self._held: list[tuple[np.ndarray, cKDTree]] = []

    def get(self, spec: GridSpec, targets_flat: np.ndarray) -> cKDTree:
        for i, (key, tree) in enumerate(self._held):
            if key.shape == targets_flat.shape and np.array_equal(key, targets_flat):
                self._held.insert(0, self._held.pop(i))
                return tree
        tree = target_tree(spec, targets_flat)
        self._held = [(targets_flat.copy(), tree), *self._held][: self._keep]
        return tree


def frontier_facing_weights(grid: np.ndarray, spec: GridSpec, frontier_flat: np.ndarray,
                            targets_flat: np.ndarray, *, max_distance_m: float = np.inf,
                            tree: cKDTree | None = None) -> np.ndarray:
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
    tree = target_tree(spec, targets_flat) if tree is None else tree
    bound = max_distance_m / spec.resolution_m * (1 + 1e-9) if np.isfinite(max_distance_m) else np.inf
    d_cells, nearest = tree.query(np.column_stack([fr, fc]), distance_upper_bound=bound)   # inf beyond range
    near = np.flatnonzero(np.isfinite(d_cells))
    fr, fc, d_cells, nearest = fr[near], fc[near], d_cells[near], nearest[near]

    def unknown_at(r, c):                                        # beyond the grid edge counts as known
        inside = (r >= 0) & (r < spec.rows) & (c >= 0) & (c < spec.cols)
        return inside & (grid[np.clip(r, 0, spec.rows - 1), np.clip(c, 0, spec.cols - 1)] == UNKNOWN)

    nr = unknown_at(fr + 1, fc).astype(float) - unknown_at(fr - 1, fc)   # +row neighbour unknown minus -row one
    nc = unknown_at(fr, fc + 1).astype(float) - unknown_at(fr, fc - 1)
    dot = nr * (tr[nearest] - fr) + nc * (tc[nearest] - fc)
    d_m = d_cells * spec.resolution_m
    faces = ((dot > 0) | (d_cells <= 1.5)) & (d_m <= max_distance_m)
    out[near[faces]] = 1.0 / (1.0 + d_m[faces]) ** 2
    return out


def tiered_gain(coverage: np.ndarray, frontier: np.ndarray, d_min_m: np.ndarray, *, beta: float,
                gamma: float) -> np.ndarray:
    """psi = psi_C if psi_C > 0, else beta psi_F if psi_F > 0, else gamma / (1 + d_min)^2 (eq. gain)."""
    euclid = gamma / (1.0 + np.asarray(d_min_m, dtype=float)) ** 2
    return np.where(coverage > 0, coverage, np.where(frontier > 0, beta * frontier, euclid))


def viewpoint_gains(grid: np.ndarray, spec: GridSpec, vis, n_nodes: int, node_xy: np.ndarray,
                    frontier_flat: np.ndarray, targets_flat: np.ndarray, *, beta: float, gamma: float,
                    coverage_tier: bool = True, with_tier: bool = False, facing_range_m: float = np.inf,
                    rows: np.ndarray | None = None, informative: np.ndarray | None = None,
                    tree: cKDTree | None = None, scratch: tuple[np.ndarray, np.ndarray] | None = None):
    """psi(v; U) for every node at once.

    ``vis`` is the sparse (nodes x cells) matrix of the Vis(v) sets (:meth:`ScoutGraph.vis_matrix`), so every sum
    over Vis(v) is one sparse product. A node that observes no unknown cell and no frontier cell carries no
    information and gets 0 whatever its distance to U (otherwise the Euclidean tier would send the scout to
    viewpoints that cannot reveal anything). With ``U`` empty every gain is 0. ``coverage_tier=False`` disables the
    route-coverage tier (Phase 2, whose targets are frontier cells). ``with_tier=True`` also returns each node's
    tier (3 route coverage, 2 frontier visibility, 1 Euclidean distance, 0 no gain) and d_min [m].
    ``facing_range_m`` bounds how far a frontier may be from a target to face it.

    ``rows`` scores only those rows of ``vis`` (``n_nodes`` of them, at ``node_xy``): the products still run over
    the whole matrix, which is cheaper than copying a row subset out of it. ``informative`` is the node test
    precomputed for every row of ``vis`` (:func:`informative_nodes`), shared by the gain evaluations of one decision.
    ``tree`` is :func:`target_tree` of ``targets_flat`` if the caller holds it (:class:`TargetTrees`). ``scratch``:
    two float32 vectors of one entry per cell, all zero, that the products use and leave zero again (the caller's,
    kept between decisions: on a large map a fresh pair costs more than the products).
    """
    if targets_flat.size == 0 or n_nodes == 0:
        zero = np.zeros(n_nodes)
        return (zero, np.zeros(n_nodes, dtype=np.int64), np.full(n_nodes, np.inf)) if with_tier else zero
    pick = slice(None) if rows is None else rows
    size = spec.rows * spec.cols
    tree = target_tree(spec, targets_flat) if tree is None else tree
    is_target, weight = (np.zeros(size, dtype=np.float32), np.zeros(size, dtype=np.float32)) if scratch is None \
        else scratch
    try:
        is_target[targets_flat] = 1.0                                       # U
        weight[frontier_flat] = frontier_facing_weights(grid, spec, frontier_flat, targets_flat,
                                                        max_distance_m=facing_range_m, tree=tree)
        cov = (vis @ is_target)[pick] if coverage_tier else np.zeros(n_nodes)
        front = (vis @ weight)[pick]
    finally:
        is_target[targets_flat] = 0.0
        weight[frontier_flat] = 0.0
    if informative is None:
        informative = informative_nodes(vis, informative_cells(grid, frontier_flat))
    informative = informative[pick]
    # d_min [m] from each node to its nearest target: the tree is in cell units with cell centres at integers
    ox, oy = spec.origin_xy_m
    node_rc = np.column_stack([(node_xy[:, 1] - oy) / spec.resolution_m - 0.5,
                               (node_xy[:, 0] - ox) / spec.resolution_m - 0.5])
    d_min = tree.query(node_rc)[0] * spec.resolution_m
    psi = np.where(informative, tiered_gain(cov, front, d_min, beta=beta, gamma=gamma), 0.0)
    if not with_tier:
        return psi
    tier = np.where(cov > 0, 3, np.where(front > 0, 2, 1))
    return psi, np.where(psi > 0, tier, 0), d_min


def informative_nodes(vis, cells_f32: np.ndarray) -> np.ndarray:
    """Per row of ``vis``: does the viewpoint observe any informative cell (``cells_f32``, float32 0/1)?"""
    return (vis @ cells_f32) > 0
