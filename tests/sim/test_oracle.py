"""scoutworker.sim.oracle: the ground-truth verdicts of the real-map suite, on small hand-built worlds."""

from __future__ import annotations

import numpy as np

from scoutworker.sim.collision import CellGrid
from scoutworker.sim.oracle import (
    DIRECTIONS,
    certify_route,
    disk_regions,
    drive_lattice,
    pooled_obstacles,
    route_verdict,
)
from scoutworker.sim.scenario import FootprintSpec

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


def test_the_feasible_proof_drives_forwards_only():
    """A hairpin: a corridor east meets, in a small pocket, one leaving along (-2, -1) (26.6 degrees apart), each
    0.7 m wide, with a roomy room at either far end. The only way through backs out of the pocket; a worker that
    drives forwards and turns in place cannot, so the route is not proven feasible."""
    import math

    from scoutworker.sim.oracle import inscribed_radius_m
    h, rows, cols = 0.1, 140, 240
    yy, xx = (np.mgrid[0:rows, 0:cols] + 0.5) * h
    apex = np.array([200.5 * h, 100.5 * h])

    def near_segment(p, q):
        d = q - p
        t = np.clip(((xx - p[0]) * d[0] + (yy - p[1]) * d[1]) / (d @ d), 0, 1)
        return np.hypot(xx - p[0] - t * d[0], yy - p[1] - t * d[1])

    u2 = np.array([-2, -1]) / math.sqrt(5)
    free = (near_segment(apex + [1.2, 0], apex + [-10, 0]) <= 0.35) | \
        (near_segment(apex - 1.2 * u2, apex + 9.5 * u2) <= 0.35)
    ang, rr = np.arctan2(yy - apex[1], xx - apex[0]), np.hypot(xx - apex[0], yy - apex[1])
    a1, a2 = math.radians(-8), math.radians(26.57 + 8)

    def in_wedge(a):
        return ((a - a1) % (2 * math.pi)) <= (a2 - a1)

    free |= (rr <= 1.1) & (in_wedge(ang) | in_wedge(ang - math.pi))
    start, goal = apex + [-11, 0], apex + 10.5 * u2
    for p in (start, goal):
        free |= (np.abs(xx - p[0]) <= 1.6) & (np.abs(yy - p[1]) <= 1.3)
    grid = CellGrid(~free, h)
    worker = FootprintSpec("rectangle", length_m=2.0, width_m=0.4)
    verdict = route_verdict(drive_lattice(grid, worker), disk_regions(grid, inscribed_radius_m(worker)), [start, goal])
    assert verdict == "ambiguous"          # neither proof holds: the disk fits, a forward drive does not exist
