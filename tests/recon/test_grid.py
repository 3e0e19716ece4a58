"""Tests of scoutworker.recon.grid: cell geometry with origin offsets, windows, and frontier cells."""

from __future__ import annotations

import numpy as np

from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec, Window, frontier_mask

# a 4 x 6 grid of 0.25 m cells whose lower-left corner is at (-1, 2) m: x in [-1, 0.5), y in [2, 3)
SPEC = GridSpec(rows=4, cols=6, resolution_m=0.25, origin_xy_m=(-1.0, 2.0))


def test_ternary_values_follow_occupancy_grid():
    assert (int(UNKNOWN), int(FREE), int(OCCUPIED)) == (-1, 0, 100)


def test_shape_and_size():
    assert SPEC.shape == (4, 6)
    assert SPEC.size_m == (1.5, 1.0)                  # (width, height) [m]


def test_center_of_cell_with_origin_offset():
    x, y = SPEC.center_of(0, 0)
    assert (float(x), float(y)) == (-0.875, 2.125)
    x, y = SPEC.center_of(np.array([3, 1]), np.array([5, 2]))
    np.testing.assert_array_equal(x, [0.375, -0.375])
    np.testing.assert_array_equal(y, [2.875, 2.375])


def test_cell_of_center_of_round_trip_on_every_cell():
    rows, cols = np.mgrid[0:SPEC.rows, 0:SPEC.cols]
    x, y = SPEC.center_of(rows.ravel(), cols.ravel())
    r, c = SPEC.cell_of(x, y)
    np.testing.assert_array_equal(r, rows.ravel())
    np.testing.assert_array_equal(c, cols.ravel())
    assert r.dtype == np.int64 and c.dtype == np.int64


def test_cell_of_half_open_cells_and_out_of_bounds():
    # the lower-left corner belongs to the cell, the upper/right edges to the next cell
    r, c = SPEC.cell_of(np.array([-1.0, -0.75, -1.0 - 1e-9, 0.5, -0.999]),
                        np.array([2.0, 2.25, 2.0, 2.0, 1.999]))
    np.testing.assert_array_equal(c, [0, 1, -1, 6, 0])
    np.testing.assert_array_equal(r, [0, 1, 0, 0, -1])
    np.testing.assert_array_equal(SPEC.in_bounds(r, c), [True, True, False, False, False])


def test_contains_uses_origin():
    inside = SPEC.contains(np.array([-1.0, 0.49, 0.5, 0.0, 0.0]), np.array([2.0, 2.99, 2.5, 3.0, 1.9]))
    np.testing.assert_array_equal(inside, [True, True, False, False, False])


def test_flat_is_row_major():
    np.testing.assert_array_equal(SPEC.flat(np.array([0, 1, 3]), np.array([0, 2, 5])), [0, 8, 23])


def test_window_slices_and_empty():
    w = Window(1, 2, 3, 5)
    grid = np.arange(24).reshape(4, 6)
    np.testing.assert_array_equal(grid[w.slices], [[8, 9, 10], [14, 15, 16]])
    assert not w.empty
    assert Window(2, 2, 2, 5).empty and Window(0, 3, 4, 3).empty and Window(3, 0, 1, 6).empty


def test_window_padded_clips_to_grid():
    assert Window(1, 2, 3, 4).padded(1, SPEC) == Window(0, 1, 4, 5)
    assert Window(1, 2, 3, 4).padded(5, SPEC) == Window(0, 0, 4, 6)
    assert Window(1, 2, 3, 4).padded(0, SPEC) == Window(1, 2, 3, 4)


def test_window_union():
    a, b = Window(0, 0, 2, 2), Window(1, 3, 4, 5)
    assert a.union(b) == Window(0, 0, 4, 5)
    assert b.union(a) == Window(0, 0, 4, 5)
    assert a.union(None) == a
    assert a.union(Window(0, 0, 0, 0)) == a
    assert Window(3, 3, 3, 3).union(b) == b          # an empty window does not stretch the union


def test_window_bounding():
    w = Window.bounding(np.array([2, 0, 3]), np.array([1, 4, 2]))
    assert w == Window(0, 1, 4, 5)
    assert Window.bounding(np.array([1]), np.array([1])) == Window(1, 1, 2, 2)
    empty = Window.bounding(np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64))
    assert empty.empty


def test_frontier_mask_5x5():
    U, F, O = int(UNKNOWN), int(FREE), int(OCCUPIED)
    cells = np.array([
        [F, F, F, U, U],
        [F, F, O, U, U],
        [F, F, F, F, U],
        [O, F, F, F, F],
        [U, F, F, O, F],
    ], dtype=np.int8)
    expected = np.array([
        [0, 0, 1, 0, 0],
        [0, 0, 0, 0, 0],
        [0, 0, 0, 1, 0],
        [0, 0, 0, 0, 1],
        [0, 1, 0, 0, 0],
    ], dtype=bool)
    np.testing.assert_array_equal(frontier_mask(cells), expected)


def test_frontier_mask_diagonal_unknown_is_not_frontier_and_border_is_known():
    cells = np.full((3, 3), FREE, dtype=np.int8)
    cells[0, 0] = UNKNOWN
    got = frontier_mask(cells)
    assert set(zip(*np.nonzero(got))) == {(0, 1), (1, 0)}      # (1, 1) touches it only diagonally
    assert not frontier_mask(np.full((3, 3), FREE, dtype=np.int8)).any()
    assert not frontier_mask(np.full((3, 3), UNKNOWN, dtype=np.int8)).any()


def test_observable_unknown_drops_cells_walled_in_and_keeps_the_ones_a_scan_can_reach():
    from scoutworker.recon.grid import observable_unknown
    spec = GridSpec(20, 20, 0.1)
    grid = np.full(spec.shape, FREE, dtype=np.int8)
    grid[2:7, 2:7] = OCCUPIED
    grid[3:6, 3:6] = UNKNOWN                       # an obstacle's inside, seen from outside
    grid[10:13, 10:13] = UNKNOWN                   # a pocket among free cells: a scan reaches it
    grid[15:, 15:] = UNKNOWN                       # unknown running to the map edge, bordered by free cells
    grid[17:, :3] = OCCUPIED
    grid[18:, :2] = UNKNOWN                        # walled in by an obstacle and the map edge
    inside = spec.flat(np.array([3, 4, 5]), np.array([3, 4, 5]))
    pocket = spec.flat(np.array([10, 11, 12]), np.array([12, 11, 10]))
    corner = spec.flat(np.array([19]), np.array([19]))
    edge = spec.flat(np.array([19, 18]), np.array([0, 1]))
    kept = observable_unknown(grid, np.concatenate([inside, pocket, corner, edge]))
    np.testing.assert_array_equal(np.sort(kept), np.sort(np.concatenate([pocket, corner])))
    # a region that leaves the cells' box inside the map may go on to a frontier beyond it
    only_middle = spec.flat(np.array([11]), np.array([11]))
    np.testing.assert_array_equal(observable_unknown(grid, only_middle), only_middle)
