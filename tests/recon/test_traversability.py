"""Tests of scoutworker.recon.traversability: T(q) of poses, segments, turns and paths; the clearance shortcut;
nesting."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scoutworker.recon.footprint import Disk, FootprintMasks, Rectangle
from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec, Window
from scoutworker.recon.traversability import (
    T_FREE,
    T_OBSTRUCTED,
    T_UNKNOWN,
    ClearanceField,
    classify_poses,
    classify_rotations,
    classify_segments,
    clearance_cap_m,
    path_sweep_state,
    segment_samples,
)

RES = 0.2
_MASKS: dict = {}


def masks(fp, heading_bins: int = 72) -> FootprintMasks:
    """Masks are immutable: build each (footprint, bins) once for the whole module."""
    key = (fp, heading_bins)
    if key not in _MASKS:
        _MASKS[key] = FootprintMasks(fp, RES, heading_bins=heading_bins)
    return _MASKS[key]


def _room() -> tuple[np.ndarray, GridSpec]:
    """4 x 4 m of free cells, one occupied cell (10, 14) = [2.8, 3.0) x [2.0, 2.2) and one unknown cell
    (4, 4) = [0.8, 1.0) x [0.8, 1.0)."""
    spec = GridSpec(20, 20, RES)
    grid = np.full(spec.shape, FREE, dtype=np.int8)
    grid[10, 14] = OCCUPIED
    grid[4, 4] = UNKNOWN
    return grid, spec


def test_ternary_classes_are_ordered():
    assert int(T_FREE) < int(T_UNKNOWN) < int(T_OBSTRUCTED)


def test_disk_poses_free_unknown_obstructed():
    grid, spec = _room()
    x = [2.1, 2.6, 1.1, 0.1, 3.0]
    y = [2.1, 2.1, 1.2, 2.0, 3.5]
    got = classify_poses(grid, spec, masks(Disk(0.3)), x, y, 0.0)
    # 0.7 m from the occupied cell; 0.2 m from it; 0.22 m from the unknown cell; leaves the map; open room
    np.testing.assert_array_equal(got, [T_FREE, T_OBSTRUCTED, T_UNKNOWN, T_OBSTRUCTED, T_FREE])
    assert got.dtype == np.uint8


def test_rectangle_poses_depend_on_heading():
    grid, spec = _room()
    m = masks(Rectangle(1.6, 0.4))
    # at (2.1, 2.1): heading east the front reaches x = 2.9 (the occupied cell), heading north it spans
    # x in [1.9, 2.3] only; heading west it spans x in [1.3, 2.9] again
    got = classify_poses(grid, spec, m, [2.1, 2.1, 2.1], [2.1, 2.1, 2.1], [0.0, math.pi / 2, math.pi])
    np.testing.assert_array_equal(got, [T_OBSTRUCTED, T_FREE, T_OBSTRUCTED])
    # in front of the unknown cell, heading north: x in [0.9, 1.3] overlaps its column, y in [0.4, 2.0] its row
    assert classify_poses(grid, spec, m, 1.1, 1.2, math.pi / 2)[0] == T_UNKNOWN
    assert classify_poses(grid, spec, m, 1.3, 1.2, math.pi / 2)[0] == T_FREE


def test_classify_rotations_uses_the_circumscribed_disk():
    grid, spec = _room()
    m = masks(Rectangle(1.6, 0.4))
    # at (2.1, 2.1) heading north is free but turning in place sweeps the occupied cell 0.7 m away (r_c = 0.82 m)
    np.testing.assert_array_equal(classify_rotations(grid, spec, m, [2.1, 1.5], [2.1, 3.0]), [T_OBSTRUCTED, T_FREE])
    # a disk turns without sweeping anything new
    assert classify_rotations(grid, spec, masks(Disk(0.3)), [2.1], [2.1])[0] == T_FREE


def test_clearance_field_distances():
    grid, spec = _room()
    cf = ClearanceField(grid, spec, cap_m=0.9)
    assert cf.nonfree_m[10, 10] == pytest.approx(0.8)          # 4 cells west of the occupied cell
    assert cf.occupied_m[10, 10] == pytest.approx(0.8)
    assert cf.nonfree_m[4, 6] == pytest.approx(0.4)            # 2 cells east of the unknown cell
    assert cf.occupied_m[4, 6] == pytest.approx(0.9)           # the cap (nearest occupied: the map edge, 1.4 m)
    assert cf.nonfree_m[0, 7] == pytest.approx(0.2)            # the map edge counts as occupied
    assert cf.occupied_m[10, 14] == 0.0 and cf.nonfree_m[4, 4] == 0.0
    assert float(cf.nonfree_m.max()) == pytest.approx(0.9)


def test_clearance_cap():
    m = masks(Disk(0.3))
    assert clearance_cap_m(m) == pytest.approx(m.reach_m + 0.4)


def test_clearance_shortcut_is_used():
    """The field alone decides poses far from anything: given a field of an all-free map, poses in an all-occupied
    grid far from the map edge come out free (the exact check would say obstructed). Not how it is meant to be
    used; it shows that the equivalence tests below exercise the shortcut."""
    spec = GridSpec(30, 30, RES)
    m = masks(Disk(0.3))
    field = ClearanceField(np.full(spec.shape, FREE, dtype=np.int8), spec, clearance_cap_m(m))
    blocked = np.full(spec.shape, OCCUPIED, dtype=np.int8)
    assert classify_poses(blocked, spec, m, [3.0, 0.3], [3.0, 3.0], 0.0, field).tolist() == [T_FREE, T_OBSTRUCTED]
    assert classify_poses(blocked, spec, m, [3.0], [3.0], 0.0)[0] == T_OBSTRUCTED


def test_segment_samples():
    x, y, yaw, seg = segment_samples(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]]),
                                     np.array([[0.1, 0.0], [1.0, 1.0], [2.0, -0.08]]), 0.04)
    # 0.1 m in ceil(0.1 / 0.04) = 3 steps; a zero-length segment gives its start; 0.08 m in 2 steps
    np.testing.assert_allclose(x, [0.0, 0.1 / 3, 0.2 / 3, 0.1, 1.0, 2.0, 2.0, 2.0])
    np.testing.assert_allclose(y, [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -0.04, -0.08])
    np.testing.assert_allclose(yaw, [0.0] * 5 + [-math.pi / 2] * 3)
    np.testing.assert_array_equal(seg, [0, 0, 0, 0, 1, 2, 2, 2])


def _passage() -> tuple[np.ndarray, GridSpec]:
    """8 x 5 m of free cells split by a wall x in [3.8, 4.2) (cols 19-20) with a 1.0 m passage y in [2.0, 3.0)
    (rows 10-14)."""
    spec = GridSpec(25, 40, RES)
    grid = np.full(spec.shape, FREE, dtype=np.int8)
    grid[:, 19:21] = OCCUPIED
    grid[10:15, 19:21] = FREE
    return grid, spec


def test_classify_segments_through_a_one_metre_passage():
    grid, spec = _passage()
    starts, ends = np.array([[2.0, 2.5]]), np.array([[6.0, 2.5]])
    assert classify_segments(grid, spec, masks(Disk(0.3)), starts, ends)[0] == T_FREE
    assert classify_segments(grid, spec, masks(Rectangle(3.0, 2.0)), starts, ends)[0] == T_OBSTRUCTED
    # the same rectangle is free in the open room left of the wall (x in [0.5, 3.5] along the whole segment)
    assert classify_segments(grid, spec, masks(Rectangle(3.0, 2.0)), [[2.0, 2.5]], [[2.0, 2.6]])[0] == T_FREE
    # the narrow rectangle also fits: 0.6 m wide, 0.2 m clearance on each side
    assert classify_segments(grid, spec, masks(Rectangle(3.0, 0.6)), starts, ends)[0] == T_FREE
    # off-centre by 0.3 m the disk touches the passage's side
    assert classify_segments(grid, spec, masks(Disk(0.3)), [[2.0, 2.2]], [[6.0, 2.2]])[0] == T_OBSTRUCTED


def test_classify_segments_unknown_and_several_at_once():
    grid, spec = _passage()
    grid[12, 30] = UNKNOWN                                      # [6.0, 6.2) x [2.4, 2.6), beyond the passage
    m = masks(Disk(0.3))
    starts = np.array([[2.0, 2.5], [2.0, 2.5], [1.0, 1.0]])
    ends = np.array([[7.0, 2.5], [5.0, 2.5], [1.0, 4.0]])
    np.testing.assert_array_equal(classify_segments(grid, spec, m, starts, ends), [T_UNKNOWN, T_FREE, T_FREE])
    assert classify_segments(grid, spec, m, np.empty((0, 2)), np.empty((0, 2))).shape == (0,)


def test_path_sweep_state_turns_sweep_the_shorter_arc():
    spec = GridSpec(30, 30, RES)
    m = masks(Rectangle(2.0, 0.3))
    path = np.array([[1.5, 2.5], [2.5, 2.5], [2.5, 4.5]])      # east, then a left turn of 90 deg at (2.5, 2.5)
    # an obstacle cell on the 45 deg diagonal from the turning point, 0.6 m out: inside the arc 0 -> 90 deg
    grid = np.full(spec.shape, FREE, dtype=np.int8)
    grid[14, 14] = OCCUPIED                                     # [2.8, 3.0) x [2.8, 3.0)
    segs, turns = path_sweep_state(grid, spec, m, path)
    np.testing.assert_array_equal(segs, [T_FREE, T_FREE])
    np.testing.assert_array_equal(turns, [T_OBSTRUCTED])
    # the mirror image at -45 deg is outside the arc: the turn is free
    grid = np.full(spec.shape, FREE, dtype=np.int8)
    grid[10, 14] = OCCUPIED                                     # [2.8, 3.0) x [2.0, 2.2)
    segs, turns = path_sweep_state(grid, spec, m, path)
    np.testing.assert_array_equal(segs, [T_FREE, T_FREE])
    np.testing.assert_array_equal(turns, [T_FREE])
    # turning right (east, then south) sweeps -45 deg: obstructed
    segs, turns = path_sweep_state(grid, spec, m, np.array([[1.5, 2.5], [2.5, 2.5], [2.5, 1.2]]))
    np.testing.assert_array_equal(turns, [T_OBSTRUCTED])


def test_path_sweep_state_of_short_paths():
    spec = GridSpec(30, 30, RES)
    grid = np.full(spec.shape, FREE, dtype=np.int8)
    segs, turns = path_sweep_state(grid, spec, masks(Disk(0.3)), np.array([[1.0, 1.0], [4.0, 1.0]]))
    np.testing.assert_array_equal(segs, [T_FREE])
    assert turns.shape == (0,)


# -- properties over random maps -----------------------------------------------------------------------------------

def _random_grid(seed: int, p_nonfree: float, p_unknown_of_nonfree: float, shape=(24, 24)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    grid = np.full(shape, FREE, dtype=np.int8)
    nonfree = rng.random(shape) < p_nonfree
    unknown = rng.random(shape) < p_unknown_of_nonfree
    grid[nonfree & unknown] = UNKNOWN
    grid[nonfree & ~unknown] = OCCUPIED
    return grid


_FOOTPRINTS = st.sampled_from([Disk(0.3), Disk(0.55), Rectangle(1.0, 0.6), Rectangle(1.6, 0.4)])
_GRIDS = st.tuples(st.integers(0, 2**31), st.sampled_from([0.0, 0.005, 0.02, 0.1, 0.4]), st.floats(0.0, 1.0))


@settings(max_examples=80, deadline=None)
@given(fp=_FOOTPRINTS, bins=st.sampled_from([8, 72]), grid_args=_GRIDS, pose_seed=st.integers(0, 2**31))
def test_clearance_field_gives_the_same_classes(fp, bins, grid_args, pose_seed):
    grid = _random_grid(*grid_args)
    spec = GridSpec(*grid.shape, RES)
    m = masks(fp, bins)
    field = ClearanceField(grid, spec, clearance_cap_m(m))
    rng = np.random.default_rng(pose_seed)
    x, y = rng.uniform(-0.5, 5.3, 200), rng.uniform(-0.5, 5.3, 200)
    yaw = rng.uniform(-math.pi, math.pi, 200)
    np.testing.assert_array_equal(classify_poses(grid, spec, m, x, y, yaw, field),
                                  classify_poses(grid, spec, m, x, y, yaw))
    np.testing.assert_array_equal(classify_rotations(grid, spec, m, x, y, field),
                                  classify_rotations(grid, spec, m, x, y))
    starts, ends = np.column_stack([x[:40], y[:40]]), np.column_stack([x[40:80], y[40:80]])
    np.testing.assert_array_equal(classify_segments(grid, spec, m, starts, ends, field),
                                  classify_segments(grid, spec, m, starts, ends))


def test_clearance_field_same_classes_with_coarse_heading_bins():
    """Regression: the shortcut called this pose free while the exact masks call it obstructed, because reach_m
    underestimated the grown rectangle's corners."""
    spec = GridSpec(80, 80, RES)
    m = masks(Rectangle(4.85, 2.2), heading_bins=8)
    grid = np.full(spec.shape, FREE, dtype=np.int8)
    grid[29, 22] = OCCUPIED            # offset (-11, -18) cells: in the heading-0 mask of subcell bin (0, 0)
    field = ClearanceField(grid, spec, clearance_cap_m(m))
    pose = (8.025, 8.025, 0.0)         # cell (40, 40), subcell bin (0, 0)
    assert classify_poses(grid, spec, m, *pose)[0] == T_OBSTRUCTED
    assert classify_poses(grid, spec, m, *pose, clearance=field)[0] == T_OBSTRUCTED


@settings(max_examples=40, deadline=None)
@given(grid_args=_GRIDS, change_seed=st.integers(0, 2**31), r0=st.integers(0, 23), c0=st.integers(0, 23),
       h=st.integers(1, 8), w=st.integers(1, 8))
def test_clearance_update_on_a_window_equals_a_full_recompute(grid_args, change_seed, r0, c0, h, w):
    grid = _random_grid(*grid_args)
    spec = GridSpec(*grid.shape, RES)
    cap = clearance_cap_m(masks(Disk(0.3)))
    field = ClearanceField(grid, spec, cap)
    window = Window(r0, c0, min(r0 + h, 24), min(c0 + w, 24))
    rng = np.random.default_rng(change_seed)
    grid[window.slices] = rng.choice(np.array([UNKNOWN, FREE, OCCUPIED], dtype=np.int8),
                                     size=grid[window.slices].shape)
    field.update(grid, window)
    fresh = ClearanceField(grid, spec, cap)
    np.testing.assert_array_equal(field.nonfree_m, fresh.nonfree_m)
    np.testing.assert_array_equal(field.occupied_m, fresh.occupied_m)


def test_clearance_update_with_an_empty_window_changes_nothing():
    grid, spec = _room()
    field = ClearanceField(grid, spec, 0.9)
    before = field.nonfree_m.copy()
    grid[:] = OCCUPIED
    field.update(grid, Window(3, 3, 3, 9))
    np.testing.assert_array_equal(field.nonfree_m, before)


_NESTED = st.tuples(st.sampled_from([0.2, 0.3]), st.floats(0.0, 1.0), st.floats(0.0, 1.0))


@settings(max_examples=60, deadline=None)
@given(sizes=_NESTED, grid_args=_GRIDS, pose_seed=st.integers(0, 2**31))
def test_worker_free_implies_scout_free(sizes, grid_args, pose_seed):
    """Nesting (eq. nested_traversability): a worker rectangle that contains the scout disk."""
    r, extra_l, extra_w = sizes
    scout = masks(Disk(r))
    worker = masks(Rectangle(round(2 * r + extra_l, 2), round(2 * r + extra_w, 2)))
    grid = _random_grid(*grid_args)
    spec = GridSpec(*grid.shape, RES)
    rng = np.random.default_rng(pose_seed)
    x, y = rng.uniform(-0.5, 5.3, 300), rng.uniform(-0.5, 5.3, 300)
    yaw = rng.uniform(-math.pi, math.pi, 300)
    t_s = classify_poses(grid, spec, scout, x, y, yaw)
    t_w = classify_poses(grid, spec, worker, x, y, yaw)
    assert not ((t_w == T_FREE) & (t_s != T_FREE)).any()
    assert not ((t_s == T_OBSTRUCTED) & (t_w != T_OBSTRUCTED)).any()
    # and for whole segments
    starts, ends = np.column_stack([x[:50], y[:50]]), np.column_stack([x[50:100], y[50:100]])
    s_s = classify_segments(grid, spec, scout, starts, ends)
    s_w = classify_segments(grid, spec, worker, starts, ends)
    assert not ((s_w == T_FREE) & (s_s != T_FREE)).any()
    assert not ((s_s == T_OBSTRUCTED) & (s_w != T_OBSTRUCTED)).any()


def _classes_from_cells(grid, spec, m, x, y, yaw) -> np.ndarray:
    """Reference T(q): read every mask cell with bounds checks (beyond the edge is occupied), worst cell wins."""
    rows, cols = m.cells(x, y, yaw, spec.origin_xy_m)
    inside = spec.in_bounds(rows, cols)
    vals = np.where(inside, grid[np.clip(rows, 0, spec.rows - 1), np.clip(cols, 0, spec.cols - 1)], OCCUPIED)
    return np.where((vals == OCCUPIED).any(axis=1), T_OBSTRUCTED,
                    np.where((vals == FREE).all(axis=1), T_FREE, T_UNKNOWN))


@settings(max_examples=60, deadline=None)
@given(fp=_FOOTPRINTS, bins=st.sampled_from([8, 72]), grid_args=_GRIDS, pose_seed=st.integers(0, 2**31))
def test_flat_gather_of_interior_poses_equals_reading_each_mask_cell(fp, bins, grid_args, pose_seed):
    """Interior poses are read with one flat gather, poses near the edge with bounds checks: both must give what
    reading the mask cells one by one gives, on a non-square grid with an offset origin and poses off the map."""
    grid = _random_grid(*grid_args)[:, :21]
    spec = GridSpec(*grid.shape, RES, (-1.3, 0.7))
    m = masks(fp, bins)
    rng = np.random.default_rng(pose_seed)
    x, y = rng.uniform(-2.0, 3.8, 300), rng.uniform(0.0, 6.8, 300)
    yaw = rng.uniform(-math.pi, math.pi, 300)
    got = classify_poses(grid, spec, m, x, y, yaw)
    np.testing.assert_array_equal(got, _classes_from_cells(grid, spec, m, x, y, yaw))
    row, col = spec.cell_of(x, y)
    r = m.reach_cells
    interior = (row >= r) & (row < spec.rows - r) & (col >= r) & (col < spec.cols - r)
    assert interior.any() and (~interior).any()                 # both paths were taken


def _capped_reference(grid: np.ndarray, blocked_of, res: float, cap: float) -> np.ndarray:
    """The field's definition over the whole map at once: capped distance to the nearest blocked cell centre, the
    cells beyond the map edge blocked."""
    from scipy import ndimage
    blocked = np.pad(blocked_of(grid), 1, constant_values=True)
    return np.minimum(ndimage.distance_transform_edt(~blocked)[1:-1, 1:-1] * res, cap).astype(np.float32)


@pytest.mark.parametrize("seed", range(5))
def test_clearance_field_on_tiles_equals_the_whole_map_at_once(seed):
    """A map several tiles wide (512 cells), with unknown expanses, free rooms with sparse obstacles (distances up to
    the cap) and walls across tile borders: the field made and updated tile by tile equals the whole-map distances,
    bit for bit."""
    rng = np.random.default_rng(seed)
    # the last map is four tiles a side: tiles inside it hold no occupied cell within the cap, nor the map edge
    rows, cols = (int(v) for v in rng.integers(520, 1200, 2)) if seed < 4 else (2048, 1900)
    grid = np.full((rows, cols), UNKNOWN, dtype=np.int8)
    for _ in range(6):                                           # rooms of free cells with scattered walls
        r, c = int(rng.integers(0, rows)), int(rng.integers(0, cols))
        h, w = int(rng.integers(5, 400)), int(rng.integers(5, 400))
        grid[r:r + h, c:c + w] = rng.choice(np.array([FREE, OCCUPIED], dtype=np.int8),
                                            size=grid[r:r + h, c:c + w].shape, p=[0.998, 0.002])
    grid[:, int(rng.integers(0, cols))] = OCCUPIED               # a wall across the map
    spec = GridSpec(rows, cols, RES)
    cap = clearance_cap_m(masks(Rectangle(4.85, 2.2), heading_bins=8))
    field = ClearanceField(grid, spec, cap)
    np.testing.assert_array_equal(field.occupied_m, _capped_reference(grid, lambda g: g == OCCUPIED, RES, cap))
    for _ in range(3):
        r, c = int(rng.integers(0, rows)), int(rng.integers(0, cols))
        window = Window(r, c, min(r + int(rng.integers(1, 700)), rows), min(c + int(rng.integers(1, 700)), cols))
        grid[window.slices] = rng.choice(np.array([UNKNOWN, FREE, OCCUPIED], dtype=np.int8),
                                         size=grid[window.slices].shape, p=[0.05, 0.945, 0.005])
        field.update(grid, window)
        np.testing.assert_array_equal(field.nonfree_m, _capped_reference(grid, lambda g: g != FREE, RES, cap))
        np.testing.assert_array_equal(field.occupied_m, _capped_reference(grid, lambda g: g == OCCUPIED, RES, cap))
