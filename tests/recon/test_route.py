"""Tests of scoutworker.recon.route: ordered-goal route extraction on G_W, certification, and unresolved goal pairs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoutworker.recon.footprint import FootprintMasks, Rectangle
from scoutworker.recon.grid import FREE, OCCUPIED, GridSpec
from scoutworker.recon.route import RouteResult, certify, extract_route
from scoutworker.recon.traversability import T_FREE, ClearanceField, classify_rotations, clearance_cap_m
from scoutworker.recon.validator import WorkerValidator
from scoutworker.recon.worker_graph import WorkerGraphBuilder

RES = 0.2
SPEC = GridSpec(45, 60, RES)                              # 12 x 9 m
FOOTPRINT = Rectangle(1.6, 1.0)
WORKER = FootprintMasks(FOOTPRINT, RES)
POINT_STEP_M = 0.02                                       # footprint points and poses of the independent sweep
TURN_STEP_RAD = math.radians(1.0)


def two_rooms(wide_door: bool = True) -> np.ndarray:
    """Two rooms split by a wall x in [5.8, 6.2) with a narrow door y in [1.0, 2.0) (scout only) and, when open,
    a wide door y in [4.6, 7.2)."""
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)
    grid[:, 29:31] = OCCUPIED
    grid[5:10, 29:31] = FREE
    if wide_door:
        grid[23:36, 29:31] = FREE
    return grid


# G_S nodes: 0, 1 either side of the wide door, 2, 3 either side of the narrow door, 4 and 5 in the right room
IDS = np.array([0, 1, 2, 3, 4, 5])
POSES = np.array([[4.0, 5.9, 0.0], [8.0, 5.9, 0.0], [5.0, 1.5, 0.0], [7.0, 1.5, 0.0], [10.0, 3.5, 0.0],
                  [10.0, 7.5, 0.0]])
EDGES = np.array([[0, 1], [1, 4], [2, 3], [0, 2], [3, 4], [1, 5]])


def _route(grid, goals, ids=IDS, poses=POSES, edges=EDGES) -> tuple[RouteResult, ClearanceField]:
    field = ClearanceField(grid, SPEC, clearance_cap_m(WORKER))
    builder = WorkerGraphBuilder(SPEC, WORKER, np.asarray(goals, dtype=float), attach_radius_m=3.0,
                                 bridge_radius_m=6.0)
    wg = builder.build(grid, field, ids, poses, edges)
    return extract_route(wg, grid, SPEC, WORKER, field), field


def _footprint_points() -> np.ndarray:
    """The worker rectangle as points (P, 2) in its own frame, every 2 cm, boundary included."""
    a, b = 0.5 * FOOTPRINT.length_m, 0.5 * FOOTPRINT.width_m
    u = np.linspace(-a, a, int(math.ceil(2 * a / POINT_STEP_M)) + 1)
    v = np.linspace(-b, b, int(math.ceil(2 * b / POINT_STEP_M)) + 1)
    return np.stack([m.ravel() for m in np.meshgrid(u, v)], axis=1)


def _poses_ok(grid, x, y, yaw) -> bool:
    pts = _footprint_points()
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    wx = x[:, None] + pts[None, :, 0] * c - pts[None, :, 1] * s
    wy = y[:, None] + pts[None, :, 0] * s + pts[None, :, 1] * c
    row, col = np.floor(wy / RES).astype(np.int64), np.floor(wx / RES).astype(np.int64)
    inside = (row >= 0) & (row < SPEC.rows) & (col >= 0) & (col < SPEC.cols)
    if not inside.all():
        return False
    return bool((grid[row, col] == FREE).all())


def independent_sweep_ok(grid, route) -> bool:
    """Dense sampling of the worker rectangle along the route: heading along each segment, poses every 2 cm, and
    turning in place at interior vertices through the shorter arc, every degree. Shares no code with recon."""
    route = np.asarray(route, dtype=float)
    headings = []
    for p, q in zip(route[:-1], route[1:]):
        d = q - p
        n = max(2, int(math.ceil(math.hypot(*d) / POINT_STEP_M)) + 1)
        t = np.linspace(0.0, 1.0, n)
        yaw = math.atan2(d[1], d[0])
        headings.append(yaw)
        if not _poses_ok(grid, p[0] + t * d[0], p[1] + t * d[1], np.full(n, yaw)):
            return False
    for k, (a, b) in enumerate(zip(headings[:-1], headings[1:])):
        turn = (b - a + math.pi) % (2 * math.pi) - math.pi
        n = max(2, int(math.ceil(abs(turn) / TURN_STEP_RAD)) + 1)
        yaw = a + turn * np.linspace(0.0, 1.0, n)
        v = route[k + 1]
        if not _poses_ok(grid, np.full(n, v[0]), np.full(n, v[1]), yaw):
            return False
    return True


def test_independent_sweep_catches_a_blocked_route():
    """The checker itself can fail: a route straight through the wall, and a turn that swings into it."""
    grid = two_rooms()
    assert not independent_sweep_ok(grid, [[4.0, 3.2], [8.0, 3.2]])
    assert independent_sweep_ok(grid, [[3.0, 3.2], [3.0, 1.2]])
    assert independent_sweep_ok(grid, [[3.0, 3.2], [4.88, 3.2]])
    assert independent_sweep_ok(grid, [[4.88, 3.2], [4.88, 1.2]])
    assert not independent_sweep_ok(grid, [[3.0, 3.2], [4.88, 3.2], [4.88, 1.2]])  # the turn reaches x = 5.823


def test_route_through_the_wide_door_is_validated_and_certified():
    grid = two_rooms()
    goals = [[2.0, 5.9], [10.0, 1.5]]
    result, field = _route(grid, goals)
    assert result.status == "validated" and result.unresolved == []
    np.testing.assert_array_equal(result.route, [[2.0, 5.9], [4.0, 5.9], [8.0, 5.9], [10.0, 3.5], [10.0, 1.5]])
    assert result.goal_indices_on_route == [0, 4]
    assert result.route_length_m == pytest.approx(2.0 + 4.0 + math.hypot(2.0, 2.4) + 2.0)
    assert certify(grid, SPEC, WORKER, result.route, field)
    assert certify(grid, SPEC, WORKER, result.route)
    assert independent_sweep_ok(grid, result.route)


def test_route_through_several_goals_in_order():
    grid = two_rooms()
    goals = [[2.0, 5.9], [10.0, 1.5], [10.0, 7.5], [2.5, 2.5]]
    result, field = _route(grid, goals)
    assert result.status == "validated"
    route = result.route
    # every goal on the route, in order, at the reported indices
    np.testing.assert_array_equal(route[result.goal_indices_on_route], goals)
    assert result.goal_indices_on_route == sorted(result.goal_indices_on_route)
    assert result.route_length_m == pytest.approx(np.hypot(*np.diff(route, axis=0).T).sum())
    assert certify(grid, SPEC, WORKER, route, field)
    assert independent_sweep_ok(grid, route)


def test_bridged_route_is_certified_through_its_waypoints():
    grid = two_rooms()
    poses = np.array([[4.0, 3.2, 0.0], [8.0, 3.2, 0.0]])
    result, field = _route(grid, [[2.0, 3.2], [10.0, 1.5]], ids=np.array([0, 1]), poses=poses,
                           edges=np.empty((0, 2), dtype=np.int64))
    assert result.status == "validated"
    assert result.route.shape[0] >= 5                     # g0, 0, the detour through the door, 1, g1
    assert (result.route[:, 1] > 4.6).any()               # it does go up through the wide door
    assert certify(grid, SPEC, WORKER, result.route, field)
    assert independent_sweep_ok(grid, result.route)


def test_route_unresolved_when_the_wide_door_is_closed():
    grid = two_rooms(wide_door=False)
    result, _ = _route(grid, [[2.0, 5.9], [10.0, 1.5]])
    assert result == RouteResult("unresolved", None, 0.0, [], [(0, 1)])


def test_route_unresolved_pairs_are_exact():
    grid = two_rooms(wide_door=False)
    # g0 -> g1 in the left room is fine, g1 -> g2 needs the closed door, g2 -> g3 in the right room is fine
    result, _ = _route(grid, [[2.0, 5.9], [2.5, 2.5], [10.0, 1.5], [10.0, 7.5]])
    assert result.status == "unresolved" and result.route is None
    assert result.unresolved == [(1, 2)]
    assert result.goal_indices_on_route == [] and result.route_length_m == 0.0


def test_route_unresolved_when_a_goal_is_not_a_worker_vertex():
    grid = two_rooms()
    result, _ = _route(grid, [[2.0, 5.9], [10.0, 1.5], [7.0, 1.5]])    # the last goal is 0.8 m from the wall
    assert result.unresolved == [(1, 2)]


def test_certify_rejects_a_route_through_the_wall_and_a_blocked_turn():
    grid = two_rooms()
    assert not certify(grid, SPEC, WORKER, np.array([[4.0, 3.2], [8.0, 3.2]]))
    assert certify(grid, SPEC, WORKER, np.array([[3.0, 3.2], [3.0, 1.2]]))
    # both segments alone are free (the nose stops at x = 5.68), but turning right in place at (4.88, 3.2)
    # swings a corner out to x = 4.88 + hypot(0.8, 0.5) = 5.823, into the wall at x = 5.8
    assert certify(grid, SPEC, WORKER, np.array([[3.0, 3.2], [4.88, 3.2]]))
    assert certify(grid, SPEC, WORKER, np.array([[4.88, 3.2], [4.88, 1.2]]))
    assert not certify(grid, SPEC, WORKER, np.array([[3.0, 3.2], [4.88, 3.2], [4.88, 1.2]]))
    assert certify(grid, SPEC, WORKER, np.array([[3.0, 3.2], [3.0, 1.2], [4.88, 1.2]]))   # turn far from walls


# The turning disk's masks hold the heading masks only to within a cell at the grown corners: with the worker at
# (4.01, 4.01) (cell (20, 20), subcell bin (0, 0)), cell (17, 25) is in the masks of headings 10 and 190 deg and not
# in the disk's. So G_W takes a turn in place there as free, while the turn from heading 0 to 90 deg is not.
CORNER_AT = (4.01, 4.01)
CORNER_CELL = (17, 25)


def _corner_grid() -> np.ndarray:
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)
    grid[CORNER_CELL] = OCCUPIED
    return grid


def test_the_corner_cell_is_outside_the_turning_disk_and_inside_the_turn():
    grid = _corner_grid()
    x, y = CORNER_AT
    assert classify_rotations(grid, SPEC, WORKER, np.array([x]), np.array([y]))[0] == T_FREE
    assert certify(grid, SPEC, WORKER, np.array([[2.0, y], [x, y]]))
    assert certify(grid, SPEC, WORKER, np.array([[x, y], [x, 7.0]]))
    assert not certify(grid, SPEC, WORKER, np.array([[2.0, y], [x, y], [x, 7.0]]))


def _validator(goals) -> WorkerValidator:
    # attachments and bridges too short to join anything but the hand-placed edges
    return WorkerValidator(SPEC, FOOTPRINT, goals[0], goals[1:], attach_radius_m=0.5, bridge_radius_m=0.1)


def test_a_goal_whose_turn_fails_is_not_a_worker_vertex_to_the_planner():
    grid = _corner_grid()
    x, y = CORNER_AT
    v = _validator([[2.0, y], [x, y], [x, 7.0]])
    v.apply_patch(0, 0, grid)
    wg = v.evaluate(np.array([0, 1, 2]), np.array([[2.0, y, 0.0], [x, y, 0.0], [x, 7.0, 0.0]]),
                    np.array([[0, 1], [1, 2]]))
    # both legs certify alone; where they meet, the turn does not: the mission must not end "validated" on it
    assert not v.connected(wg)
    assert wg.goal_labels()[1] == -1 and wg.goal_labels()[0] >= 0 and wg.goal_labels()[2] >= 0
    result = v.route(wg)
    assert result.status == "unresolved" and result.route is None
    assert result.blocked_turns == [1] and result.unresolved == [(0, 1), (1, 2)]


def test_a_leg_whose_turn_at_a_vertex_fails_goes_the_other_way():
    grid = _corner_grid()
    x, y = CORNER_AT
    grid[27, 15] = OCCUPIED                       # on the straight line from the start to the goal
    v = _validator([[2.0, y], [x, 7.0]])
    v.apply_patch(0, 0, grid)
    # 0 -> 1 -> 2 turns at the corner (5.0 m); 0 -> 3 -> 2 turns in the open (5.1 m)
    poses = np.array([[2.0, y, 0.0], [x, y, 0.0], [x, 7.0, 0.0], [1.9, 7.0, 0.0]])
    wg = v.evaluate(np.array([0, 1, 2, 3]), poses, np.array([[0, 1], [1, 2], [0, 3], [3, 2]]))
    assert v.connected(wg)
    result = v.route(wg)
    assert result.status == "validated"
    np.testing.assert_allclose(result.route, [[2.0, y], [1.9, 7.0], [x, 7.0]])
    assert certify(grid, SPEC, WORKER, result.route)
    assert independent_sweep_ok(grid, result.route)


def test_a_goal_whose_turn_fails_is_left_another_way_when_there_is_one():
    grid = _corner_grid()
    x, y = CORNER_AT
    v = _validator([[2.0, y], [x, y], [x, 7.0]])
    v.apply_patch(0, 0, grid)
    # leaving the goal north turns through 10 deg into the corner cell; leaving it south (to node 3) and coming
    # back up turns the other way round, and the half turn at node 3 is in the open
    poses = np.array([[2.0, y, 0.0], [x, y, 0.0], [x, 7.0, 0.0], [x, 1.51, 0.0]])
    wg = v.evaluate(np.array([0, 1, 2, 3]), poses, np.array([[0, 1], [1, 2], [1, 3], [3, 2]]))
    assert v.connected(wg) and wg.goal_labels()[1] >= 0
    result = v.route(wg)
    np.testing.assert_allclose(result.route, [[2.0, y], [x, y], [x, 1.51], [x, 7.0]])
    assert result.goal_indices_on_route == [0, 1, 3]
    assert independent_sweep_ok(grid, result.route)
