"""Tests of recon.corridor: the preferred route sigma, its worker corridor R_sigma, sealed unknown, coverage."""

from __future__ import annotations

import numpy as np
import pytest

from recon.corridor import CorridorTargets, preferred_route, route_corridor, sealed_unknown
from recon.footprint import Disk, FootprintMasks, Rectangle
from recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec, Window


def _cells(flat: np.ndarray, cols: int) -> set[tuple[int, int]]:
    r, c = np.divmod(flat, cols)
    return set(zip(r.tolist(), c.tolist()))


def test_preferred_route_stacks_start_and_goals():
    route = preferred_route((0.5, 1.0, 0.3), [[2.0, 1.0], [2.0, 3.5]])
    np.testing.assert_array_equal(route, [[0.5, 1.0], [2.0, 1.0], [2.0, 3.5]])
    assert route.dtype == float
    np.testing.assert_array_equal(preferred_route([0, 0], [1, 2]), [[0, 0], [1, 2]])


def test_route_corridor_of_a_straight_horizontal_route():
    spec = GridSpec(20, 25, 0.2)
    masks = FootprintMasks(Rectangle(1.0, 0.6), 0.2)
    route = preferred_route((1.0, 2.1), [[2.9, 2.1]])
    got = route_corridor(spec, masks, route)
    # the exact sweep covers x in [0.5, 3.4], y in [1.8, 2.4]: cols 2-16, rows 9-11. The masks add the margin,
    # the heading sweep of half a bin and half a subcell bin (0.075 m in all): y in [1.775, 2.475] from the bin
    # centre y = 2.125 reaches rows 8-12, x in [0.475, 3.475] reaches cols 2-17
    assert _cells(got, spec.cols) == {(r, c) for r in range(8, 13) for c in range(2, 18)}
    np.testing.assert_array_equal(got, np.unique(got))


def test_route_corridor_contains_the_exact_sweep_and_is_clipped_to_the_map():
    spec = GridSpec(20, 25, 0.2)
    masks = FootprintMasks(Disk(0.3), 0.2)
    route = preferred_route((0.2, 0.3), [[3.0, 0.3], [3.0, 3.5]])     # hugs the bottom edge, then turns north
    got = route_corridor(spec, masks, route)
    assert got.min() >= 0 and got.max() < spec.rows * spec.cols
    # every cell within 0.3 m of a route point (1 cm samples) is in the corridor
    t = np.linspace(0.0, 1.0, 281)
    pts = np.vstack([np.column_stack([0.2 + 2.8 * t, np.full_like(t, 0.3)]),
                     np.column_stack([np.full_like(t, 3.0), 0.3 + 3.2 * t])])
    ang = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    rad = np.linspace(0, 0.3, 31)
    dx = (rad[:, None] * np.cos(ang)[None, :]).ravel()
    dy = (rad[:, None] * np.sin(ang)[None, :]).ravel()
    r, c = spec.cell_of((pts[:, :1] + dx).ravel(), (pts[:, 1:] + dy).ravel())
    ok = spec.in_bounds(r, c)
    assert set(spec.flat(r[ok], c[ok]).tolist()) <= set(got.tolist())


def _boxes() -> np.ndarray:
    """8 x 10: an occupied ring rows 1-4 x cols 5-8 around an unknown 2 x 2 block, an open unknown strip row 6."""
    grid = np.full((8, 10), FREE, dtype=np.int8)
    grid[1:5, 5:9] = OCCUPIED
    grid[2:4, 6:8] = UNKNOWN
    grid[6, 0:3] = UNKNOWN
    return grid


def test_sealed_unknown_finds_an_enclosed_block_and_not_an_open_one():
    grid = _boxes()
    sealed = sealed_unknown(grid, Window(0, 0, 8, 10))
    assert sealed.shape == (8, 10)
    assert set(zip(*(a.tolist() for a in np.nonzero(sealed)))) == {(2, 6), (2, 7), (3, 6), (3, 7)}


def test_sealed_unknown_region_touching_the_map_border_is_still_sealed():
    grid = np.full((5, 5), FREE, dtype=np.int8)
    grid[0:2, 0:2] = OCCUPIED
    grid[0, 0] = UNKNOWN                          # in the corner: the map edge and occupied cells enclose it
    sealed = sealed_unknown(grid, Window(0, 0, 5, 5))
    assert set(zip(*(a.tolist() for a in np.nonzero(sealed)))) == {(0, 0)}


def test_sealed_unknown_region_at_the_window_edge_inside_the_map_is_open():
    grid = _boxes()
    # a window that cuts through the ring: the unknown block touches its edge, which is not the map's edge
    assert not sealed_unknown(grid, Window(0, 0, 8, 7)).any()
    assert not sealed_unknown(grid, Window(3, 0, 8, 10)).any()
    # the same window that holds the whole ring seals it
    assert sealed_unknown(grid, Window(1, 4, 6, 10)).sum() == 4


def test_sealed_unknown_without_unknown_cells():
    grid = np.full((4, 4), FREE, dtype=np.int8)
    assert not sealed_unknown(grid, Window(0, 0, 4, 4)).any()


def _corridor() -> tuple[GridSpec, np.ndarray]:
    """Row 2, cols 0-7 (5 free, 1 occupied, 2 sealed unknown) and row 6, cols 0-1 (2 open unknown)."""
    spec = GridSpec(8, 10, 0.5)
    cells = [(2, c) for c in range(8)] + [(6, 0), (6, 1)]
    return spec, np.sort(np.array([r * 10 + c for r, c in cells]))


def test_corridor_targets_drop_sealed_cells():
    spec, corridor = _corridor()
    targets = CorridorTargets(spec, corridor, pad_cells=2)
    assert targets.window == Window(0, 0, 8, 10)
    np.testing.assert_array_equal(targets.targets(_boxes()), [60, 61])


def test_corridor_coverage_exact_fraction():
    spec, corridor = _corridor()
    targets = CorridorTargets(spec, corridor, pad_cells=2)
    grid = _boxes()
    # 10 corridor cells, 2 sealed: 8 observable, 2 of them still unknown
    assert targets.coverage(grid) == pytest.approx(1 - 2 / 8)
    grid[6, 0] = FREE
    assert targets.coverage(grid) == pytest.approx(1 - 1 / 8)
    grid[6, 1] = OCCUPIED
    assert targets.coverage(grid) == 1.0
    assert targets.targets(grid).size == 0


def test_corridor_coverage_of_an_unobserved_map_is_zero():
    spec, corridor = _corridor()
    targets = CorridorTargets(spec, corridor, pad_cells=1)
    grid = np.full((8, 10), UNKNOWN, dtype=np.int8)
    assert targets.coverage(grid) == 0.0
    np.testing.assert_array_equal(targets.targets(grid), corridor)


def test_corridor_coverage_with_given_targets():
    spec, corridor = _corridor()
    targets = CorridorTargets(spec, corridor, pad_cells=2)
    grid = _boxes()
    assert targets.coverage(grid, targets.targets(grid)) == pytest.approx(0.75)


def test_corridor_coverage_of_an_unobserved_map_when_the_window_is_the_whole_map():
    """Regression: an unknown region with no free neighbour used to count as sealed even with no occupied cell
    around it, so a never-observed corridor had coverage 1.0."""
    spec = GridSpec(8, 10, 0.5)
    targets = CorridorTargets(spec, np.array([20, 21, 22]), pad_cells=10)
    assert targets.window == Window(0, 0, 8, 10)
    grid = np.full((8, 10), UNKNOWN, dtype=np.int8)
    assert targets.coverage(grid) == 0.0
    np.testing.assert_array_equal(targets.targets(grid), [20, 21, 22])
    assert not sealed_unknown(grid, Window(0, 0, 8, 10)).any()
