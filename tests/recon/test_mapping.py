"""Tests of scoutworker.recon.mapping: simulated ranges, scan integration into the ternary grid, beam directions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec, Window
from scoutworker.recon.mapping import beam_angles, integrate_scan, scan_ranges

# 8 rows x 12 cols of 0.25 m: x in [0, 3), y in [0, 2); a wall fills column 8 (x in [2, 2.25))
SPEC = GridSpec(rows=8, cols=12, resolution_m=0.25)
POSE = (0.625, 1.125, 0.0)                            # centre of cell (4, 2)


def _world() -> np.ndarray:
    obstacles = np.zeros(SPEC.shape, dtype=bool)
    obstacles[:, 8] = True
    return obstacles


def _unknown() -> np.ndarray:
    return np.full(SPEC.shape, UNKNOWN, dtype=np.int8)


def _cells(grid, value) -> set[tuple[int, int]]:
    return set(zip(*(a.tolist() for a in np.nonzero(grid == value))))


def test_scan_ranges_to_a_wall_and_to_the_map_edge():
    angles = np.array([0.0, math.pi, math.pi / 2, -math.pi / 2])
    ranges = scan_ranges(_world(), SPEC, POSE, angles, 5.0)
    # east: the wall's face at x = 2.0; west / north / south: the map edge is an obstacle
    np.testing.assert_allclose(ranges, [1.375, 0.625, 0.875, 1.125], atol=1e-12)


def test_scan_ranges_beyond_range_max_are_inf():
    ranges = scan_ranges(_world(), SPEC, POSE, np.array([0.0, math.pi]), 1.0)
    assert math.isinf(ranges[0])
    assert ranges[1] == pytest.approx(0.625, abs=1e-12)


def test_scan_ranges_diagonal_wall():
    # towards (2.0, 2.0 - 0.5) at 45 degrees: the beam meets x = 2.0 after 1.375 * sqrt(2) m, at y = 2.5 > 2.0, so
    # the top edge of the map (y = 2.0) comes first, after 0.875 * sqrt(2) m
    r = scan_ranges(_world(), SPEC, POSE, np.array([math.pi / 4]), 5.0)
    assert r[0] == pytest.approx(0.875 * math.sqrt(2.0), abs=1e-9)


def test_integrate_scan_marks_free_cells_and_the_hit_cell():
    grid = _unknown()
    window = integrate_scan(grid, SPEC, POSE, np.array([0.0]), np.array([1.375]), 5.0)
    assert _cells(grid, FREE) == {(4, c) for c in range(2, 8)}
    assert _cells(grid, OCCUPIED) == {(4, 8)}
    assert window == Window(4, 2, 5, 9)
    assert (grid != UNKNOWN).sum() == 7                  # nothing else was touched


def test_integrate_scan_inf_range_is_free_up_to_range_max():
    grid = _unknown()
    # east for 1.0 m: the cells entered before 1.0 m are (4, 2) .. (4, 6) (entries at 0, 0.125, 0.375, 0.625, 0.875)
    window = integrate_scan(grid, SPEC, POSE, np.array([0.0]), np.array([np.inf]), 1.0)
    assert _cells(grid, FREE) == {(4, c) for c in range(2, 7)}
    assert _cells(grid, OCCUPIED) == set()
    assert window == Window(4, 2, 5, 7)


def test_integrate_scan_return_beyond_range_max_is_not_a_hit():
    grid = _unknown()
    integrate_scan(grid, SPEC, POSE, np.array([0.0]), np.array([1.375]), 1.0)
    assert _cells(grid, OCCUPIED) == set()
    assert _cells(grid, FREE) == {(4, c) for c in range(2, 7)}


def test_integrate_scan_return_at_the_map_edge_marks_no_outside_cell():
    grid = _unknown()
    window = integrate_scan(grid, SPEC, POSE, np.array([math.pi]), np.array([0.625]), 5.0)
    assert _cells(grid, FREE) == {(4, 0), (4, 1), (4, 2)}
    assert _cells(grid, OCCUPIED) == set()
    assert window == Window(4, 0, 5, 3)


def test_integrate_scan_of_simulated_ranges_matches_the_world():
    world = _world()
    angles = beam_angles(0.0, 2 * math.pi, 720)
    ranges = scan_ranges(world, SPEC, POSE, angles, 10.0)
    grid = _unknown()
    window = integrate_scan(grid, SPEC, POSE, angles, ranges, 10.0)
    free = grid == FREE
    occupied = grid == OCCUPIED
    assert not (free & world).any()                     # never free where the world is blocked
    assert occupied[:, 8].all() and occupied.sum() == 8  # the whole wall face is seen, nothing else
    assert free[:, :8].all() and not free[:, 8:].any()   # the room in front of the wall is all free
    assert window == Window(0, 0, 8, 9)


def test_occupied_cells_never_revert_to_free():
    grid = _unknown()
    # first a return from a box at (4, 5): x in [1.25, 1.5), 0.625 m east of the pose
    integrate_scan(grid, SPEC, POSE, np.array([0.0]), np.array([0.625]), 5.0)
    assert grid[4, 5] == OCCUPIED
    assert _cells(grid, FREE) == {(4, 2), (4, 3), (4, 4)}
    # then a beam that passes through the same cell to the wall: every other cell becomes free, (4, 5) stays
    window = integrate_scan(grid, SPEC, POSE, np.array([0.0]), np.array([1.375]), 5.0)
    assert grid[4, 5] == OCCUPIED
    assert _cells(grid, FREE) == {(4, c) for c in (2, 3, 4, 6, 7)}
    assert _cells(grid, OCCUPIED) == {(4, 5), (4, 8)}
    assert window == Window(4, 2, 5, 9)


def test_integrate_scan_with_no_beams_returns_an_empty_window():
    grid = _unknown()
    window = integrate_scan(grid, SPEC, POSE, np.empty(0), np.empty(0), 5.0)
    assert window.empty and (grid == UNKNOWN).all()


def test_beam_angles_full_circle_does_not_repeat_the_first_beam():
    a = beam_angles(0.5, 2 * math.pi, 4)
    np.testing.assert_allclose(a, 0.5 + np.array([0.0, 0.5, 1.0, 1.5]) * math.pi)


def test_beam_angles_sector_includes_both_edges():
    np.testing.assert_allclose(beam_angles(1.0, math.pi / 2, 3), [1.0 - math.pi / 4, 1.0, 1.0 + math.pi / 4])
    np.testing.assert_array_equal(beam_angles(0.3, 1.0, 1), [0.3])
