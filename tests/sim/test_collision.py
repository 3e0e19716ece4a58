"""scoutworker.sim.collision: exact swept footprints, and the planner's free motions are free in the world."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoutworker.recon.footprint import FootprintMasks, footprint_from_spec
from scoutworker.recon.grid import FREE, GridSpec
from scoutworker.recon.mapping import beam_angles, integrate_scan, scan_ranges
from scoutworker.recon.traversability import T_FREE, classify_segments
from scoutworker.sim.collision import CellGrid, path_collision, pose_collides
from scoutworker.sim.scenario import FootprintSpec

DISK = FootprintSpec("disk", radius_m=0.3)
RECT = FootprintSpec("rectangle", length_m=1.2, width_m=0.6)


def _wall_grid(res=1.5, wall_col=44, cols=60, rows=20):
    obstacles = np.zeros((rows, cols), dtype=bool)
    obstacles[:, wall_col] = True
    return CellGrid(obstacles, res)


def test_disk_beside_a_coarse_wall_is_free_and_touching_it_collides():
    grid = _wall_grid()                              # the wall covers x in [66, 67.5)
    assert not pose_collides(grid, DISK, 65.25, 10.0, 0.0)           # 0.45 m of clearance
    assert not pose_collides(grid, DISK, 65.699, 10.0, 0.0)          # 1 mm short of the wall
    assert pose_collides(grid, DISK, 65.8, 10.0, 0.0)
    # the refused motion of a 1.5 m/cell maze with a 0.5 m mapper: it clears the wall by 0.45 m
    path = np.array([[65.25, 8.75, -1.1]])
    assert path_collision(grid, DISK, (64.75, 9.75, 0.0), path) is None


def test_map_edge_is_an_obstacle():
    grid = CellGrid(np.zeros((10, 10), dtype=bool), 1.0)
    assert not pose_collides(grid, DISK, 0.301, 5.0, 0.0)            # 1 mm from the edge
    assert pose_collides(grid, DISK, 0.29, 5.0, 0.0)


def test_rectangle_segment_and_turn():
    obstacles = np.zeros((40, 40), dtype=bool)
    obstacles[20, 20] = True                         # the square x, y in [2.0, 2.1)
    grid = CellGrid(obstacles, 0.1)
    # driving along y = 1.6 with a 0.6 m wide body: its side at y = 1.9 passes 0.1 m below the square
    assert path_collision(grid, RECT, (0.8, 1.6, 0.0), np.array([[3.2, 1.6, 0.0]])) is None
    hit = path_collision(grid, RECT, (0.8, 1.75, 0.0), np.array([[3.2, 1.75, 0.0]]))
    assert hit is not None and (hit.what, hit.index) == ("segment", 0)
    # turning in place at (2.05, 1.5): the 0.67 m half-diagonal sweeps over the square 0.5 m away,
    # while the pose at either end of a quarter turn is clear of it only at heading 0
    assert not pose_collides(grid, RECT, 2.05, 1.4, 0.0)
    hit = path_collision(grid, RECT, (2.05, 1.4, 0.0), np.array([[2.05, 1.4, math.pi / 2]]))
    assert hit is not None and hit.what == "turn"


def test_turn_pieces_cover_every_intermediate_heading():
    """Any obstacle hit by some intermediate heading of a turn is found by the turn check."""
    rng = np.random.default_rng(3)
    for _ in range(40):
        obstacles = rng.random((30, 30)) < 0.02
        grid = CellGrid(obstacles, 0.1)
        x, y = rng.uniform(1.0, 2.0, size=2)
        a, b = rng.uniform(-math.pi, math.pi, size=2)
        turn = (b - a + math.pi) % (2 * math.pi) - math.pi
        hit_between = any(pose_collides(grid, RECT, x, y, a + turn * t) for t in np.linspace(0, 1, 200))
        hit = path_collision(grid, RECT, (x, y, a), np.array([[x, y, b]]))
        if hit_between:
            assert hit is not None


def _random_world(rng, rows, cols, density):
    """Random rectangles of obstacles with a free border band cut off by the map-edge wall."""
    obstacles = np.zeros((rows, cols), dtype=bool)
    for _ in range(int(density * rows * cols / 6)):
        r, c = rng.integers(0, rows), rng.integers(0, cols)
        obstacles[r:r + rng.integers(1, 4), c:c + rng.integers(1, 4)] = True
    return obstacles


def _free_segments_that_collide(seed, ratio, fp, whole_cells) -> tuple[int, int]:
    """(segments the planner judges free, of which collide on the ground truth) for one random world."""
    rng = np.random.default_rng(seed)
    world_res = 0.2
    world = _random_world(rng, 60, 60, 0.08)
    wspec = GridSpec(60, 60, world_res)
    map_res = world_res * ratio
    n = int(math.ceil(60 * world_res / map_res))
    mspec = GridSpec(n, n, map_res)
    grid = np.full(mspec.shape, -1, dtype=np.int8)
    free_world = np.argwhere(~world)
    for r, c in free_world[rng.choice(len(free_world), size=12, replace=False)]:
        x, y = wspec.center_of(r, c)
        angles = beam_angles(0.0, 2 * math.pi, 360)
        ranges = scan_ranges(world, wspec, (float(x), float(y), 0.0), angles, 4.0)
        integrate_scan(grid, mspec, (float(x), float(y)), angles, ranges, 4.0, whole_cells=whole_cells)
    masks = FootprintMasks(footprint_from_spec(fp.kind, radius_m=fp.radius_m, length_m=fp.length_m,
                                               width_m=fp.width_m), map_res, heading_bins=72)
    free_cells = np.argwhere(grid == FREE)
    pick = free_cells[rng.choice(len(free_cells), size=min(300, len(free_cells)), replace=False)]
    starts = np.column_stack(mspec.center_of(pick[:, 0], pick[:, 1]))
    ends = starts + rng.uniform(-2.0, 2.0, size=starts.shape)
    states = classify_segments(grid, mspec, masks, starts, ends)
    truth = CellGrid(world, world_res)
    judged_free = np.flatnonzero(states == T_FREE)
    bad = 0
    for k in judged_free:
        heading = math.atan2(*(ends[k] - starts[k])[::-1])
        bad += path_collision(truth, fp, (*starts[k], heading), np.array([[*ends[k], heading]])) is not None
    return len(judged_free), bad


@pytest.mark.slow                                  # a property over random maps at six resolution pairings
@pytest.mark.parametrize("ratio", [0.5, 1.0, 2.0, 3.0, 1.5, 0.75])
@pytest.mark.parametrize("fp", [DISK, RECT], ids=["disk", "rectangle"])
def test_planner_free_segments_are_free_in_the_world(ratio, fp):
    """What the planner's grid judges scout-free is free on the ground truth, for a mapper grid coarser, equal
    to or finer than the world's (``ratio`` = mapper resolution / world resolution), disks and rectangles,
    with the mapper's rule for that pairing."""
    from scoutworker.services.mapper.node import whole_cells_mask, whole_cells_needed
    assert whole_cells_needed(0.2, 0.2 * ratio) == (ratio not in (0.5, 1.0))
    n = int(math.ceil(60 * 0.2 / (0.2 * ratio)))
    whole = whole_cells_mask(0.2, GridSpec(n, n, 0.2 * ratio))
    judged = bad = 0
    for seed in range(15):
        j, b = _free_segments_that_collide(seed, ratio, fp, whole)
        judged, bad = judged + j, bad + b
    assert judged > 150                      # the check is not vacuous
    assert bad == 0


def test_the_whole_cell_rule_applies_where_map_cells_straddle_world_cells():
    from scoutworker.services.mapper.node import whole_cells_mask
    assert whole_cells_mask(0.5, GridSpec(10, 10, 0.25)) is False          # two map cells per world cell
    # map cells of 0.2 m against world cells of 0.5 m: only [0.4, 0.6) holds a world edge (0.5); [0.8, 1.0) ends on one
    mask = whole_cells_mask(0.5, GridSpec(5, 5, 0.2))
    np.testing.assert_array_equal(mask[0], [False, False, True, False, False])
    np.testing.assert_array_equal(mask[:, 0], [False, False, True, False, False])
    assert mask[2].all() and not mask[1, 1]
    assert whole_cells_mask(0.05, GridSpec(4, 4, 0.1)).all()               # world finer than the map


def test_partly_seen_coarse_cells_are_the_reason():
    """Without the whole-cell rule a coarse map marks free cells that hide obstacles: the planner then judges
    colliding segments free (the seeds are ones where it does)."""
    bad = sum(_free_segments_that_collide(seed, 2.0, DISK, False)[1] for seed in (15, 29))
    assert bad > 0
    assert sum(_free_segments_that_collide(seed, 2.0, DISK, True)[1] for seed in (15, 29)) == 0


def test_a_speck_between_two_beams_is_not_marked_free_beyond_the_free_range():
    """A 5 cm obstacle 4.5 m out, crossed by no beam of a 1-degree lidar: without a free range the coarse cell
    holding it is marked free (the whole-cell rule sees no shadow); within the range where beams lie 5 cm apart
    (2.86 m) only, it stays unknown."""
    from scoutworker.services.mapper.node import free_range_m
    from scoutworker.sim.scenario import SensorSpec
    world_res, map_res = 0.05, 0.1
    world = np.zeros((200, 200), dtype=bool)
    world[100, 110] = True                                     # x in [5.5, 5.55), y in [5.0, 5.05)
    wspec, mspec = GridSpec(200, 200, world_res), GridSpec(100, 100, map_res)
    pose = (1.0, 4.98, 0.0)
    angles = beam_angles(0.0, math.pi, 181)
    ranges = scan_ranges(world, wspec, pose, angles, 5.0)
    cell = (50, 55)
    loose = np.full(mspec.shape, -1, dtype=np.int8)
    integrate_scan(loose, mspec, pose, angles, ranges, 5.0, whole_cells=True)
    assert loose[cell] == FREE                                 # the gap the free range closes
    reach = free_range_m(world_res, SensorSpec(5.0, math.pi, 181))
    assert reach == pytest.approx(0.05 / math.radians(1.0))
    tight = np.full(mspec.shape, -1, dtype=np.int8)
    integrate_scan(tight, mspec, pose, angles, ranges, 5.0, whole_cells=True, free_range_m=reach)
    assert tight[cell] == -1
    r, c = np.nonzero(tight == FREE)
    x, y = mspec.center_of(r, c)
    assert r.size > 0 and np.hypot(x - pose[0], y - pose[1]).max() <= reach + map_res
