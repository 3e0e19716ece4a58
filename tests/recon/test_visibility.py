"""Tests of scoutworker.recon.visibility: Vis(q; r, phi) with occupied cells blocking and unknown cells passing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec
from scoutworker.recon.mapping import beam_angles
from scoutworker.recon.raycast import first_hit, traverse
from scoutworker.recon.visibility import directions_for, visible_cells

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


def _exact(grid, spec, pose, angles, range_m):
    """Reference: an exact traversal of every beam from the pose, stopped at the first occupied cell."""
    cells = traverse(spec, np.asarray(pose[:2], dtype=float), angles, range_m)
    hit_idx, has = first_hit(cells, grid == OCCUPIED)
    last = np.where(has, hit_idx, cells.row.shape[1])
    keep = cells.inside & (np.arange(cells.row.shape[1])[None, :] <= last[:, None])
    return np.unique(spec.flat(cells.row[keep], cells.col[keep]))


@pytest.mark.parametrize("fov_deg, beams", [(360, 360), (180, 180), (90, 45)])
def test_table_prediction_equals_an_exact_traversal_from_the_cell_centre(fov_deg, beams):
    rng = np.random.default_rng(fov_deg + beams)
    spec = GridSpec(60, 70, 0.1, (-1.0, 2.0))
    grid = rng.choice(np.array([FREE, UNKNOWN, OCCUPIED], dtype=np.int8), size=spec.shape, p=[0.7, 0.2, 0.1])
    fov = math.radians(fov_deg)
    step = 2 * math.pi / directions_for(fov, beams)
    rows, cols = rng.integers(0, spec.rows, 12), rng.integers(0, spec.cols, 12)
    x, y = spec.center_of(rows, cols)
    yaw = rng.integers(0, 10_000, 12) * step                     # headings on table directions
    poses = np.column_stack([x, y, yaw])
    got = visible_cells(grid, spec, poses, range_m=2.5, fov_rad=fov, beams=beams)
    for pose, cells in zip(poses, got):
        angles = np.rint(beam_angles(pose[2], fov, beams) / step) * step
        np.testing.assert_array_equal(cells, _exact(grid, spec, pose, angles, 2.5))


def test_off_centre_pose_and_heading_are_rounded_to_the_table():
    rng = np.random.default_rng(7)
    spec = GridSpec(40, 40, 0.1)
    grid = rng.choice(np.array([FREE, OCCUPIED], dtype=np.int8), size=spec.shape, p=[0.93, 0.07])
    fov, beams = math.pi, 90
    step = 2 * math.pi / directions_for(fov, beams)
    assert step <= (fov / (beams - 1)) / 4 + 1e-12                # at least four table directions per beam spacing
    pose = np.array([2.037, 1.962, 0.3141])                       # inside cell (19, 20), heading off the table
    got = visible_cells(grid, spec, pose[None, :], range_m=1.5, fov_rad=fov, beams=beams)[0]
    centre = np.array([*spec.center_of(19, 20), 0.0])
    angles = np.rint(beam_angles(pose[2], fov, beams) / step) * step
    np.testing.assert_array_equal(got, _exact(grid, spec, centre, angles, 1.5))


def test_many_poses_are_batched_without_changing_the_answer(monkeypatch):
    import scoutworker.recon.visibility as vis

    rng = np.random.default_rng(3)
    spec = GridSpec(50, 50, 0.2)
    grid = rng.choice(np.array([FREE, OCCUPIED], dtype=np.int8), size=spec.shape, p=[0.9, 0.1])
    r, c = rng.integers(0, 50, 30), rng.integers(0, 50, 30)
    poses = np.column_stack([*spec.center_of(r, c), rng.uniform(-3, 3, 30)])
    whole = visible_cells(grid, spec, poses, range_m=3.0, fov_rad=2.0, beams=40)
    monkeypatch.setattr(vis, "_BATCH_ELEMENTS", 1)                # one pose per batch
    for a, b in zip(whole, visible_cells(grid, spec, poses, range_m=3.0, fov_rad=2.0, beams=40)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("fov_deg, beams", [(360, 360), (360, 90), (180, 120), (90, 45), (270, 61), (40, 1)])
def test_occluding_a_fan_equals_casting_it_again(fov_deg, beams):
    """New walls shrink the kept fans (scoutworker.recon.visibility.occlude) to exactly what a fresh cast on the new
    map sees: the same prefix per beam, the same cells, the same count of ray entries per cell."""
    from scoutworker.recon.visibility import occlude, visible_fans

    rng = np.random.default_rng(fov_deg * 1000 + beams)
    spec = GridSpec(50, 60, 0.1, (0.3, -0.4))
    grid = rng.choice(np.array([FREE, UNKNOWN, OCCUPIED], dtype=np.int8), size=spec.shape, p=[0.5, 0.47, 0.03])
    fov, kw = math.radians(fov_deg), dict(range_m=2.2, fov_rad=math.radians(fov_deg), beams=beams)
    rows, cols = rng.integers(0, spec.rows, 15), rng.integers(0, spec.cols, 15)
    poses = np.column_stack([*spec.center_of(rows, cols), rng.uniform(-math.pi, math.pi, 15)])
    before = visible_fans(grid, spec, poses, **kw)
    walls = np.flatnonzero((grid.reshape(-1) != OCCUPIED) & (rng.random(grid.size) < 0.04))
    after_grid = grid.copy()
    after_grid.reshape(-1)[walls] = OCCUPIED
    after = visible_fans(after_grid, spec, poses, **kw)
    is_wall = np.zeros(grid.size, dtype=bool)
    is_wall[walls] = True
    pair_pose = np.concatenate([np.full(c.size, i) for i, c in enumerate(before.cells)])
    pair_cell = np.concatenate(before.cells)
    on = is_wall[pair_cell]
    seen, lost_pose, lost_cell = occlude(spec, poses, before.seen, pair_pose[on], pair_cell[on], **kw)
    np.testing.assert_array_equal(seen, after.seen)
    assert (seen < before.seen).any() and fov > 0                  # some beams were cut: the check is not vacuous
    for i in range(len(poses)):
        mine = lost_cell[lost_pose == i]
        left = before.counts[i] - np.bincount(np.searchsorted(before.cells[i], mine),
                                              minlength=before.cells[i].size)
        assert np.isin(mine, before.cells[i]).all()
        np.testing.assert_array_equal(before.cells[i][left > 0], after.cells[i])
        np.testing.assert_array_equal(left[left > 0], after.counts[i])
