"""Tests of scoutworker.recon.scout_graph: G_S nodes and bookkeeping, incremental update, scout-safe edges and
Vis(v)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from scoutworker.recon.footprint import Disk, FootprintMasks
from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec, Window, frontier_mask
from scoutworker.recon.scout_graph import ScoutGraph, SensorModel
from scoutworker.recon.traversability import (
    T_FREE,
    T_OBSTRUCTED,
    T_UNKNOWN,
    ClearanceField,
    classify_rotations,
    classify_segments,
    clearance_cap_m,
)
from scoutworker.recon.visibility import visible_cells

SPEC = GridSpec(30, 30, 0.2)                              # 6 x 6 m
MASKS = FootprintMasks(Disk(0.3), 0.2)
SENSOR = SensorModel(range_m=3.0, fov_rad=2 * math.pi, beams=90)
SPACING_M = 0.8


def _graph(seed: int = 0, per_update: int = 6) -> ScoutGraph:
    return ScoutGraph(SPEC, MASKS, SENSOR, spacing_m=SPACING_M, candidates_per_update=per_update,
                      rng=np.random.default_rng(seed))


def _half_open() -> np.ndarray:
    """x < 3 m free (cols 0-14), the rest unknown: the frontier is column 14."""
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    grid[:, :15] = FREE
    return grid


def _update(sg: ScoutGraph, grid: np.ndarray, window: Window | None = None) -> list[int]:
    field = ClearanceField(grid, SPEC, clearance_cap_m(MASKS))
    return sg.update(grid, field, Window(0, 0, 30, 30) if window is None else window, frontier_mask(grid))


def _edge_set(sg: ScoutGraph) -> set[tuple[int, int]]:
    return {tuple(e) for e in sg.edges_array().tolist()}


def test_add_node_and_mark_visited():
    sg = _graph()
    assert len(sg) == 0
    assert sg.add_node((1.0, 2.0, 0.5), visited=True) == 0
    assert sg.add_node(np.array([3.0, 2.0, -1.0])) == 1
    assert len(sg) == 2
    np.testing.assert_array_equal(sg.poses, [[1.0, 2.0, 0.5], [3.0, 2.0, -1.0]])
    np.testing.assert_array_equal(sg.visited, [True, False])
    sg.mark_visited(1)
    np.testing.assert_array_equal(sg.visited, [True, True])
    assert sg.adjacency().shape == (2, 2) and sg.adjacency().nnz == 0     # two nodes, no edge yet
    assert sg.vis[0].size == 0 and sg.edges_array().shape == (0, 2)


def test_vis_index_of_nodes_that_see_nothing_yet():
    sg = _graph()
    cells, owner = sg.vis_index()
    assert cells.size == 0 and owner.size == 0
    sg.add_node((1.0, 1.0, 0.0))
    sg.add_node((2.0, 1.0, 0.0))
    cells, owner = sg.vis_index()                # recomputed after add_node
    assert cells.size == 0 and owner.size == 0


def test_distances_and_path_poses():
    sg = _graph()
    for p in [(0.0, 0.0, 0.0), (3.0, 0.0, 0.0), (3.0, 4.0, 0.0), (9.0, 9.0, 2.0)]:
        sg.add_node(p)
    sg.add_edge(0, 1, 3.0)
    sg.add_edge(1, 2, 4.0)
    sg.add_edge(0, 2, 8.0)
    dist, pred = sg.distances_from(0)
    np.testing.assert_array_equal(dist, [0.0, 3.0, 7.0, np.inf])     # node 3 is unreachable
    assert sg.path_to(pred, 2) == [0, 1, 2]
    assert sg.path_to(pred, 0) == [0]
    sg.add_edge(2, 3, 1.0)                                   # the cached adjacency follows a new edge
    assert sg.distances_from(0)[0][3] == 8.0
    sg.add_edge(0, 2, 6.0)                                   # and a re-weighted one
    dist, pred = sg.distances_from(0)
    assert dist[2] == 6.0 and sg.path_to(pred, 3) == [0, 2, 3]
    poses = sg.path_poses([0, 1, 2])
    np.testing.assert_allclose(poses, [[0, 0, 0], [3, 0, math.pi / 2], [3, 4, 0]])
    np.testing.assert_array_equal(sg.path_poses([3]), [[9.0, 9.0, 2.0]])
    np.testing.assert_array_equal(sg.edges_array(), [[0, 1], [1, 2], [0, 2], [2, 3]])     # in the order added


def test_update_with_an_empty_window_does_nothing():
    sg = _graph()
    sg.add_node((1.5, 3.0, 0.0), visited=True)
    assert _update(sg, _half_open(), Window(4, 4, 4, 9)) == []
    assert len(sg) == 1


def test_update_without_frontier_adds_no_node():
    sg = _graph()
    sg.add_node((1.5, 3.0, 0.0), visited=True)
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)
    assert _update(sg, grid) == []


def test_update_on_an_open_map():
    grid = _half_open()
    sg = _graph()
    sg.add_node((1.5, 3.0, 0.0), visited=True)
    new = _update(sg, grid)
    assert new == list(range(1, len(sg))) and 1 <= len(new) <= 6
    xy = sg.poses[:, :2]
    # in free space only, and where the scout can turn in place
    r, c = SPEC.cell_of(xy[new, 0], xy[new, 1])
    assert (grid[r, c] == FREE).all()
    np.testing.assert_array_equal(classify_rotations(grid, SPEC, MASKS, xy[new, 0], xy[new, 1]), T_FREE)
    # at least the spacing apart, the start node included
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(len(sg), 1)].min() >= SPACING_M
    # within the sampling radius of the frontier, facing it (the frontier lies due east)
    fr, fc = np.nonzero(frontier_mask(grid))
    fx, fy = SPEC.center_of(fr, fc)
    near, _ = cKDTree(np.column_stack([fx, fy])).query(xy[new])
    assert (near <= 0.5 * SENSOR.range_m + 1e-9).all()
    np.testing.assert_allclose(sg.poses[new, 2], 0.0)
    assert not sg.visited[new].any()


def test_update_edges_are_exactly_the_scout_safe_pairs_in_range():
    grid = _half_open()
    grid[14:17, 5:8] = OCCUPIED                       # a pillar in the free half
    sg = _graph(seed=3, per_update=10)
    sg.add_node((0.5, 0.5, 0.0), visited=True)
    _update(sg, grid)
    xy = sg.poses[:, :2]
    pairs = [(u, v) for u, v in itertools.combinations(range(len(sg)), 2)
             if math.hypot(*(xy[u] - xy[v])) <= sg.edge_radius_m]
    ends = np.array(pairs)
    states = classify_segments(grid, SPEC, MASKS, xy[ends[:, 0]], xy[ends[:, 1]])
    assert _edge_set(sg) == {p for p, s in zip(pairs, states) if s == T_FREE}
    assert (states == T_OBSTRUCTED).any()             # the pillar blocks some pairs: the check is not vacuous
    for (u, v), w in zip(sg.edges_array(), sg.edge_lengths_m()):
        assert w == pytest.approx(math.hypot(*(xy[u] - xy[v])))
    assert sg.edge_radius_m == pytest.approx(3 * SPACING_M)


def test_every_node_keeps_the_informative_part_of_what_it_sees():
    grid = _half_open()
    sg = _graph()
    sg.add_node((1.5, 3.0, 0.0), visited=True)
    _update(sg, grid)
    informative = ((grid == UNKNOWN) | frontier_mask(grid)).reshape(-1)
    full = visible_cells(grid, SPEC, sg.poses, range_m=SENSOR.range_m, fov_rad=SENSOR.fov_rad, beams=SENSOR.beams)
    for nid in range(len(sg)):
        cells = sg.vis[nid]
        assert cells.size > 0
        np.testing.assert_array_equal(cells, full[nid][informative[full[nid]]])
        assert full[nid].size > cells.size                # the known free interior is left out
        r, c = np.divmod(cells, SPEC.cols)
        x, y = SPEC.center_of(r, c)
        # a cell is seen when the beam enters it within range: its centre lies within range + half a diagonal
        assert (np.hypot(x - sg.poses[nid, 0], y - sg.poses[nid, 1]) <= SENSOR.range_m + 0.2 * math.sqrt(0.5)).all()
    cells, owner = sg.vis_index()
    np.testing.assert_array_equal(cells, np.concatenate(sg.vis))
    np.testing.assert_array_equal(owner, np.repeat(np.arange(len(sg)), [v.size for v in sg.vis]))


def test_a_free_cell_turning_occupied_refreshes_the_nodes_in_range():
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)
    grid[:, 18:] = UNKNOWN                            # x >= 3.6 m unknown
    sg = _graph()
    a = sg.add_node((1.5, 5.1, 0.0), visited=True)
    far = sg.add_node((3.3, 0.5, 0.0), visited=True)
    _update(sg, grid)
    before = sg.vis[a].copy()
    assert before.size
    grid[25, 10:13] = OCCUPIED                        # known-free cells east of node a turn out to be a wall
    wall = SPEC.flat(np.full(3, 25), np.arange(10, 13))
    far_before = sg.vis[far].copy()
    field = ClearanceField(grid, SPEC, clearance_cap_m(MASKS))
    sg.update(grid, field, Window(25, 10, 26, 13), frontier_mask(grid), wall, wall)
    # the wall shadows part of the unknown band for node a; node far (> range from the wall) keeps its set
    informative = ((grid == UNKNOWN) | frontier_mask(grid)).reshape(-1)
    now = visible_cells(grid, SPEC, sg.poses[[a]], range_m=SENSOR.range_m, fov_rad=SENSOR.fov_rad,
                        beams=SENSOR.beams)[0]
    np.testing.assert_array_equal(sg.vis[a], now[informative[now]])
    assert sg.vis[a].size < before.size
    assert far_before.size
    np.testing.assert_array_equal(sg.vis[far], far_before)


def test_pending_edges_are_retried_when_their_area_is_observed():
    grid = _half_open()
    grid[12:18, 4:9] = UNKNOWN                        # an unobserved blob inside the free half
    sg = _graph(seed=1, per_update=12)
    sg.add_node((0.5, 0.5, 0.0), visited=True)
    _update(sg, grid)
    xy = sg.poses[:, :2]
    pairs = [(u, v) for u, v in itertools.combinations(range(len(sg)), 2)
             if math.hypot(*(xy[u] - xy[v])) <= sg.edge_radius_m]
    ends = np.array(pairs)
    before = classify_segments(grid, SPEC, MASKS, xy[ends[:, 0]], xy[ends[:, 1]])
    unknown_pairs = {p for p, s in zip(pairs, before) if s == T_UNKNOWN}
    assert unknown_pairs and not unknown_pairs & _edge_set(sg)
    # the blob turns out free: only its window changed, and its pending edges become edges
    n_before = len(sg)
    grid[12:18, 4:9] = FREE
    new = _update(sg, grid, Window(12, 4, 18, 9))
    after = classify_segments(grid, SPEC, MASKS, xy[ends[:, 0]], xy[ends[:, 1]])
    now_free = {p for p, s in zip(pairs, after) if s == T_FREE}
    assert unknown_pairs & now_free == unknown_pairs          # the blob was the only unknown on those segments
    assert unknown_pairs <= _edge_set(sg)
    assert new == list(range(n_before, len(sg)))


def test_redundancy_checks_every_node_within_the_spacing_and_its_heading():
    sector = SensorModel(range_m=3.0, fov_rad=math.pi / 2, beams=30)
    sg = ScoutGraph(SPEC, MASKS, sector, spacing_m=SPACING_M, candidates_per_update=6, rng=np.random.default_rng(0))
    for k in range(10):                                   # ten nodes around (3, 3) looking west, nearest first
        sg.add_node((3.0 + 0.05 * (k + 1), 3.0, math.pi))
    sg.add_node((3.0 + 0.7, 3.0, 0.1))                    # the eleventh nearest looks east
    x, y = np.array([3.0, 3.0, 5.5]), np.array([3.0, 3.0, 5.5])
    yaw = np.array([0.0, math.pi / 2 + 0.3, 0.0])
    # east: the far east-looking node makes it redundant; north-ish: no node looks within 45 deg of it;
    # far away: nothing within the spacing
    np.testing.assert_array_equal(sg._redundant(x, y, yaw), [True, False, False])
    full = ScoutGraph(SPEC, MASKS, SENSOR, spacing_m=SPACING_M, candidates_per_update=6,
                      rng=np.random.default_rng(0))
    full.add_node((3.5, 3.0, math.pi))
    # a full-circle sensor: any node within the spacing, whatever it faces
    np.testing.assert_array_equal(full._redundant(x, y, yaw), [True, True, False])


def test_the_first_non_redundant_candidates_keep_the_random_order():
    sg = _graph()
    sg.add_node((1.0, 1.0, 0.0))
    x = np.array([1.1, 4.0, 1.2, 5.0, 3.0])
    y = np.full(5, 1.0)
    order = np.array([4, 0, 3, 2, 1])
    # 0 and 2 lie within the spacing of the node; the others keep their order in the permutation
    np.testing.assert_array_equal(sg._first_not_redundant(x, y, np.zeros(5), order, 2), [4, 3])
    np.testing.assert_array_equal(sg._first_not_redundant(x, y, np.zeros(5), order, 9), [4, 3, 1])


def test_shrinking_fans_for_new_walls_keeps_what_casting_them_again_keeps():
    """Scans reveal a walled world strip by strip; G_S shrinking its fans (the default) and G_S casting every
    affected node again must hold the same Vis(v) after every update, and some nodes must have been shrunk."""
    rng = np.random.default_rng(5)
    world = np.where(rng.random(SPEC.shape) < 0.06, OCCUPIED, FREE).astype(np.int8)
    world[2:8, 2:8] = FREE
    shrink, cast = _graph(seed=2), _graph(seed=2)
    cast._vis.shrink_fans = False
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    for sg in (shrink, cast):
        sg.add_node((1.0, 1.0, 0.0), visited=True)
    shrunk = []
    real = shrink._vis._shrink
    shrink._vis._shrink = lambda ids, *args: (shrunk.append(ids.size), real(ids, *args))
    for c1 in range(10, 31, 4):
        before = grid.copy()
        grid[:, :c1] = world[:, :c1]
        became = np.flatnonzero(((grid == OCCUPIED) & (before != OCCUPIED)).reshape(-1))
        from_free = np.flatnonzero(((grid == OCCUPIED) & (before == FREE)).reshape(-1))
        field = ClearanceField(grid, SPEC, clearance_cap_m(MASKS))
        win = Window(0, 0, 30, c1)
        for sg in (shrink, cast):
            sg.update(grid, field, win, frontier_mask(grid), became, from_free)
        assert len(shrink) == len(cast)
        for a, b in zip(shrink.vis, cast.vis):
            np.testing.assert_array_equal(a, b)
    assert len(shrink) > 5 and sum(shrunk) > 5                  # the shrinking path was taken, for several nodes


def test_a_resampling_near_the_same_targets_reuses_the_transform_and_samples_as_a_fresh_one():
    """Resampling near the targets of the last resampling takes the kept nearest-frontier cells: the nodes it adds
    and the random stream after it are those of a graph that computes them afresh; other targets are computed."""
    grid = _half_open()
    field = ClearanceField(grid, SPEC, clearance_cap_m(MASKS))
    seeds = np.flatnonzero(frontier_mask(grid))[::3]
    graphs = [_graph(5, per_update=2), _graph(5, per_update=2)]
    for sg in graphs:
        sg.add_node((1.5, 3.0, 0.0), visited=True)
        sg.resample_near(grid, field, seeds, frontier_mask(grid))
    kept = graphs[0]._near
    assert kept is not None
    for sg in graphs:                                          # a scan's sampling in between leaves it kept
        sg.update(grid, field, Window(0, 10, 30, 16), frontier_mask(grid))
    assert graphs[0]._near is kept
    graphs[1]._near = None                                     # the second graph computes the transform again
    added = [sg.resample_near(grid, field, seeds, frontier_mask(grid)) for sg in graphs]
    assert graphs[0]._near is kept and added[0] == added[1] and len(added[0]) > 0
    np.testing.assert_array_equal(graphs[0].poses, graphs[1].poses)
    assert graphs[0].rng.random() == graphs[1].rng.random()
    graphs[0].resample_near(grid, field, seeds[1:], frontier_mask(grid))
    assert graphs[0]._near is not kept                          # other targets: computed, and kept in its place
