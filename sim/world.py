"""SimpleSim: the ground-truth world, the scout's lidar and its motion, refusing motions that collide."""

from __future__ import annotations

import math

import numpy as np

from scoutworker.recon.footprint import footprint_from_spec
from scoutworker.recon.grid import GridSpec
from scoutworker.recon.mapping import beam_angles, scan_ranges

from .collision import CellGrid, path_collision
from .errors import MotionError
from .scenario import FootprintSpec, Scenario, SensorSpec


def footprint_of(spec: FootprintSpec):
    """The core footprint of a scenario footprint block."""
    return footprint_from_spec(spec.kind, radius_m=spec.radius_m, length_m=spec.length_m, width_m=spec.width_m)


class SimpleSim:
    """A 2-D occupancy-grid world with one scout.

    Ground truth: every map cell that is not free (occupied, unknown, scale values) is an obstacle, and so is
    everything beyond the map edge. The scout follows piecewise-straight paths with its heading along each
    segment and turns in place at waypoints (also from its yaw to the first heading, and to the last pose's yaw
    at the end); a path whose swept footprint overlaps an obstacle cell raises :class:`MotionError` and the
    scout stays where it was. The check is exact geometry (:mod:`scoutworker.sim.collision`), independent of the
    planner's conservative masks, at whatever resolution the world has. Travel distance accumulates in ``distance_m``.
    """

    def __init__(self, scenario: Scenario, start_index: int = 0, footprint: FootprintSpec | None = None):
        world = scenario.world
        if world.origin_yaw_rad != 0.0:
            raise MotionError(f"{world.source}: a rotated map origin (yaw {world.origin_yaw_rad}) is not supported")
        self.spec = GridSpec(world.shape[0], world.shape[1], world.resolution_m, tuple(world.origin_xy_m))
        self.obstacles = world.obstacles
        self.sensor: SensorSpec = scenario.sensor
        self.footprint = scenario.scout_footprint if footprint is None else footprint   # the explorer's body
        self.cells = CellGrid(self.obstacles, world.resolution_m, tuple(world.origin_xy_m))
        self.pose = tuple(float(v) for v in scenario.scout_start(start_index))
        self.distance_m = 0.0
        self.path_xy = [self.pose[:2]]

    def scan(self) -> tuple[np.ndarray, np.ndarray]:
        """(beam angles [rad] in the map frame, ranges [m], inf where nothing is within range) at the pose."""
        angles = beam_angles(self.pose[2], self.sensor.fov_rad, self.sensor.beams)
        return angles, scan_ranges(self.obstacles, self.spec, self.pose, angles, self.sensor.range_m)

    def scan_around(self) -> tuple[np.ndarray, np.ndarray]:
        """A look-around at the start: scans at headings yaw + k fov until the full circle is covered, merged.

        A scout whose sensor sees less than a full circle turns in place once at its (safe) start, so that the
        cells around its own footprint are known and it can plan its first motion. With a 360 degree sensor this
        is the plain scan.
        """
        fov = self.sensor.fov_rad
        if fov >= 2 * math.pi - 1e-9:
            return self.scan()
        turns = int(math.ceil(2 * math.pi / fov - 1e-9))
        parts = [beam_angles(self.pose[2] + k * fov, fov, self.sensor.beams) for k in range(turns)]
        angles = np.concatenate(parts)
        return angles, scan_ranges(self.obstacles, self.spec, self.pose, angles, self.sensor.range_m)

    def check_path(self, path: np.ndarray) -> None:
        """Raise MotionError unless the swept footprint along ``path`` (n, 3) is free on the ground truth."""
        path = np.asarray(path, dtype=float).reshape(-1, 3)
        hit = path_collision(self.cells, self.footprint, self.pose, path)
        if hit is None:
            return
        pts = np.vstack([np.asarray(self.pose[:2]), path[:, :2]])
        k = hit.index
        if hit.what == "segment":
            raise MotionError(f"segment {k} from {pts[k].round(3).tolist()} to {pts[k + 1].round(3).tolist()} "
                              "collides with the world")
        raise MotionError(f"turning in place at {pts[k].round(3).tolist()} collides with the world")

    def drive(self, path: np.ndarray) -> "Drive":
        """Start driving ``path`` (n, 3) a little at a time (:class:`Drive`); raises MotionError, the scout
        staying put, when any of it collides."""
        return Drive(self, path)

    def move(self, path: np.ndarray) -> float:
        """Drive ``path`` (n, 3) from the current pose; returns the distance driven [m]."""
        path = np.asarray(path, dtype=float).reshape(-1, 3)
        if path.shape[0] == 0:
            return 0.0
        self.check_path(path)
        pts = np.vstack([np.asarray(self.pose[:2]), path[:, :2]])
        step = float(np.hypot(*np.diff(pts, axis=0).T).sum())
        self.distance_m += step
        self.path_xy.extend(map(tuple, path[:, :2]))
        self.pose = (float(path[-1, 0]), float(path[-1, 1]), float(path[-1, 2]))
        return step


class Drive:
    """The scout on its way along a checked path, moved by :meth:`advance` a distance at a time (a streaming
    robot's motion between scans).

    The path is checked whole on the ground truth first, as :meth:`SimpleSim.move` does. On the way the pose lies
    on the segment driven, its yaw along it; turns in place take no time. At the end the pose is the path's last,
    and distance and ``path_xy`` are those :meth:`SimpleSim.move` gives.
    """

    def __init__(self, sim: SimpleSim, path: np.ndarray):
        path = np.asarray(path, dtype=float).reshape(-1, 3)
        if path.shape[0]:
            sim.check_path(path)
        self.sim, self.path = sim, path
        self._pts = np.vstack([np.asarray(sim.pose[:2]), path[:, :2]])
        self._seg = np.diff(self._pts, axis=0)
        lengths = np.hypot(*self._seg.T) if path.shape[0] else np.zeros(0)
        self._cum = np.r_[0.0, np.cumsum(lengths)]
        self._start_m = sim.distance_m
        self.total_m = float(self._cum[-1])
        self.s_m = 0.0
        self.done = path.shape[0] == 0

    def advance(self, step_m: float) -> bool:
        """Drive ``step_m`` further (to the end at most); True once the end is reached."""
        if self.done:
            return True
        self.s_m = min(self.s_m + max(0.0, float(step_m)), self.total_m)
        sim = self.sim
        if self.s_m >= self.total_m:
            self.done = True
            sim.distance_m = self._start_m + float(np.hypot(*self._seg.T).sum())
            sim.path_xy.extend(map(tuple, self.path[:, :2]))
            sim.pose = tuple(float(v) for v in self.path[-1])
            return True
        i = int(np.searchsorted(self._cum, self.s_m, side="right")) - 1
        length = self._cum[i + 1] - self._cum[i]
        x, y = self._pts[i] + self._seg[i] * ((self.s_m - self._cum[i]) / length)
        sim.distance_m = self._start_m + self.s_m
        sim.pose = (float(x), float(y), float(math.atan2(self._seg[i, 1], self._seg[i, 0])))
        return False
