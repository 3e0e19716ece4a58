"""Tests of scoutworker.recon.corridor: the preferred route sigma, its worker corridor R_sigma, sealed unknown,
coverage."""

from __future__ import annotations

import numpy as np
import pytest

from scoutworker.recon.corridor import (
    CorridorTargets,
    preferred_route,
    route_corridor,
    segment_corridors,
    turning_cells,
)
from scoutworker.recon.footprint import Disk, FootprintMasks, Rectangle
from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec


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


def _two_segments() -> tuple[GridSpec, CorridorTargets]:
    """An 8 x 10 grid; segment 0 is row 2 cols 0-4, segment 1 is row 2 cols 4-9 (cell (2, 4) in both)."""
    spec = GridSpec(8, 10, 0.5)
    return spec, CorridorTargets(spec, [np.arange(20, 25), np.arange(24, 30)])


def test_corridor_targets_are_the_unknown_cells_of_segments_not_refuted():
    spec, targets = _two_segments()
    np.testing.assert_array_equal(targets.corridor, np.arange(20, 30))
    grid = np.full(spec.shape, UNKNOWN, dtype=np.int8)
    np.testing.assert_array_equal(targets.targets(grid), np.arange(20, 30))
    assert targets.coverage(grid) == 0.0
    grid[2, 0:3] = FREE
    np.testing.assert_array_equal(targets.targets(grid), np.arange(23, 30))
    assert targets.coverage(grid) == pytest.approx(1 - 7 / 10)


def test_an_occupied_corridor_cell_refutes_its_segment_and_resolves_its_unknown_cells():
    spec, targets = _two_segments()
    grid = np.full(spec.shape, UNKNOWN, dtype=np.int8)
    grid[2, 7] = OCCUPIED                      # in segment 1 only
    np.testing.assert_array_equal(targets.refuted(grid), [False, True])
    # segment 0 still needs all of its cells, the shared cell (2, 4) included
    np.testing.assert_array_equal(targets.targets(grid), np.arange(20, 25))
    assert targets.coverage(grid) == pytest.approx(1 - 5 / 10)
    grid[2, 1] = OCCUPIED
    assert targets.targets(grid).size == 0 and targets.coverage(grid) == 1.0


def test_unknown_pocket_inside_an_obstacle_does_not_hold_the_corridor_open():
    """A solid block across the corridor: its unknown inside can never be observed, and its occupied rim
    refutes the segment, so nothing of it is a target."""
    spec = GridSpec(8, 10, 0.5)
    targets = CorridorTargets(spec, [np.array([r * 10 + c for r in (2, 3) for c in range(10)])])
    grid = np.full(spec.shape, FREE, dtype=np.int8)
    grid[1:5, 5:9] = OCCUPIED
    grid[2:4, 6:8] = UNKNOWN
    assert targets.targets(grid).size == 0 and targets.coverage(grid) == 1.0


def test_corridor_without_segments():
    targets = CorridorTargets(GridSpec(2, 2, 1.0), [])
    grid = np.full((2, 2), UNKNOWN, dtype=np.int8)
    assert targets.targets(grid).size == 0 and targets.coverage(grid) == 1.0


def test_segment_corridors_include_turning_in_place_at_both_goals():
    spec = GridSpec(40, 40, 0.2)
    masks = FootprintMasks(Rectangle(1.0, 0.6), 0.2)
    route = preferred_route((2.0, 4.0), [[6.0, 4.0]])
    (seg,) = segment_corridors(spec, masks, route)
    sweep = route_corridor(spec, masks, route)
    turns = turning_cells(spec, masks, route)
    np.testing.assert_array_equal(seg, np.union1d(sweep, turns))
    # the turning disk reaches above the straight sweep at the goals
    assert np.setdiff1d(turns, sweep).size > 0
