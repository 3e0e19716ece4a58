"""A stand-in ROS 2 robot: SimpleSim behind the topics a ROS 2 robot has on Zenoh (``zenoh-bridge-ros2dds``'s keys,
CDR payloads), for running the ``ros2`` bridge without a robot.

    python -m scoutworker.ros2_robot S.yaml [--connect EP] [--rate-hz 10] [--speed-m-s 1.0] ...

At ``--rate-hz`` of the wall clock it publishes ``/scan`` (``sensor_msgs/LaserScan`` in ``laser``, mounted
``--laser-offset`` off the base; ``+inf`` where nothing is within range, NaN for a fraction ``--nan-fraction`` of
the beams, as a real lidar's dropouts) and ``/tf`` (``odom -> base_link``), and every second ``/tf_static``
(``map -> odom``, ``base_link -> laser``; Zenoh keeps no latched message). It follows each ``nav_msgs/Path`` on
``/plan`` as a differential drive does: it turns in place to each segment's heading at ``--turn-rate``, drives it at
``--speed-m-s``, and turns to the last pose's yaw (a pose where it already stands is a turn in place to its
yaw). A path whose swept body collides with the world anywhere is not taken: the robot stays where it is (and logs
why). An empty path stops it.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
import time

import numpy as np

from scoutworker.protocol.ros2 import LASER_SCAN, PATH, TF_MESSAGE, Pose2D, RosCodec, compose, ros2dds_key
from scoutworker.recon.mapping import beam_angles, scan_ranges
from scoutworker.sim.errors import MotionError
from scoutworker.sim.scenario import load_scenario
from scoutworker.sim.world import SimpleSim

log = logging.getLogger("scoutworker.ros2_robot")


class Motion:
    """A path as timed primitives: (kind, target) with kind ``turn`` (target yaw) or ``drive`` (target x, y)."""

    def __init__(self, pose: tuple[float, float, float], path: np.ndarray):
        self.steps: list[tuple[str, tuple]] = []
        x, y = pose[0], pose[1]
        path = np.asarray(path, dtype=float).reshape(-1, 3)
        for i, (px, py, pyaw) in enumerate(path):
            if math.hypot(px - x, py - y) > 1e-9:     # as SimpleSim: heading along the segment
                self.steps += [("turn", (math.atan2(py - y, px - x),)), ("drive", (px, py))]
                x, y = px, py
                if i == len(path) - 1:
                    self.steps.append(("turn", (pyaw,)))     # and the last pose's yaw at the end
            else:
                self.steps.append(("turn", (pyaw,)))         # a pose where it stands: a turn in place

    def advance(self, pose, dt_s: float, speed: float, turn_rate: float):
        """The pose after ``dt_s`` more of the motion, and the distance driven; None when it is over."""
        x, y, yaw = pose
        driven = 0.0
        while self.steps and dt_s > 1e-12:
            kind, target = self.steps[0]
            if kind == "turn":
                d = math.remainder(target[0] - yaw, math.tau)
                step = math.copysign(min(abs(d), turn_rate * dt_s), d)
                yaw += step
                dt_s -= abs(step) / turn_rate
                if abs(d) - abs(step) <= 1e-9:
                    yaw = target[0]
                    self.steps.pop(0)
            else:
                gap = math.hypot(target[0] - x, target[1] - y)
                step = min(gap, speed * dt_s)
                if gap > 0:
                    x += (target[0] - x) * step / gap
                    y += (target[1] - y) * step / gap
                driven += step
                dt_s -= step / speed
                if gap - step <= 1e-9:
                    x, y = target
                    self.steps.pop(0)
        return (x, y, math.remainder(yaw, math.tau)), driven, not self.steps


class StandInRobot:
    """SimpleSim as a ROS 2 robot on a Zenoh session (module text)."""

    def __init__(self, session, scenario, *, start_index: int = 0, rate_hz: float = 10.0, speed_m_s: float = 1.0,
                 turn_rate_rad_s: float = math.pi / 2, laser_offset=(0.1, 0.0, 0.0), nan_fraction: float = 0.02,
                 namespace: str = "", seed: int = 0):
        self.session, self.namespace = session, namespace
        self.codec = RosCodec()
        self.sim = SimpleSim(scenario, start_index)
        self.period_s, self.speed, self.turn_rate = 1.0 / rate_hz, speed_m_s, turn_rate_rad_s
        self.offset = Pose2D(*map(float, laser_offset))
        self.nan_fraction = float(nan_fraction)
        self.rng = np.random.default_rng(seed)
        s = scenario.sensor
        rel = beam_angles(0.0, s.fov_rad, s.beams)
        self.rel_angles, self.range_m = rel, float(s.range_m)
        self.increment = float(rel[1] - rel[0]) if rel.size > 1 else 0.0
        self._motion: Motion | None = None
        self._lock = threading.Lock()
        self.refused = 0
        self.scans = 0
        self._sub = session.declare_subscriber(ros2dds_key("/plan", namespace), self._on_plan)

    def _on_plan(self, sample) -> None:
        try:
            msg = self.codec.decode(bytes(sample.payload), PATH)
            path = np.array([[p.pose.position.x, p.pose.position.y,
                              2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w)] for p in msg.poses])
        except Exception as exc:                                   # noqa: BLE001 - a bad plan is logged
            log.warning("dropping a plan: %s", exc)
            return
        with self._lock:
            if path.size == 0:
                self._motion = None
                return
            try:
                self.sim.check_path(path)
            except MotionError as exc:
                self.refused += 1
                log.warning("not taking the path: %s", exc)
                self._motion = None
                return
            self._motion = Motion(self.sim.pose, path)

    def put(self, topic: str, typename: str, msg) -> None:
        self.session.put(ros2dds_key(topic, self.namespace), self.codec.encode(msg, typename))

    def step(self, stamp_ns: int) -> None:
        """Move one period along the motion under way, then publish the base's transform and a scan."""
        with self._lock:
            if self._motion is not None:
                pose, driven, done = self._motion.advance(self.sim.pose, self.period_s, self.speed, self.turn_rate)
                self.sim.pose, self.sim.distance_m = pose, self.sim.distance_m + driven
                if done:
                    self._motion = None
            base = Pose2D(*self.sim.pose)
        c = self.codec
        self.put("/tf", TF_MESSAGE, c.msg(TF_MESSAGE, transforms=[c.transform(stamp_ns, "odom", "base_link",
                                                                             base.x, base.y, base.yaw)]))
        laser = compose(base, self.offset)
        ranges = scan_ranges(self.sim.obstacles, self.sim.spec, (laser.x, laser.y, laser.yaw),
                             laser.yaw + self.rel_angles, self.range_m).astype(np.float32)
        ranges[self.rng.random(ranges.size) < self.nan_fraction] = np.nan
        self.put("/scan", LASER_SCAN, c.msg(
            LASER_SCAN, header=c.header(stamp_ns, "laser"), angle_min=float(self.rel_angles[0]),
            angle_max=float(self.rel_angles[-1]), angle_increment=self.increment, time_increment=0.0,
            scan_time=self.period_s, range_min=0.05, range_max=self.range_m, ranges=ranges,
            intensities=np.zeros(0, dtype=np.float32)))
        self.scans += 1

    def publish_static(self, stamp_ns: int) -> None:
        c, o = self.codec, self.offset
        self.put("/tf_static", TF_MESSAGE, c.msg(TF_MESSAGE, transforms=[
            c.transform(stamp_ns, "map", "odom", 0.0, 0.0, 0.0),
            c.transform(stamp_ns, "base_link", "laser", o.x, o.y, o.yaw)]))

    def run(self, stop: threading.Event) -> None:
        """Publish at the rate until ``stop`` is set."""
        next_at, static_at = time.monotonic(), 0.0
        while not stop.is_set():
            now = time.monotonic()
            stamp = time.time_ns()
            if now - static_at >= 1.0:
                self.publish_static(stamp)
                static_at = now
            self.step(stamp)
            next_at = max(next_at + self.period_s, now)
            stop.wait(max(0.0, next_at - time.monotonic()))


def main(argv=None) -> int:
    from scoutworker.protocol.session import make_config

    p = argparse.ArgumentParser(prog="python -m scoutworker.ros2_robot", description=__doc__.split("\n\n")[0])
    p.add_argument("scenario")
    p.add_argument("--start-index", type=int, default=0)
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the Zenoh router (default: the local one)")
    p.add_argument("--namespace", default="")
    p.add_argument("--rate-hz", type=float, default=10.0)
    p.add_argument("--speed-m-s", type=float, default=1.0)
    p.add_argument("--turn-rate", type=float, default=math.pi / 2, help="[rad/s]")
    p.add_argument("--laser-offset", type=float, nargs=3, default=(0.1, 0.0, 0.0), metavar=("X", "Y", "YAW"))
    p.add_argument("--nan-fraction", type=float, default=0.02)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s] [%(levelname)s] [%(name)s]: %(message)s")
    for name in ("rate_hz", "speed_m_s", "turn_rate"):
        if not 0 < getattr(args, name) < math.inf:
            p.error(f"--{name.replace('_', '-')} must be finite and > 0")
    import zenoh
    scenario = load_scenario(args.scenario)
    stop = threading.Event()
    deadline = time.monotonic() + 20.0
    while True:                                  # the router may come up after us
        try:
            session = zenoh.open(make_config(mode="client", connect=[args.connect]))
            break
        except zenoh.ZError as exc:
            if time.monotonic() > deadline:
                log.error("cannot reach the Zenoh router at %s: %s", args.connect, exc)
                return 4
            time.sleep(0.5)
    import signal
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    signal.signal(signal.SIGINT, lambda *a: stop.set())
    with session:
        robot = StandInRobot(session, scenario, start_index=args.start_index, rate_hz=args.rate_hz,
                             speed_m_s=args.speed_m_s, turn_rate_rad_s=args.turn_rate,
                             laser_offset=args.laser_offset, nan_fraction=args.nan_fraction,
                             namespace=args.namespace)
        log.info("stand-in ROS 2 robot on %s: /scan and /tf at %g Hz, following /plan", args.connect, args.rate_hz)
        robot.run(stop)
        log.info("stopped: %d scans, %d paths not taken", robot.scans, robot.refused)
    return 0


if __name__ == "__main__":
    sys.exit(main())
