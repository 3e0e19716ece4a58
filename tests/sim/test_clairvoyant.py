"""scoutworker.sim.clairvoyant: the reference tour of a scout that knows the map."""

from __future__ import annotations

import numpy as np

from scoutworker.sim.clairvoyant import clairvoyant, corridor_cells
from scoutworker.sim.collision import CellGrid
from scoutworker.sim.oracle import certify_route
from scoutworker.sim.scenario import FootprintSpec

WORKER = FootprintSpec("rectangle", length_m=3.0, width_m=2.0)
SCOUT = FootprintSpec("disk", radius_m=0.3)


def _corridor_world(res=0.25) -> CellGrid:
    """A 30 x 10 m hall with a wall across it at x = 15 m, open over its top 4 m."""
    obst = np.zeros((int(10 / res), int(30 / res)), dtype=bool)
    obst[[0, -1], :] = obst[:, [0, -1]] = True
    obst[: int(6 / res), int(14.5 / res):int(15.5 / res)] = True
    return CellGrid(obst, res)


def test_the_reference_route_is_certified_and_its_tour_sees_the_corridor():
    grid = _corridor_world()
    points = np.array([[4.0, 3.0], [26.0, 3.0]])
    ref = clairvoyant(grid, WORKER, SCOUT, (4.0, 3.0), points, 5.0)
    assert ref.route_xy is not None
    assert certify_route(grid, WORKER, ref.route_xy) is None
    assert ref.route_xy[:, 1].max() > 6.0                      # round the wall, over its open top
    assert ref.tour_m is not None and 10.0 < ref.tour_m < 60.0
    assert len(ref.viewpoints_xy) >= 2
    cells = corridor_cells(grid, WORKER, ref.route_xy)
    assert not grid.obstacles.reshape(-1)[cells].any()


def test_no_reference_without_a_worker_route():
    grid = _corridor_world()
    closed = CellGrid(grid.obstacles.copy(), grid.resolution_m)
    closed.obstacles[:, int(14.5 / 0.25):int(15.5 / 0.25)] = True
    ref = clairvoyant(closed, WORKER, SCOUT, (4.0, 3.0), np.array([[4.0, 3.0], [26.0, 3.0]]), 5.0)
    assert ref.route_xy is None and ref.tour_m is None
