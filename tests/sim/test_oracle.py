"""sim.oracle: the ground-truth verdicts of the real-map suite, on small hand-built worlds."""

from __future__ import annotations

import numpy as np

from sim.collision import CellGrid
from sim.oracle import (DIRECTIONS, certify_route, disk_regions, drive_lattice, pooled_obstacles,
                        route_verdict)
from sim.scenario import FootprintSpec

WORKER = FootprintSpec("rectangle", length_m=3.0, width_m=2.0)
SCOUT = FootprintSpec("disk", radius_m=0.3)


def _two_rooms(gap_m: float, detour: bool, res=0.2) -> CellGrid:
    """Two 10 x 10 m rooms side by side, a wall between them with a door of ``gap_m`` in its middle and, with
    ``detour``, a 4 m wide corridor round the top joining the rooms."""
    rows, cols = int(16 / res), int(21 / res)
    obst = np.zeros((rows, cols), dtype=bool)
    obst[[0, -1], :] = obst[:, [0, -1]] = True
    wall = int(10.5 / res)
    obst[:, wall - 2:wall + 3] = True                    # the dividing wall, 1 m thick
    door = (int((5 - gap_m / 2) / res), int((5 + gap_m / 2) / res))
    obst[door[0]:door[1], wall - 2:wall + 3] = False
    obst[int(10 / res):int(11 / res), :] = True          # the rooms' top wall; above it the corridor band
    if detour:
        obst[int(10 / res):int(11 / res), int(4 / res):int(7 / res)] = False
        obst[int(10 / res):int(11 / res), int(14 / res):int(17 / res)] = False
        obst[int(11 / res):, wall - 2:wall + 3] = False
    return CellGrid(obst, res)


def test_pooling_keeps_every_obstacle_and_the_edge():
    obst = np.zeros((5, 5), dtype=bool)
    obst[4, 0] = True
    pooled = pooled_obstacles(CellGrid(obst, 1.0), 2)
    assert pooled.shape == (3, 3)
    assert pooled[2, 0] and pooled[2, 2] and pooled[0, 2]     # the obstacle and the padded edge
    assert not pooled[0, 0]


def test_directions_are_sixteen_headings_in_order():
    angles = np.arctan2(DIRECTIONS[:, 1], DIRECTIONS[:, 0]) % (2 * np.pi)
    assert len(angles) == 16 and np.all(np.diff(angles) > 0)


def test_narrow_door_without_detour_is_infeasible_for_the_worker_and_open_to_the_scout():
    grid = _two_rooms(gap_m=1.0, detour=False)
    start, goal = (5.0, 5.0), (16.0, 5.0)
    worker = drive_lattice(grid, WORKER, factor=1)
    regions = disk_regions(grid, 1.0)
    assert route_verdict(worker, regions, [start, goal]) == "infeasible"
    scout = drive_lattice(grid, SCOUT, factor=1)
    assert scout.labels_at(*start) & scout.labels_at(*goal)
    assert certify_route(grid, SCOUT, [start, goal]) is None            # the scout drives straight through
    assert certify_route(grid, WORKER, [start, goal]) is not None


def test_detour_makes_it_feasible_and_a_wide_door_makes_it_straight():
    detour = _two_rooms(gap_m=1.0, detour=True)
    start, goal = (5.0, 5.0), (16.0, 5.0)
    worker = drive_lattice(detour, WORKER, factor=1)
    assert route_verdict(worker, disk_regions(detour, 1.0), [start, goal]) == "feasible"
    assert certify_route(detour, WORKER, [start, goal]) is not None     # the straight route is still blocked
    # the detour itself, driven as a polyline, is certified
    assert certify_route(detour, WORKER, [start, (5.5, 13.5), (15.5, 13.5), goal]) is None
    wide = _two_rooms(gap_m=4.0, detour=False)
    assert route_verdict(drive_lattice(wide, WORKER, factor=1), disk_regions(wide, 1.0), [start, goal]) == "feasible"
    assert certify_route(wide, WORKER, [start, goal]) is None


def test_a_gap_between_width_and_turning_room_is_ambiguous_or_right():
    """A door 2.1 m wide: the worker (2 m wide) passes it only straight; the oracle may not call it infeasible."""
    grid = _two_rooms(gap_m=2.2, detour=False)
    verdict = route_verdict(drive_lattice(grid, WORKER, factor=1), disk_regions(grid, 1.0), [(5.0, 5.0), (16.0, 5.0)])
    assert verdict in ("feasible", "ambiguous")
