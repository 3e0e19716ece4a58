"""scoutworker.sim.world.SimpleSim: the scout's lidar on the ground truth, its motion, and the motions it refuses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoutworker.sim.errors import MotionError
from scoutworker.sim.scenario import FootprintSpec, scenario_from_dict
from scoutworker.sim.world import SimpleSim


@pytest.fixture
def room(write_map, tmp_path):
    """A 10 x 6 m room at 0.1 m (walls one cell thick on the map edge), a wall at x = 6 m from y = 0 to 4 m, and
    its scenario: a scout disk of 0.3 m at (2, 3) facing +x, a 180 degree 4 m lidar of 181 beams."""
    pixels = np.full((60, 100), 254, dtype=np.uint8)           # image rows: top (y = 6 m) first
    pixels[[0, -1], :] = 0
    pixels[:, [0, -1]] = 0
    pixels[20:, 60] = 0                                        # y from 0 to 4 m, x in [6.0, 6.1)
    yaml_path = write_map(pixels, name="room", resolution=0.1, origin=[0.0, 0.0, 0.0])

    def scenario(fov_deg=180.0, start=(2.0, 3.0, 0.0)):
        doc = {"name": "room", "world": {"map": str(yaml_path)}, "map_resolution": 0.1,
               "scout": {"start": list(start), "footprint": {"type": "disk", "radius": 0.3},
                         "sensor": {"range": 4.0, "fov_deg": fov_deg, "beams": 181}},
               "worker": {"start": list(start), "footprint": {"type": "rectangle", "length": 1.0, "width": 0.6}},
               "goals": [[8.0, 3.0]]}
        return scenario_from_dict(doc, tmp_path, "room.yaml")
    return scenario


def test_the_lidar_measures_the_walls_and_reports_inf_beyond_its_range(room):
    sim = SimpleSim(room())
    angles, ranges = sim.scan()
    assert angles.shape == ranges.shape == (181,)
    assert angles.min() == pytest.approx(-math.pi / 2) and angles.max() == pytest.approx(math.pi / 2)
    ahead = np.argmin(np.abs(angles))                          # +x: the wall at x = 6 m, at the range from here
    left = np.argmin(np.abs(angles - math.pi / 2))             # +y: the top wall's cell starts at y = 5.9 m
    right = np.argmin(np.abs(angles + math.pi / 2))            # -y: the bottom wall's cell ends at y = 0.1 m
    assert ranges[left] == pytest.approx(2.9, abs=0.06)
    assert ranges[right] == pytest.approx(2.9, abs=0.06)
    open_beam = np.argmin(np.abs(angles - math.radians(30)))  # over the wall: x = 6 m only at 4.6 m, the top at 5.8 m
    assert np.isinf(ranges[open_beam])
    closer = SimpleSim(room(start=(3.0, 3.0, 0.0))).scan()[1]
    assert closer[ahead] == pytest.approx(3.0, abs=0.06)              # the wall's cell starts at x = 6 m
    diagonal = np.argmin(np.abs(angles - math.radians(60)))    # far over the wall's top end: nothing within 4 m?
    assert np.isfinite(ranges[diagonal])                       # the top wall at 2.9 / sin 60 = 3.35 m


def test_the_look_around_covers_the_full_circle(room):
    sim = SimpleSim(room())
    angles, ranges = sim.scan_around()
    assert angles.size == 2 * 181                              # two half turns
    behind = np.argmin(np.abs(((angles - math.pi) + math.pi) % (2 * math.pi) - math.pi))
    assert ranges[behind] == pytest.approx(1.9, abs=0.06)      # the left wall's cell ends at x = 0.1 m
    full = SimpleSim(room(fov_deg=360.0))
    assert full.scan_around()[0].size == 181                  # a full-circle lidar needs no turn


def test_a_free_motion_moves_the_scout_and_counts_its_distance(room):
    sim = SimpleSim(room())
    step = sim.move(np.array([[2.0, 5.0, math.pi / 2], [4.0, 5.0, 0.0]]))
    assert step == pytest.approx(4.0) and sim.distance_m == pytest.approx(4.0)
    assert sim.pose == (4.0, 5.0, 0.0)
    assert sim.path_xy == [(2.0, 3.0), (2.0, 5.0), (4.0, 5.0)]
    assert sim.move(np.empty((0, 3))) == 0.0 and sim.pose == (4.0, 5.0, 0.0)


def test_a_motion_through_a_wall_is_refused_and_the_scout_stays(room):
    sim = SimpleSim(room())
    with pytest.raises(MotionError, match="segment 0 from .* collides with the world"):
        sim.move(np.array([[8.0, 3.0, 0.0]]))                  # straight through the wall at x = 6 m
    assert sim.pose == (2.0, 3.0, 0.0) and sim.distance_m == 0.0 and sim.path_xy == [(2.0, 3.0)]
    # round the wall's top end (it stops at y = 4 m; the disk passes 0.3 m above it at y = 4.6 m)
    assert sim.move(np.array([[2.0, 4.7, math.pi / 2], [8.0, 4.7, 0.0], [8.0, 3.0, -math.pi / 2]])) > 0
    assert sim.pose[:2] == (8.0, 3.0)


def test_a_turn_that_sweeps_a_wall_is_refused(room):
    """A rectangle body beside a wall can drive along it but not turn across it."""
    body = FootprintSpec("rectangle", length_m=1.6, width_m=0.4)
    sim = SimpleSim(room(start=(5.5, 2.0, math.pi / 2)), footprint=body)   # its side 0.3 m from the wall
    sim.move(np.array([[5.5, 3.0, math.pi / 2]]))                           # along the wall: free
    with pytest.raises(MotionError, match="turning in place at"):
        sim.move(np.array([[5.5, 3.0, 0.0]]))                              # its nose would swing into it
    assert sim.pose == (5.5, 3.0, math.pi / 2)


def test_a_rotated_map_origin_is_refused(write_map, tmp_path):
    pixels = np.full((20, 20), 254, dtype=np.uint8)
    yaml_path = write_map(pixels, name="rotated", resolution=0.1, origin=[0.0, 0.0, 0.5])
    doc = {"name": "rotated", "world": {"map": str(yaml_path)},           # points inside the rotated square
           "scout": {"start": [0.6, 1.0, 0.0], "footprint": {"type": "disk", "radius": 0.1},
                     "sensor": {"range": 2.0, "fov_deg": 360, "beams": 90}},
           "worker": {"start": [0.6, 1.0, 0.0], "footprint": {"type": "rectangle", "length": 0.2, "width": 0.1}},
           "goals": [[0.8, 1.0]]}
    with pytest.raises(MotionError, match="rotated map origin"):
        SimpleSim(scenario_from_dict(doc, tmp_path, "rotated.yaml"))


def test_a_drive_moves_the_scout_along_its_path_step_by_step_and_ends_as_a_move_does(room):
    """The streaming bridge's motion: on the way the pose lies on the segment driven with its yaw along it and
    the distance is the length driven; at the end pose, distance and driven path are those of one move."""
    path = np.array([[2.0, 5.0, math.pi / 2], [4.0, 5.0, 0.0]])
    sim, whole = SimpleSim(room()), SimpleSim(room())
    whole.move(path)
    drive = sim.drive(path)
    poses, dist = [], []
    while not drive.advance(0.3):
        poses.append(sim.pose)
        dist.append(sim.distance_m)
    assert len(poses) == 13                                     # 0.3, 0.6, ..., 3.9 m of the 4 m
    assert poses[0] == pytest.approx((2.0, 3.3, math.pi / 2))
    assert poses[6] == pytest.approx((2.1, 5.0, 0.0))           # 2.1 m: 0.1 m along the second segment
    assert dist == pytest.approx(np.arange(1, 14) * 0.3)
    assert (sim.pose, sim.distance_m, sim.path_xy) == (whole.pose, whole.distance_m, whole.path_xy)
    assert drive.done and drive.advance(1.0) and sim.distance_m == whole.distance_m
    assert sim.drive(np.empty((0, 3))).done and sim.pose == whole.pose


def test_a_drive_through_a_wall_is_refused_before_the_scout_moves(room):
    sim = SimpleSim(room())
    with pytest.raises(MotionError, match="collides with the world"):
        sim.drive(np.array([[8.0, 3.0, 0.0]]))
    assert sim.pose == (2.0, 3.0, 0.0) and sim.distance_m == 0.0
