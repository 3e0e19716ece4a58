"""Tests of recon.visibility: Vis(q; r, phi) with occupied cells blocking and unknown cells passing."""

from __future__ import annotations

import math

import numpy as np

from recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec
from recon.visibility import visible_cells

SPEC = GridSpec(rows=5, cols=7, resolution_m=1.0)


def _free() -> np.ndarray:
    return np.full(SPEC.shape, FREE, dtype=np.int8)


def _cells(flat: np.ndarray) -> set[tuple[int, int]]:
    r, c = np.divmod(flat, SPEC.cols)
    return set(zip(r.tolist(), c.tolist()))


def _one_beam(grid, pose, range_m=10.0):
    return visible_cells(grid, SPEC, np.array([pose]), range_m=range_m, fov_rad=0.1, beams=1)[0]


def test_single_beam_sees_its_row_to_the_map_edge():
    got = _one_beam(_free(), (0.5, 2.5, 0.0))
    np.testing.assert_array_equal(got, [14, 15, 16, 17, 18, 19, 20])     # row 2, sorted flat indices


def test_line_of_sight_blocked_by_occupied_which_counts_as_seen():
    grid = _free()
    grid[2, 4] = OCCUPIED
    assert _cells(_one_beam(grid, (0.5, 2.5, 0.0))) == {(2, c) for c in range(5)}


def test_line_of_sight_passes_through_unknown():
    grid = _free()
    grid[2, 2] = UNKNOWN
    grid[2, 3] = UNKNOWN
    grid[2, 5] = OCCUPIED
    assert _cells(_one_beam(grid, (0.5, 2.5, 0.0))) == {(2, c) for c in range(6)}


def test_range_limits_what_is_seen():
    # entries at 0, 0.5, 1.5, 2.5 m: a 2.2 m sensor reaches three cells
    assert _cells(_one_beam(_free(), (0.5, 2.5, 0.0), range_m=2.2)) == {(2, 0), (2, 1), (2, 2)}


def test_fov_sector_of_three_beams():
    got = visible_cells(_free(), SPEC, np.array([[0.5, 2.5, 0.0]]), range_m=10.0, fov_rad=math.pi / 2, beams=3)[0]
    # -45, 0 and +45 deg from a cell centre: the diagonals cross cell corners exactly and stop at the map edge
    expected = {(2, c) for c in range(7)} | {(3, 1), (4, 2), (1, 1), (0, 2)}
    assert _cells(got) == expected


def test_fov_sector_sees_nothing_behind():
    pose = np.array([[3.5, 2.5, 0.0]])                     # centre of cell (2, 3), facing east
    front = _cells(visible_cells(_free(), SPEC, pose, range_m=10.0, fov_rad=math.pi / 2, beams=91)[0])
    assert min(c for _, c in front) == 3                    # nothing west of the pose's own column
    assert {(2, c) for c in range(3, 7)} <= front
    assert (0, 3) not in front and (4, 3) not in front      # straight up and down lie outside the sector
    west = _cells(visible_cells(_free(), SPEC, np.array([[3.5, 2.5, math.pi]]), range_m=10.0,
                                fov_rad=math.pi / 2, beams=91)[0])
    assert max(c for _, c in west) == 3
    around = _cells(visible_cells(_free(), SPEC, pose, range_m=10.0, fov_rad=2 * math.pi, beams=360)[0])
    assert around == {(r, c) for r in range(5) for c in range(7)}


def test_several_poses_get_one_sorted_array_each():
    grid = _free()
    grid[2, 4] = OCCUPIED
    poses = np.array([[0.5, 2.5, 0.0], [6.5, 2.5, math.pi], [0.5, 0.5, math.pi / 2]])
    got = visible_cells(grid, SPEC, poses, range_m=10.0, fov_rad=0.1, beams=1)
    assert len(got) == 3
    assert _cells(got[0]) == {(2, c) for c in range(5)}
    assert _cells(got[1]) == {(2, 6), (2, 5), (2, 4)}
    assert _cells(got[2]) == {(r, 0) for r in range(5)}
    for arr in got:
        np.testing.assert_array_equal(arr, np.unique(arr))
    assert visible_cells(grid, SPEC, np.empty((0, 3)), range_m=1.0, fov_rad=1.0, beams=3) == []
