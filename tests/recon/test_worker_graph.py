"""Tests of scoutworker.recon.worker_graph: G_W from hand-placed G_S poses and edges, goal vertices, components,
repair."""

from __future__ import annotations

import numpy as np
import pytest

from scoutworker.recon.footprint import Disk, FootprintMasks, Rectangle
from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec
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
)
from scoutworker.recon.worker_graph import _KEY, WorkerGraphBuilder, goal_vertex

RES = 0.2
SPEC = GridSpec(45, 60, RES)                       # 12 x 9 m
SCOUT = FootprintMasks(Disk(0.3), RES)
WORKER = FootprintMasks(Rectangle(1.6, 1.0), RES)  # circumscribed radius 0.94 m

# G_S: 0 and 1 either side of the wide door, 2 and 3 either side of the narrow door (too close to the wall for the
# worker to turn in place), 4 in the right room
IDS = np.array([0, 1, 2, 3, 4])
POSES = np.array([[4.0, 5.9, 0.0], [8.0, 5.9, 0.0], [5.0, 1.5, 0.0], [7.0, 1.5, 0.0], [10.0, 3.5, 0.0]])
EDGES = np.array([[0, 1], [1, 4], [2, 3], [0, 2], [3, 4]])
GOALS = np.array([[2.0, 5.9], [10.0, 1.5]])        # g0 = worker start (left room), g1 (right room)


def two_rooms(wide_door: bool = True) -> np.ndarray:
    """Two rooms split by a wall x in [5.8, 6.2) (cols 29-30), joined by a narrow door y in [1.0, 2.0) (rows 5-9,
    scout only) and, when open, a wide door y in [4.6, 7.2) (rows 23-35)."""
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)
    grid[:, 29:31] = OCCUPIED
    grid[5:10, 29:31] = FREE
    if wide_door:
        grid[23:36, 29:31] = FREE
    return grid


def _build(grid, ids=IDS, poses=POSES, edges=EDGES, goals=GOALS, **kw):
    builder = WorkerGraphBuilder(SPEC, WORKER, goals, attach_radius_m=kw.pop("attach_radius_m", 3.0),
                                 bridge_radius_m=kw.pop("bridge_radius_m", 6.0), **kw)
    field = ClearanceField(grid, SPEC, clearance_cap_m(WORKER))
    return builder, builder.build(grid, field, ids, poses, edges)


def _edges(wg) -> set[tuple[int, int]]:
    return {(min(u, v), max(u, v)) for u, v in wg.graph.edges}


def test_goal_vertex_ids_are_negative():
    assert [goal_vertex(i) for i in range(3)] == [-1, -2, -3]


def test_doors_are_scout_only_and_worker_wide():
    grid = two_rooms()
    narrow = (POSES[[2], :2], POSES[[3], :2])
    wide = (POSES[[0], :2], POSES[[1], :2])
    assert classify_segments(grid, SPEC, SCOUT, *narrow)[0] == T_FREE
    assert classify_segments(grid, SPEC, WORKER, *narrow)[0] == T_OBSTRUCTED
    assert classify_segments(grid, SPEC, WORKER, *wide)[0] == T_FREE


def test_worker_graph_with_both_doors():
    _, wg = _build(two_rooms())
    # 2 and 3 cannot turn in place next to the wall: not worker vertices, so the narrow-door edge is gone
    assert sorted(wg.graph.nodes) == [-2, -1, 0, 1, 4]
    assert _edges(wg) == {(-1, 0), (0, 1), (1, 4), (-2, 4)}
    assert wg.positions[-1] == (2.0, 5.9) and wg.positions[0] == (4.0, 5.9)
    np.testing.assert_array_equal(wg.goal_ok, [True, True])
    assert wg.graph.edges[0, 1]["weight"] == pytest.approx(4.0)
    np.testing.assert_array_equal(wg.edge_path(0, 1), [[4.0, 5.9], [8.0, 5.9]])
    assert wg.all_goals_connected()
    assert [sorted(c) for c in wg.goal_components()] == [[-2, -1, 0, 1, 4]]
    assert (wg.bridges, wg.bridge_attempts) == (0, 0)


def test_worker_graph_components_with_the_wide_door_closed():
    _, wg = _build(two_rooms(wide_door=False))
    assert _edges(wg) == {(-1, 0), (1, 4), (-2, 4)}
    assert not wg.all_goals_connected()
    assert [sorted(c) for c in wg.goal_components()] == [[-1, 0], [-2, 1, 4]]
    labels = wg.goal_labels()
    # labels: smallest vertex id of the component shifted by the number of goals (2)
    np.testing.assert_array_equal(labels, [-1 + 2, -2 + 2])
    assert wg.label_of(0) == wg.label_of(-1) == 1 and wg.label_of(4) == wg.label_of(1) == 0
    # repair tried the nearest pair across the wall, and the worker planner found no way round
    assert (wg.bridges, wg.bridge_attempts) == (0, 1)


def test_goal_that_is_not_a_worker_vertex():
    grid = two_rooms()
    goals = np.array([[2.0, 5.9], [7.0, 1.5]])          # 0.8 m from the wall: the worker cannot turn there
    _, wg = _build(grid, goals=goals)
    np.testing.assert_array_equal(wg.goal_ok, [True, False])
    assert -2 not in wg.graph
    np.testing.assert_array_equal(wg.goal_labels()[1], -1)
    assert not wg.all_goals_connected()
    assert [sorted(c) for c in wg.goal_components()] == [[-1, 0, 1, 4]]


def test_goal_in_unknown_space_is_not_a_worker_vertex():
    grid = two_rooms()
    grid[5:10, 48:53] = UNKNOWN                          # around g1 = (10.0, 1.5): cell (7, 50)
    _, wg = _build(grid)
    np.testing.assert_array_equal(wg.goal_ok, [True, False])


def test_goals_close_together_are_joined_directly():
    goals = np.array([[2.0, 5.9], [2.0, 3.4]])           # 2.5 m apart, nearer than the attach radius
    _, wg = _build(two_rooms(), goals=goals)
    assert (-2, -1) in _edges(wg)
    np.testing.assert_array_equal(wg.edge_path(-1, -2), [[2.0, 5.9], [2.0, 3.4]])


def test_attachment_needs_a_free_sweep():
    # g1 is 3.0 m from node 3 (not a worker vertex) and 2.0 m from node 4: attached to 4 only
    _, wg = _build(two_rooms())
    assert set(wg.graph.neighbors(-2)) == {4}
    # node 4 moved up to (10, 5) behind a wall y in [3.0, 3.2), x in [8.8, 12): the attachment is refused
    grid = two_rooms()
    grid[15:16, 44:60] = OCCUPIED
    poses = POSES.copy()
    poses[4] = (10.0, 5.0, 0.0)
    _, wg = _build(grid, poses=poses, attach_radius_m=4.0, max_bridges_per_build=0)
    assert -2 in wg.graph and set(wg.graph.neighbors(-2)) == set()
    assert not wg.all_goals_connected()
    # connectivity repair finds the way round the wall's end
    _, wg = _build(grid, poses=poses, attach_radius_m=4.0)
    assert set(wg.graph.neighbors(-2)) == {4} and wg.graph.edges[-2, 4]["bridge"]
    assert wg.bridges == 1 and wg.all_goals_connected()


# the bridge test: nodes offset below the wide door, so the straight line between them crosses the wall
BRIDGE_POSES = np.array([[4.0, 3.2, 0.0], [8.0, 3.2, 0.0], [10.0, 3.5, 0.0]])
BRIDGE_GOALS = np.array([[2.0, 3.2], [10.0, 1.5]])


def _bridge(grid, **kw):
    return _build(grid, ids=np.array([0, 1, 4]), poses=BRIDGE_POSES, edges=np.array([[0, 1], [1, 4]]),
                  goals=BRIDGE_GOALS, **kw)


def test_bridging_across_a_gap_with_no_scout_edge():
    grid = two_rooms()
    _, wg = _bridge(grid)
    assert (wg.bridges, wg.bridge_attempts) == (1, 1)
    assert wg.all_goals_connected()
    edge = wg.graph.edges[0, 1]
    assert edge["bridge"] is True
    path = edge["path"]
    np.testing.assert_array_equal(path[0], [4.0, 3.2])    # stored from the lower id to the higher
    np.testing.assert_array_equal(path[-1], [8.0, 3.2])
    assert path.shape[0] >= 3                             # a detour through the wide door, not the straight line
    assert edge["weight"] == pytest.approx(np.hypot(*np.diff(path, axis=0).T).sum())
    # every waypoint between the ends lies in the door's rows, where the worker can pass the wall
    inner = path[1:-1]
    crosses = (inner[:, 0] > 5.0) & (inner[:, 0] < 7.0)
    assert ((inner[crosses, 1] > 4.6) & (inner[crosses, 1] < 7.2)).all()
    segs, turns = path_sweep_state(grid, SPEC, WORKER, path)
    assert (segs == T_FREE).all() and (turns == T_FREE).all()


def test_no_bridge_without_a_worker_way_through():
    _, wg = _bridge(two_rooms(wide_door=False))
    assert (wg.bridges, wg.bridge_attempts) == (0, 1)
    assert not wg.all_goals_connected()
    assert [sorted(c) for c in wg.goal_components()] == [[-1, 0], [-2, 1, 4]]


def test_no_bridge_beyond_the_bridge_radius_or_budget():
    _, wg = _bridge(two_rooms(), bridge_radius_m=3.9)     # the components are 4.0 m apart
    assert (wg.bridges, wg.bridge_attempts) == (0, 0)
    _, wg = _bridge(two_rooms(), max_bridges_per_build=0)
    assert (wg.bridges, wg.bridge_attempts) == (0, 0)
    assert not wg.all_goals_connected()


def test_worker_planner_directly():
    grid = two_rooms()
    builder, _ = _bridge(grid)
    field = ClearanceField(grid, SPEC, clearance_cap_m(WORKER))
    path = builder.plan(grid, field, np.array([4.0, 3.2]), np.array([8.0, 3.2]))
    np.testing.assert_array_equal(path[[0, -1]], [[4.0, 3.2], [8.0, 3.2]])
    assert builder.plan(grid, field, np.array([4.0, 3.2]), np.array([5.4, 3.2])) is None    # the end cannot turn
    closed = two_rooms(wide_door=False)
    builder.forget_free(*np.nonzero((closed == OCCUPIED) & (grid == FREE)))   # the builder serves one map
    field = ClearanceField(closed, SPEC, clearance_cap_m(WORKER))
    assert builder.plan(closed, field, np.array([4.0, 3.2]), np.array([8.0, 3.2])) is None


def _held_classes_match_the_map(builder, grid, field) -> int:
    """Every definite lattice class the builder keeps equals a fresh check on ``grid``; returns how many."""
    from scoutworker.recon.worker_graph import _MOVES, _SECTOR, _SECTOR45, _TURN

    held = builder._lattice
    row, rr, cc = np.nonzero((held != 255) & (held != T_UNKNOWN))
    k = np.array(builder.lattice_classes())[row]
    x, y = SPEC.center_of(rr, cc)
    yaw = np.array([np.arctan2(dy, dx) for dx, dy in _MOVES])
    turn, heading, sector = k == _TURN, k < _TURN, k > _TURN
    want = np.empty(k.size, dtype=np.uint8)
    want[turn] = classify_rotations(grid, SPEC, WORKER, x[turn], y[turn], field)
    want[heading] = classify_poses(grid, SPEC, WORKER, x[heading], y[heading], yaw[k[heading]], field)
    for i in np.flatnonzero(sector):                      # the arc between two headings, bin by bin (5 deg bins)
        first, span = (k[i] - _SECTOR, 1) if k[i] < _SECTOR45 else (2 * (k[i] - _SECTOR45), 2)
        arc = (yaw[(first + span) % len(_MOVES)] - yaw[first]) % (2 * np.pi)
        steps = int(np.ceil(72 * arc / (2 * np.pi))) + 1
        arcs = yaw[first] + np.linspace(0, arc, steps)
        want[i] = classify_poses(grid, SPEC, WORKER, np.full(steps, x[i]), np.full(steps, y[i]), arcs, field).max()
    np.testing.assert_array_equal(held[row, rr, cc], want)
    return k.size


def test_planner_lattice_classes_are_kept_between_plans_and_forgotten_where_free_cells_turn_occupied():
    grid = two_rooms()
    grid[30:40, 40:50] = UNKNOWN                          # part of the right room is not yet observed
    builder, _ = _bridge(grid)
    field = ClearanceField(grid, SPEC, clearance_cap_m(WORKER))
    a, b = np.array([4.0, 3.2]), np.array([8.0, 3.2])
    first = builder.plan(grid, field, a, b)
    assert first is not None and _held_classes_match_the_map(builder, grid, field) > 100
    np.testing.assert_array_equal(builder.plan(grid, field, a, b), first)        # the kept classes give the same
    closed = two_rooms(wide_door=False)                  # the wide door turns out to be a wall, and the unknown
    closed[33, 44] = OCCUPIED                             # part is observed: unknown poses are always checked again
    builder.forget_free(*np.nonzero((closed == OCCUPIED) & (grid == FREE)))
    field = ClearanceField(closed, SPEC, clearance_cap_m(WORKER))
    assert builder.plan(closed, field, a, b) is None
    fresh, _ = _bridge(closed)
    assert fresh.plan(closed, field, a, b) is None
    assert _held_classes_match_the_map(builder, closed, field) > 100


def test_the_validator_tells_the_builder_of_free_cells_turned_occupied():
    from scoutworker.recon.validator import WorkerValidator

    v = WorkerValidator(SPEC, Rectangle(1.6, 1.0), (2.0, 5.9), [(10.0, 1.5)], attach_radius_m=3.0,
                        bridge_radius_m=6.0)
    v.apply_patch(0, 0, two_rooms())
    v.builder._lattice = np.zeros((len(v.builder.lattice_classes()), *SPEC.shape), dtype=np.uint8)   # all free
    cells = v.grid[20:23, 10:13].copy()
    cells[1, 1] = OCCUPIED                                # cell (21, 11) was free
    v.apply_patch(20, 10, cells)
    held = v.builder._lattice
    reach = max(WORKER.reach_cells, WORKER.rotation.reach_cells)
    assert (held[:, 21 - reach:22 + reach, 11 - reach:12 + reach] == 255).all()
    assert (held[:, :, 12 + reach:] == 0).all() and (held[:, 22 + reach:, :] == 0).all()


def test_free_vertices_and_edges_are_checked_again_near_a_free_cell_turned_occupied():
    """G_W keeps the edges it found free; when the wide door's free cells turn out occupied, the edge through it
    must go at the next build, and edges far from the door stay cached."""
    grid = two_rooms()
    builder, wg = _build(grid, max_bridges_per_build=0)
    assert (0, 1) in _edges(wg) and (1, 4) in _edges(wg)
    closed = two_rooms(wide_door=False)
    field = ClearanceField(closed, SPEC, clearance_cap_m(WORKER))
    stale = builder.build(closed, field, IDS, POSES, EDGES)
    assert (0, 1) in _edges(stale)                      # cached as free: the builder was not told
    builder.forget_free(*np.nonzero((closed == OCCUPIED) & (grid == FREE)))
    builder._drop_dirty(IDS[::-1], POSES[::-1])          # what the next build does first (ids in any order)
    assert {0, 1}.isdisjoint(builder._free_vertices.tolist()) and 4 in builder._free_vertices  # near / far
    wg = builder.build(closed, field, IDS, POSES, EDGES)
    assert (0, 1) not in _edges(wg) and (1, 4) in _edges(wg)
    assert 1 * _KEY + 4 in builder._free_edges and 0 * _KEY + 1 not in builder._free_edges   # 1-4 stayed cached


def test_worker_plans_with_the_clearance_shortcuts_equal_plans_without():
    """The clearance field only skips exact checks (sure free, sure obstructed, surely not free): plans on maps
    with unknown blobs and debris are the same with and without it, found or not."""
    a, b = np.array([4.0, 3.2]), np.array([8.0, 3.2])
    found = 0
    for seed in range(8):
        rng = np.random.default_rng(seed)
        grid = two_rooms()
        for _ in range(5):                                # blobs away from the two ends
            r, c = rng.integers(0, SPEC.rows - 4), rng.choice([rng.integers(0, 14), rng.integers(46, SPEC.cols - 4)])
            grid[r:r + rng.integers(2, 5), c:c + rng.integers(2, 5)] = rng.choice([UNKNOWN, OCCUPIED])
        field = ClearanceField(grid, SPEC, clearance_cap_m(WORKER))
        fast, _ = _bridge(grid)                           # its lattice classes were kept while it built G_W
        exact = WorkerGraphBuilder(SPEC, WORKER, GOALS, attach_radius_m=3.0, bridge_radius_m=6.0)
        got, want = fast.plan(grid, field, a, b), exact.plan(grid, None, a, b)
        assert (got is None) == (want is None)
        if got is not None:
            np.testing.assert_array_equal(got, want)
            found += 1
    assert found >= 2                                    # paths were found: the comparison is not vacuous


def test_a_bridge_along_a_corridor_off_the_lattice_headings_is_the_straight_sweep():
    """A corridor 0.8 m wide at 100 degrees, between two rooms: the worker (1.2 x 0.4 m) fits along it but cannot
    turn in it, and no lattice heading (multiples of 45 degrees) keeps it inside for 5 m. The bridge is the
    straight segment, certified by the swept check."""
    spec = GridSpec(60, 40, 0.1)                                   # 4 x 6 m
    masks = FootprintMasks(Rectangle(1.2, 0.4), 0.1)
    a, b = np.array([2.4, 1.0]), np.array([1.6, 5.0])              # 4.08 m apart, heading ~101 deg
    yy, xx = np.mgrid[0:60, 0:40]
    x, y = (xx + 0.5) * 0.1, (yy + 0.5) * 0.1
    d = b - a
    t = np.clip(((x - a[0]) * d[0] + (y - a[1]) * d[1]) / (d @ d), 0, 1)
    off = np.hypot(x - (a[0] + t * d[0]), y - (a[1] + t * d[1]))
    grid = np.where(off <= 0.4, FREE, OCCUPIED).astype(np.int8)
    grid[(np.hypot(x - a[0], y - a[1]) <= 0.9) | (np.hypot(x - b[0], y - b[1]) <= 0.9)] = FREE   # turning rooms
    clearance = ClearanceField(grid, spec, clearance_cap_m(masks))
    assert (classify_rotations(grid, spec, masks, np.array([a[0], b[0]]), np.array([a[1], b[1]]), clearance)
            == T_FREE).all()
    builder = WorkerGraphBuilder(spec, masks, np.array([a, b]), attach_radius_m=1.0, bridge_radius_m=6.0)
    path = builder.plan(grid, clearance, a, b)
    np.testing.assert_allclose(path, [a, b])
    segs, _ = path_sweep_state(grid, spec, masks, path, clearance)
    assert (segs == T_FREE).all()


def _l_corridor(width_m: float):
    """Two turning rooms joined by an L-shaped corridor ``width_m`` wide with its corner at (4.6, 1.4) m."""
    spec = GridSpec(60, 60, 0.1)                                   # 6 x 6 m
    yy, xx = np.mgrid[0:60, 0:60]
    x, y = (xx + 0.5) * 0.1, (yy + 0.5) * 0.1
    rooms = (np.hypot(x - 1.4, y - 1.4) <= 1.3) | (np.hypot(x - 4.6, y - 4.6) <= 1.3)
    arms = ((np.abs(y - 1.4) <= width_m / 2) & (x <= 4.6 + width_m / 2)) | \
           ((np.abs(x - 4.6) <= width_m / 2) & (y >= 1.4 - width_m / 2))
    return spec, np.where(rooms | arms, FREE, OCCUPIED).astype(np.int8), ~rooms


def test_a_bridge_turns_a_corner_where_the_worker_cannot_turn_in_place():
    """An L corridor 1.4 m wide for a 1.6 x 0.6 m worker: no corridor cell holds its turning disk (1.7 m across),
    but at the corner the footprint swept through 45 degrees is free, twice. The bridge turns there and is
    certified by the swept check of every segment and turn; a corridor too narrow for those arcs has none."""
    masks = FootprintMasks(Rectangle(1.6, 0.6), 0.1)
    a, b = np.array([1.4, 1.4]), np.array([4.6, 4.6])
    spec, grid, corridor = _l_corridor(1.4)
    clearance = ClearanceField(grid, spec, clearance_cap_m(masks))
    rows, cols = np.nonzero(corridor & (grid == FREE))
    x, y = spec.center_of(rows, cols)
    assert not (classify_rotations(grid, spec, masks, x, y, clearance) == T_FREE).any()
    builder = WorkerGraphBuilder(spec, masks, np.array([a, b]), attach_radius_m=1.0, bridge_radius_m=12.0)
    path = builder.plan(grid, clearance, a, b)
    assert path is not None
    np.testing.assert_allclose(path[[0, -1]], [a, b])
    segs, turns = path_sweep_state(grid, spec, masks, path, clearance)
    assert (segs == T_FREE).all() and (turns == T_FREE).all() and turns.size >= 1
    spec, narrow, _ = _l_corridor(1.0)
    clearance = ClearanceField(narrow, spec, clearance_cap_m(masks))
    assert WorkerGraphBuilder(spec, masks, np.array([a, b]), attach_radius_m=1.0,
                              bridge_radius_m=12.0).plan(narrow, clearance, a, b) is None


def test_a_bridge_found_is_kept_until_a_cell_near_it_turns_occupied():
    """The components do not depend on which bridges one build's budget reaches: a later build with no bridge
    budget left still has the bridge, until a free cell on its way turns occupied."""
    grid = two_rooms()
    builder, first = _bridge(grid)
    assert first.bridges == 1 and first.all_goals_connected()
    builder.max_bridges_per_build = 0
    field = ClearanceField(grid, SPEC, clearance_cap_m(WORKER))
    ids, edges = np.array([0, 1, 4]), np.array([[0, 1], [1, 4]])
    again = builder.build(grid, field, ids, BRIDGE_POSES, edges)
    assert again.bridges == 0 and again.all_goals_connected()
    np.testing.assert_array_equal(again.edge_path(0, 1), first.edge_path(0, 1))
    # the wide door closes: the kept bridge through it is dropped
    rows, cols = np.meshgrid(np.arange(23, 36), np.arange(29, 31), indexing="ij")
    closed = grid.copy()
    closed[rows, cols] = OCCUPIED
    builder.forget_free(rows.ravel(), cols.ravel())
    field = ClearanceField(closed, SPEC, clearance_cap_m(WORKER))
    assert not builder.build(closed, field, ids, BRIDGE_POSES, edges).all_goals_connected()


def _corner(width_cells: int) -> np.ndarray:
    """Two rooms joined by an L-shaped corridor ``width_cells`` wide: east from the lower-left room, then north
    into the upper-right one."""
    grid = np.full(SPEC.shape, OCCUPIED, dtype=np.int8)
    grid[2:15, 2:15] = FREE
    grid[5:5 + width_cells, 14:45] = FREE
    grid[5:40, 45 - width_cells:45] = FREE
    grid[28:41, 36:50] = FREE
    return grid


@pytest.mark.parametrize("width_cells, eight, sixteen", [(9, False, False), (10, False, True), (11, True, True)])
def test_the_planner_turns_a_corridor_corner_at_the_oracles_headings(width_cells, eight, sixteen):
    """A 1.6 x 1.0 m worker cannot turn in place in a 2.0 m corridor, and its 45 deg turns do not fit the corner;
    the 16 headings of the oracle's lattice (26.6 deg steps) take it round. The path is certified either way."""
    grid = _corner(width_cells)
    field = ClearanceField(grid, SPEC, clearance_cap_m(WORKER))
    a, b = np.array([1.7, 1.7]), np.array([8.6, 6.9])
    found = {}
    for fine in (False, True):
        builder = WorkerGraphBuilder(SPEC, WORKER, np.array([a, b]), 3.0, 20.0, fine_headings=fine)
        path = builder.plan(grid, field, a, b)
        found[fine] = path is not None
        if path is not None:
            segs, turns = path_sweep_state(grid, SPEC, WORKER, path, field)
            assert (segs == T_FREE).all() and (turns == T_FREE).all()
            np.testing.assert_array_equal(path[0], a)
            np.testing.assert_array_equal(path[-1], b)
    assert (found[False], found[True]) == (eight, sixteen)


def test_the_final_check_turns_the_corner_the_mission_lattice_could_not():
    """With the 8-direction lattice the corner of a 2.0 m corridor stays unbridged (and the bridge is cached as
    failed); refined, the builder keeps what it classified, tries the failed bridge again with the 16 headings and
    joins the goals with a certified path. Refining twice changes nothing."""
    grid = _corner(10)
    field = ClearanceField(grid, SPEC, clearance_cap_m(WORKER))
    goals = np.array([[1.7, 1.7], [8.6, 6.9]])
    none = np.zeros(0, dtype=np.int64)
    builder = WorkerGraphBuilder(SPEC, WORKER, goals, 3.0, 20.0)
    first = builder.build(grid, field, none, np.zeros((0, 3)), np.zeros((0, 2), dtype=np.int64))
    assert not first.all_goals_connected() and first.bridge_attempts == 1
    assert list(builder._edge_cache.values()) == ["failed"]
    held = {k: builder._lattice[i].copy() for i, k in enumerate(builder.lattice_classes())}
    assert builder.refine() and builder.fine_headings and not builder.refine()   # nothing failed since
    assert builder._lattice.shape[0] == len(builder.lattice_classes()) > len(held)
    for k, row in held.items():
        np.testing.assert_array_equal(builder._lattice[k], row)
    again = builder.build(grid, field, none, np.zeros((0, 3)), np.zeros((0, 2), dtype=np.int64))
    assert again.all_goals_connected() and again.bridges == 1
    path = again.edge_path(goal_vertex(0), goal_vertex(1))
    segs, turns = path_sweep_state(grid, SPEC, WORKER, path, field)
    assert (segs == T_FREE).all() and (turns == T_FREE).all()


def test_the_validators_final_check_joins_what_the_mission_lattice_left_apart():
    from scoutworker.recon.validator import WorkerValidator

    none, no_poses, no_edges = np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 2), dtype=np.int64)
    for fine in (False, True):
        v = WorkerValidator(SPEC, Rectangle(1.6, 1.0), [1.7, 1.7], [[8.6, 6.9]], attach_radius_m=3.0,
                            bridge_radius_m=20.0, fine_headings=fine)
        v.apply_patch(0, 0, _corner(10))
        assert v.evaluate(none, no_poses, no_edges).all_goals_connected() == fine
        final = v.final_check(none, no_poses, no_edges)
        if fine:
            assert final is None                                    # nothing failed, nothing left to refine
        else:
            assert final.all_goals_connected() and v.route(final).status == "validated"


def test_the_final_check_retries_a_bridge_that_failed_on_an_earlier_map():
    """With the 16 headings on throughout, a bridge that failed while the corridor was still unknown is tried
    again on the final map."""
    from scoutworker.recon.validator import WorkerValidator

    none, no_poses, no_edges = np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 2), dtype=np.int64)
    v = WorkerValidator(SPEC, Rectangle(1.6, 1.0), [1.7, 1.7], [[8.6, 6.9]], attach_radius_m=3.0,
                        bridge_radius_m=20.0, fine_headings=True)
    early = _corner(10)
    early[15:20, 35:45] = UNKNOWN                                   # a stretch of the corridor not yet seen
    v.apply_patch(0, 0, early)
    assert not v.evaluate(none, no_poses, no_edges).all_goals_connected()
    v.apply_patch(0, 0, _corner(10))                                # seen: free (unknown -> free keeps the cache)
    assert not v.evaluate(none, no_poses, no_edges).all_goals_connected()   # the failed bridge is not retried
    final = v.final_check(none, no_poses, no_edges)
    assert final is not None and final.all_goals_connected()


def _corridor_site(door_m: float | None = None) -> np.ndarray:
    """Two 6 x 6 m rooms joined by a 2.4 m wide, 14 m long corridor seen whole (walls observed, the rest of the
    world unknown); ``door_m``: a door that narrow in the corridor's middle. 0.1 m cells, 30 x 8 m."""
    spec = GridSpec(80, 300, 0.1)
    grid = np.full(spec.shape, UNKNOWN, dtype=np.int8)
    grid[5:75, 0:65] = OCCUPIED
    grid[10:70, 5:60] = FREE                                    # room A: x 0.5..6, y 1..7
    grid[5:75, 235:300] = OCCUPIED
    grid[10:70, 240:295] = FREE                                 # room B: x 24..29.5
    grid[27:53, 55:245] = OCCUPIED
    grid[28:52, 55:245] = FREE                                  # the corridor: y 2.8..5.2, x 5.5..24.5
    if door_m is not None:
        half = int(round(door_m / 0.2))
        grid[28:52, 148:152] = OCCUPIED
        grid[40 - half:40 + half, 148:152] = FREE
    return grid


def _corridor_validator(grid: np.ndarray, **kw):
    from scoutworker.recon.validator import WorkerValidator

    spec = GridSpec(*grid.shape, 0.1)
    # the worker start and the goal in opposite corners of the rooms: the straight segment between them is walled
    v = WorkerValidator(spec, Rectangle(1.5, 0.95), (2.0, 2.2), [(28.0, 5.8)], attach_radius_m=3.0,
                        bridge_radius_m=10.0, **kw)
    v.apply_patch(0, 0, grid)
    return v


# the scout's viewpoints: the middle of each room, and along the corridor close to its wall (where the scout's
# frontier-side samples fall), where the worker cannot turn in place
CORRIDOR_IDS = np.arange(8)
CORRIDOR_POSES = np.array([[3.0, 4.0, 0], [27.0, 4.0, 0], [7.0, 3.2, 0], [10.0, 4.8, 0], [13.0, 3.2, 0],
                           [16.0, 4.8, 0], [19.0, 3.2, 0], [22.0, 4.8, 0]], dtype=float)
CORRIDOR_EDGES = np.array([[0, 2], [2, 3], [3, 4], [4, 5], [5, 6], [6, 7], [1, 7]])


def test_turning_spots_join_a_corridor_whose_viewpoints_the_worker_cannot_turn_at():
    """A corridor seen whole holds no frontier, so no new viewpoint: where the ones it has lie too near a wall for
    the worker to turn, G_W has no vertex there, and the rooms' vertices lie 19 m apart, beyond the bridging reach.
    The worker's own turning spots (the corridor's medial axis) join them in the final check, or in every build
    with ``turning_spots``; the route is certified by the exact check and runs along the corridor."""
    grid = _corridor_site()
    plain = _corridor_validator(grid)
    wg = plain.evaluate(CORRIDOR_IDS, CORRIDOR_POSES, CORRIDOR_EDGES)
    assert set(np.flatnonzero([u in wg.positions for u in range(8)])) == {0, 1}   # the premise
    assert not plain.connected(wg)
    wg = plain.final_check(CORRIDOR_IDS, CORRIDOR_POSES, CORRIDOR_EDGES)
    assert plain.connected(wg)
    route = plain.route(wg)
    assert route.status == "validated"
    pts = np.asarray(route.route)
    inside = (pts[:, 0] < 6.0) | (pts[:, 0] > 24.0) | ((pts[:, 1] > 2.8) & (pts[:, 1] < 5.2))
    assert inside.all()
    spots = [u for u in wg.positions if u >= plain.SPOT_IDS]
    assert spots and all(abs(wg.positions[u][1] - 4.0) < 0.3 for u in spots if 7.0 < wg.positions[u][0] < 23.0)
    always = _corridor_validator(grid, turning_spots=True)
    assert always.connected(always.evaluate(CORRIDOR_IDS, CORRIDOR_POSES, CORRIDOR_EDGES))
    few = _corridor_validator(grid)
    few.MAX_SPOTS = 12                                          # squares grow until the spots are this few
    ids, _, _ = few.turning_spots(CORRIDOR_IDS, CORRIDOR_POSES, CORRIDOR_EDGES)
    assert 0 < (ids >= few.SPOT_IDS).sum() <= 12


def test_turning_spots_do_not_pass_a_door_the_worker_does_not_fit():
    """The same corridor with a 0.8 m door in it (the worker is 0.95 m wide): spots on both sides, no route."""
    v = _corridor_validator(_corridor_site(door_m=0.8), turning_spots=True)
    wg = v.evaluate(CORRIDOR_IDS, CORRIDOR_POSES, CORRIDOR_EDGES)
    assert not v.connected(wg)
    v.final_check(CORRIDOR_IDS, CORRIDOR_POSES, CORRIDOR_EDGES)
    assert not v.connected()
    spots = [u for u in v.last.positions if u >= v.SPOT_IDS]
    assert any(v.last.positions[u][0] < 14.5 for u in spots) and any(v.last.positions[u][0] > 15.5 for u in spots)


def test_the_validators_thorough_build_switches_once_and_stays():
    """WorkerValidator.thorough: the first call turns on the final check's build (16 headings, the worker's own
    turning spots) and builds while bridges come; later calls are plain builds of that kind."""
    from scoutworker.recon.validator import WorkerValidator

    v = WorkerValidator(SPEC, Rectangle(1.6, 1.0), (2.0, 5.9), [(10.0, 1.5)], attach_radius_m=3.0,
                        bridge_radius_m=6.0)
    v.apply_patch(0, 0, two_rooms())
    assert not v.builder.fine_headings and not v.spots
    builds: list = []
    evaluate = v.evaluate
    v.evaluate = lambda *a: builds.append(1) or evaluate(*a)
    first = v.thorough(IDS, POSES, EDGES)
    assert v.builder.fine_headings and v.spots and len(builds) >= 1
    spots = [n for n in first.graph.nodes if n >= v.SPOT_IDS]
    assert spots                                          # the worker's own turning spots are vertices now
    builds.clear()
    again = v.thorough(IDS, POSES, EDGES)
    assert len(builds) == 1 and sorted(n for n in again.graph.nodes if n >= v.SPOT_IDS) == sorted(spots)
