"""Tests of scoutworker.recon.raycast: exact cell sequences and entry/exit distances, grid exits, first blocking
cell."""

from __future__ import annotations

import math

import numpy as np

from scoutworker.recon.grid import GridSpec
from scoutworker.recon.raycast import MIN_SEGMENT_M, first_hit, traverse

SPEC = GridSpec(rows=4, cols=5, resolution_m=0.5, origin_xy_m=(1.0, -1.0))   # x in [1, 3.5), y in [-1, 1)


def _segments(cells, beam):
    v = cells.valid[beam]
    return (list(zip(cells.row[beam][v].tolist(), cells.col[beam][v].tolist())),
            cells.t_in_m[beam][v], cells.t_out_m[beam][v], cells.inside[beam][v])


def test_traverse_along_x_axis():
    # origin at the centre of cell (1, 0): (1.25, -0.25); beam east, 1.6 m long
    cells = traverse(SPEC, np.array([1.25, -0.25]), np.array([0.0]), 1.6)
    seq, t_in, t_out, inside = _segments(cells, 0)
    assert seq == [(1, 0), (1, 1), (1, 2), (1, 3)]
    np.testing.assert_allclose(t_in, [0.0, 0.25, 0.75, 1.25], atol=1e-12)
    np.testing.assert_allclose(t_out, [0.25, 0.75, 1.25, 1.6], atol=1e-12)
    assert inside.all()


def test_traverse_along_negative_y_axis_from_a_grid_line():
    # origin on the line y = 0 between rows 1 and 2: heading south it starts in row 1
    cells = traverse(SPEC, np.array([2.25, 0.0]), np.array([-math.pi / 2]), 0.9)
    seq, t_in, t_out, inside = _segments(cells, 0)
    assert seq == [(1, 2), (0, 2)]
    np.testing.assert_allclose(t_in, [0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(t_out, [0.5, 0.9], atol=1e-12)
    assert inside.all()


def test_traverse_45_degree_diagonal_through_cell_corners():
    spec = GridSpec(rows=6, cols=6, resolution_m=1.0)
    cells = traverse(spec, np.array([0.5, 0.5]), np.array([math.pi / 4]), 4.0)
    seq, t_in, t_out, inside = _segments(cells, 0)
    # the beam crosses cell corners exactly: no grazing segment through (0, 1) or (1, 0) is reported
    assert seq == [(0, 0), (1, 1), (2, 2), (3, 3)]
    s = math.sqrt(2.0)
    np.testing.assert_allclose(t_in, [0.0, 0.5 * s, 1.5 * s, 2.5 * s], atol=1e-9)
    np.testing.assert_allclose(t_out, [0.5 * s, 1.5 * s, 2.5 * s, 4.0], atol=1e-9)
    assert inside.all()


def test_traverse_shallow_diagonal_visits_every_crossed_cell():
    spec = GridSpec(rows=4, cols=4, resolution_m=1.0)
    # from (0.5, 0.5) towards (3.5, 2.0): slope 1/2, crosses x = 1 at y = 0.75, y = 1 at x = 1.5, x = 2 at y = 1.25,
    # x = 3 at y = 1.75, y = 2 at x = 3.5 (the end)
    angle = math.atan2(1.5, 3.0)
    length = math.hypot(3.0, 1.5)
    cells = traverse(spec, np.array([0.5, 0.5]), np.array([angle]), length)
    seq, t_in, t_out, _ = _segments(cells, 0)
    assert seq == [(0, 0), (0, 1), (1, 1), (1, 2), (1, 3)]
    k = length / 3.0                                  # metres of beam per metre of x
    np.testing.assert_allclose(t_in, [0.0, 0.5 * k, 1.0 * k, 1.5 * k, 2.5 * k], atol=1e-9)
    np.testing.assert_allclose(t_out[:-1], [0.5 * k, 1.0 * k, 1.5 * k, 2.5 * k], atol=1e-9)
    # the segments tile the beam without gaps
    np.testing.assert_allclose(t_in[1:], t_out[:-1])


def test_beam_leaving_the_grid_stops_at_the_first_outside_cell():
    cells = traverse(SPEC, np.array([2.75, 0.25]), np.array([0.0, math.pi]), 10.0)
    seq, t_in, t_out, inside = _segments(cells, 0)
    assert seq == [(2, 3), (2, 4), (2, 5)]
    np.testing.assert_array_equal(inside, [True, True, False])
    np.testing.assert_allclose(t_in, [0.0, 0.25, 0.75], atol=1e-12)
    seq, _, _, inside = _segments(cells, 1)
    assert seq == [(2, 3), (2, 2), (2, 1), (2, 0), (2, -1)]
    np.testing.assert_array_equal(inside, [True, True, True, True, False])
    # the outside segment is the last valid one of each beam
    for b in range(2):
        last = np.flatnonzero(cells.valid[b]).max()
        assert not cells.inside[b, last] and cells.valid[b, last + 1:].sum() == 0


def test_bundle_of_beams_with_broadcast_origin_matches_single_beams():
    angles = np.array([0.3, 1.9, -2.5, math.pi])
    bundle = traverse(SPEC, np.array([2.1, -0.3]), angles, 1.7)
    for b, a in enumerate(angles):
        one = traverse(SPEC, np.array([2.1, -0.3]), np.array([a]), 1.7)
        seq, t_in, t_out, inside = _segments(bundle, b)
        seq1, t_in1, t_out1, inside1 = _segments(one, 0)
        assert seq == seq1
        np.testing.assert_array_equal(t_in, t_in1)
        np.testing.assert_array_equal(inside, inside1)


def test_every_segment_is_longer_than_the_minimum():
    cells = traverse(SPEC, np.array([1.0, -1.0]), np.linspace(0, math.pi / 2, 17), 3.0)
    lengths = (cells.t_out_m - cells.t_in_m)[cells.valid]
    assert (lengths > MIN_SEGMENT_M).all()


def test_first_hit_finds_the_first_blocked_cell():
    blocked = np.zeros(SPEC.shape, dtype=bool)
    blocked[1, 3] = True
    blocked[1, 4] = True
    cells = traverse(SPEC, np.array([1.25, -0.25]), np.array([0.0, math.pi / 2]), 3.0)
    idx, has = first_hit(cells, blocked)
    np.testing.assert_array_equal(has, [True, True])
    assert (cells.row[0, idx[0]], cells.col[0, idx[0]]) == (1, 3)
    assert cells.t_in_m[0, idx[0]] == 1.25
    # the north beam meets no blocked cell: it stops at the map edge, which blocks
    assert (cells.row[1, idx[1]], cells.col[1, idx[1]]) == (4, 0)
    assert not cells.inside[1, idx[1]]
    assert cells.t_in_m[1, idx[1]] == 1.25


def test_first_hit_none_within_range():
    blocked = np.zeros(SPEC.shape, dtype=bool)
    blocked[1, 4] = True
    cells = traverse(SPEC, np.array([1.25, -0.25]), np.array([0.0]), 1.0)
    _, has = first_hit(cells, blocked)
    np.testing.assert_array_equal(has, [False])


def test_first_hit_in_the_origin_cell():
    blocked = np.zeros(SPEC.shape, dtype=bool)
    blocked[1, 0] = True
    idx, has = first_hit(traverse(SPEC, np.array([1.25, -0.25]), np.array([0.0]), 1.0), blocked)
    assert has[0] and idx[0] == 0
