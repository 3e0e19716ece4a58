"""Tests of scoutworker.recon.gains: the three gain tiers, frontier facing weights, and psi(v; U) of a tiny fixture."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import csr_matrix

from scoutworker.recon.gains import frontier_facing_weights, tiered_gain, viewpoint_gains
from scoutworker.recon.grid import FREE, UNKNOWN, GridSpec, frontier_mask

SPEC = GridSpec(rows=5, cols=7, resolution_m=0.5)


def _half_known() -> np.ndarray:
    """Columns 0-3 free, columns 4-6 unknown: the frontier is column 3 (flat 3, 10, 17, 24, 31)."""
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    grid[:, :4] = FREE
    return grid


def _flat(*cells) -> np.ndarray:
    return np.array([r * SPEC.cols + c for r, c in cells], dtype=np.int64)


def test_tiered_gain_selects_the_highest_tier():
    psi = tiered_gain(np.array([3.0, 0.0, 0.0, 0.0, 1.0]), np.array([0.5, 0.25, 0.0, 0.0, 0.0]),
                      np.array([0.0, 1.0, 1.0, 3.0, 9.0]), beta=2.0, gamma=0.7)
    # coverage; beta * frontier; gamma / (1 + d)^2 with d = 1 and 3; coverage again
    np.testing.assert_allclose(psi, [3.0, 0.5, 0.7 / 4, 0.7 / 16, 1.0])


def test_tiered_gain_weights_only_their_own_tier():
    psi_a = tiered_gain(np.array([0.0]), np.array([0.25]), np.array([2.0]), beta=1.0, gamma=100.0)
    psi_b = tiered_gain(np.array([0.0]), np.array([0.25]), np.array([2.0]), beta=4.0, gamma=0.1)
    assert (psi_a[0], psi_b[0]) == (0.25, 1.0)
    assert tiered_gain(np.array([0.0]), np.array([0.0]), np.array([0.0]), beta=4.0, gamma=0.3)[0] == 0.3


def test_frontier_facing_weights_facing_target():
    grid = _half_known()
    frontier = _flat((2, 3), (0, 3))
    w = frontier_facing_weights(grid, SPEC, frontier, _flat((2, 6)))
    # (2, 3) faces east, the target is 3 cells = 1.5 m east; (0, 3): sqrt(13) cells = 1.803 m, still east
    np.testing.assert_allclose(w, [1 / 2.5 ** 2, 1 / (1 + 0.5 * math.sqrt(13)) ** 2])


def test_frontier_facing_weights_not_facing():
    grid = _half_known()
    # a target behind the frontier (west, in known space) is not faced
    w = frontier_facing_weights(grid, SPEC, _flat((2, 3)), _flat((2, 0)))
    np.testing.assert_array_equal(w, [0.0])
    # a target straight north of a frontier whose unknown side is east: normal . (u - f) = 0, not facing
    w = frontier_facing_weights(grid, SPEC, _flat((0, 3)), _flat((4, 3)))
    np.testing.assert_array_equal(w, [0.0])


def test_frontier_facing_weights_next_to_a_target_always_face():
    grid = _half_known()
    w = frontier_facing_weights(grid, SPEC, _flat((2, 3), (2, 3), (2, 3)), _flat((2, 2)))
    np.testing.assert_allclose(w, [1 / 1.5 ** 2] * 3)                         # 1 cell west: 0.5 m
    w = frontier_facing_weights(grid, SPEC, _flat((2, 3)), _flat((1, 2)))    # diagonal: 0.707 m
    np.testing.assert_allclose(w, [1 / (1 + 0.5 * math.sqrt(2)) ** 2])
    w = frontier_facing_weights(grid, SPEC, _flat((2, 3)), _flat((2, 3)))    # the frontier is a target
    np.testing.assert_allclose(w, [1.0])


def test_frontier_facing_weights_use_the_nearest_target():
    grid = _half_known()
    # nearest target of (2, 3) is (2, 1), behind it: not facing, even though (2, 6) further away would be faced
    w = frontier_facing_weights(grid, SPEC, _flat((2, 3)), _flat((2, 1), (2, 6)))
    np.testing.assert_array_equal(w, [0.0])


def test_frontier_facing_weights_empty_inputs():
    grid = _half_known()
    assert frontier_facing_weights(grid, SPEC, np.empty(0, dtype=np.int64), _flat((2, 6))).shape == (0,)
    np.testing.assert_array_equal(frontier_facing_weights(grid, SPEC, _flat((2, 3)), np.empty(0, dtype=np.int64)),
                                  [0.0])


# node 0 sees two targets, node 1 two frontier cells, node 2 only free cells, node 3 one unknown non-target cell
VIS = [_flat((2, 5), (2, 6)), _flat((2, 3), (0, 3)), _flat((2, 0), (2, 1)), _flat((4, 4))]
NODE_XY = np.array([[1.75, 1.25], [1.25, 0.75], [0.25, 1.25], [2.25, 0.25]])
TARGETS = _flat((2, 5), (2, 6), (0, 6))                 # centres (2.75, 1.25), (3.25, 1.25), (3.25, 0.25)


def _gains(**kw) -> np.ndarray:
    grid = _half_known()
    frontier = np.flatnonzero(frontier_mask(grid).reshape(-1))
    np.testing.assert_array_equal(frontier, [3, 10, 17, 24, 31])
    cells = np.concatenate(VIS)
    owner = np.repeat(np.arange(len(VIS)), [v.size for v in VIS])
    vis = csr_matrix((np.ones(cells.size), (owner, cells)), shape=(len(VIS), SPEC.rows * SPEC.cols))
    return viewpoint_gains(grid, SPEC, vis, len(VIS), NODE_XY, frontier, kw.pop("targets", TARGETS),
                           beta=2.0, gamma=0.7, **kw)


def test_viewpoint_gains_exact_values():
    psi = _gains()
    # node 1: (2, 3) faces (2, 5) at 1 m: 1/4; (0, 3) faces (2, 5) at 2 sqrt(2) cells = 1.414 m
    front = 0.25 + 1 / (1 + math.sqrt(2)) ** 2
    # node 3: nearest target centre (3.25, 0.25) is 1.0 m away
    np.testing.assert_allclose(psi, [2.0, 2.0 * front, 0.0, 0.7 / (1 + 1.0) ** 2])


def test_viewpoint_gains_uninformative_node_gets_zero_whatever_its_distance():
    psi = _gains()
    assert psi[2] == 0.0
    # close to a target but seeing only known, non-frontier cells: still 0
    psi = _gains(targets=_flat((2, 1)))
    assert psi[2] == 0.0


def test_viewpoint_gains_without_the_coverage_tier():
    psi = _gains(coverage_tier=False)
    # node 0 falls to the Euclidean tier: nearest target centre (2.75, 1.25) is 1.0 m away
    np.testing.assert_allclose(psi[[0, 2, 3]], [0.7 / 4, 0.0, 0.7 / 4])
    assert psi[1] == pytest.approx(2.0 * (0.25 + 1 / (1 + math.sqrt(2)) ** 2))


def test_viewpoint_gains_with_no_targets_or_nodes():
    np.testing.assert_array_equal(_gains(targets=np.empty(0, dtype=np.int64)), np.zeros(4))
    grid = _half_known()
    empty = np.empty(0, dtype=np.int64)
    assert viewpoint_gains(grid, SPEC, csr_matrix((0, SPEC.rows * SPEC.cols)), 0, np.empty((0, 2)), empty, TARGETS,
                           beta=1.0, gamma=1.0).shape == (0,)


def test_viewpoint_gains_with_tier_reports_tiers_and_target_distance():
    grid = _half_known()
    frontier = np.flatnonzero(frontier_mask(grid).reshape(-1))
    cells = np.concatenate(VIS)
    owner = np.repeat(np.arange(len(VIS)), [v.size for v in VIS])
    vis = csr_matrix((np.ones(cells.size), (owner, cells)), shape=(len(VIS), SPEC.rows * SPEC.cols))
    psi, tier, d_min = viewpoint_gains(grid, SPEC, vis, len(VIS), NODE_XY, frontier, TARGETS, beta=2.0, gamma=0.7,
                                       with_tier=True)
    np.testing.assert_array_equal(tier, [3, 2, 0, 1])            # coverage, frontier, uninformative, Euclidean
    assert d_min[3] == pytest.approx(1.0) and d_min[0] == pytest.approx(1.0)
    assert psi[3] == pytest.approx(0.7 / (1 + d_min[3]) ** 2)


def test_gains_with_a_held_tree_and_scratch_vectors_equal_fresh_ones_and_leave_the_scratch_zero():
    from scoutworker.recon.gains import TargetTrees
    size = SPEC.rows * SPEC.cols
    scratch = (np.zeros(size, np.float32), np.zeros(size, np.float32))
    trees = TargetTrees()
    fresh = _gains(with_tier=True)
    for _ in range(2):                                     # the second time from the held tree
        held = _gains(with_tier=True, tree=trees.get(SPEC, TARGETS), scratch=scratch)
        for a, b in zip(fresh, held):
            np.testing.assert_array_equal(a, b)
        assert not scratch[0].any() and not scratch[1].any()


def test_target_trees_are_built_once_per_set_and_the_last_two_kept():
    from scoutworker.recon.gains import TargetTrees
    trees = TargetTrees()
    a, b, c = TARGETS, TARGETS[:2], TARGETS[1:]
    ta = trees.get(SPEC, a)
    assert trees.get(SPEC, a.copy()) is ta                 # the same set, another array
    tb = trees.get(SPEC, b)
    assert tb is not ta and trees.get(SPEC, a) is ta       # two kept
    trees.get(SPEC, c)                                     # a third pushes out the least recent (b)
    assert trees.get(SPEC, a) is ta and trees.get(SPEC, b) is not tb
