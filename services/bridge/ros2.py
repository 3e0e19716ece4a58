"""Ros2BridgeNode: a ROS 2 robot as the scout, over Zenoh (``zenoh-bridge-ros2dds``), CDR both ways.

The robot publishes ``sensor_msgs/LaserScan`` and its frames (``/tf`` and ``/tf_static``, or ``nav_msgs/Odometry``)
at its own rate; the bridge turns every scan into a streaming ``ScoutScan`` (scoutworker.protocol.messages) in the
map frame and sends each goal of the planner to the robot as a ``nav_msgs/Path``. What the robot does tells how a
motion ended: its base within ``goal_tolerance_m`` and ``yaw_tolerance_rad`` of the path's last pose (Nav2's
defaults, 0.25 m and 0.25 rad) is an arrival; a base that stops moving for ``stall_s`` before that is a refusal
(the robot did not take the path; it is sent an empty path, which stops it). Real sensors:

- beams are read as REP-117 and ``sensor_msgs/LaserScan`` say: ``+inf`` is no return within range (free to the
  range); NaN, ``-inf`` and values outside ``range_min``..``range_max`` say nothing and are dropped; a return
  beyond the mission's sensor range is no return within it;
- the scan is placed where the laser was when it was taken: the base's pose in ``map`` at the scan's header stamp
  (interpolated between the transforms around it) and the laser's mount on the base (``sensor_offset``, off the
  base or not); a scan whose transforms have not arrived yet waits for them (up to ``TF_WAIT_S``);
- the scout's distance is the base's odometric path, between scans.

``--drive recorded`` takes a drive recorded before (a ROS 2 bag played by ``scoutworker replay BAG_DIR``, or a
robot driven by hand): nobody follows the planner's paths, so none is sent (a robot on the same Zenoh would take
them) and the start's look-around is left out. A scan counts as the arrival of the goal under way once the base has
moved ``drive_step_m`` since the last arrival (the planner decides again on the map it has, and
:meth:`scoutworker.recon.planner.ScoutPlanner.locate` puts the scout where the drive is). The drive is paced by the
planner: its scans are held, in order, and released up to the next arrival only once the planner has sent its
goal, so the same drive gives the same mission whatever the rate it is played at and however long a decision
takes, as long as no scan is dropped (each drop is logged); scans that come before the mission starts wait for it
in the same way: the bag may be played first. Once every scan is released and none has come for ``drive_end_s``,
the drive is over: every goal is answered as refused ("the recorded drive has ended"), so the planner ends on
what it saw, unless scans come again.

ROS inputs reach the node through :class:`ZenohRosLink`, whose subscribers queue the raw payloads; the node reads
them on its own thread (:meth:`Ros2BridgeNode.tick`), so decoding and every state change happen where the
mission's messages are handled. A payload that does not decode, or a scan or transform whose values make no sense
(not finite, angles of no lidar), is logged and dropped. Nothing is journaled: the robot's inputs come from the
robot, and replaying the mission's goals would send it old paths. A restarted ros2 bridge therefore does not
rejoin a mission under way (it starts from the first scan again, which the planner takes as stale): the mission
stalls and ends on ``--stall``; start it again.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import queue
import time
from collections import deque
from collections.abc import Iterable

import numpy as np

from scoutworker.protocol.bus import Bus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MissionSpec, MissionStatus, NodeState, ScoutGoal, ScoutScan
from scoutworker.protocol.ros2 import (
    LASER_SCAN,
    ODOMETRY,
    PATH,
    TF_MESSAGE,
    Pose2D,
    RosCodec,
    RosDecodeError,
    TfBuffer,
    ros2dds_key,
    stamp_ns_of,
)
from scoutworker.services.bridge.node import READY_TIMEOUT_S, SCAN_RETRY_S, WAITS_FOR, BridgeNode, bridge_subscriptions
from scoutworker.services.bridge.robots import add_robot_argument
from scoutworker.services.nodes import RunGate, now_ns, scenario_of
from scoutworker.sim.errors import SimError
from scoutworker.sim.limits import MAX_BEAMS

log = logging.getLogger(__name__)

#: How long a scan may wait for the transform at its stamp [s] before it is dropped.
TF_WAIT_S = 1.0
#: The same for a recorded drive, which runs on no clock of its own: a bag's transforms come when the replay and
#: this process get to them, and a scan given up for one that was late would change the mission.
RECORDED_TF_WAIT_S = 30.0
#: Raw ROS payloads queued between two ticks at most (newer ones are dropped beyond, and counted).
MAX_QUEUED = 2000
#: ``--drive``: ``robot``, a robot that follows the planner's paths; ``recorded``, a drive recorded before.
DRIVES = ("robot", "recorded")
#: Scans a recorded drive may hold, waiting for the planner (older ones are dropped beyond, and counted).
MAX_WAITING_SCANS = 20000


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


class ZenohRosLink:
    """The ROS side of the bridge on a Zenoh session: topics on ``zenoh-bridge-ros2dds`` keys, CDR payloads."""

    def __init__(self, session, namespace: str = "", codec: RosCodec | None = None):
        self.session, self.namespace = session, namespace
        self.codec = codec or RosCodec()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._subs: list = []
        self.dropped = 0

    def key(self, topic: str) -> str:
        return ros2dds_key(topic, self.namespace)

    def subscribe(self, topic: str, typename: str) -> None:
        def on_sample(sample) -> None:
            if self._queue.qsize() >= MAX_QUEUED:
                self.dropped += 1
                return
            self._queue.put((topic, typename, bytes(sample.payload)))
        self._subs.append(self.session.declare_subscriber(self.key(topic), on_sample))

    def publish(self, topic: str, typename: str, msg) -> None:
        self.session.put(self.key(topic), self.codec.encode(msg, typename))

    def poll(self) -> list[tuple[str, str, bytes]]:
        """The payloads received since the last poll, in arrival order."""
        out = []
        while True:
            try:
                out.append(self._queue.get_nowait())
            except queue.Empty:
                return out

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._subs = []


class Ros2BridgeNode:
    """The scout is a ROS 2 robot: its scans in (streaming), the planner's goals out as paths (module text)."""

    def __init__(self, bus: Bus, keys: MissionKeys, *, link, scan_topic: str = "/scan", tf_topic: str = "/tf",
                 tf_static_topic: str = "/tf_static", odom_topic: str = "", plan_topic: str = "/plan",
                 map_frame: str = "map", base_frame: str = "base_link", goal_tolerance_m: float = 0.25,
                 yaw_tolerance_rad: float = 0.25, stall_s: float = 3.0, wait_for: Iterable[str] = WAITS_FOR,
                 ready_timeout_s: float = READY_TIMEOUT_S, drive: str = "robot", drive_step_m: float = 1.0,
                 drive_end_s: float = 5.0):
        if drive not in DRIVES:
            raise ValueError(f"drive must be one of {', '.join(DRIVES)}, got {drive!r}")
        self.bus, self.keys, self.link = bus, keys, link
        self.codec = link.codec
        self.plan_topic, self.map_frame, self.base_frame = plan_topic, map_frame, base_frame
        self.goal_tolerance_m, self.stall_s = float(goal_tolerance_m), float(stall_s)
        self.yaw_tolerance_rad = float(yaw_tolerance_rad)
        self.recorded = drive == "recorded"
        if not self.recorded and self.goal_tolerance_m >= 0.5:
            log.warning("a goal tolerance of %.2f m: the planner takes a robot more than 0.5 m from its viewpoint to "
                        "be elsewhere (ScoutPlanner.RELOCATE_M), and may send it the same goal again",
                        self.goal_tolerance_m)
        self.drive_step_m, self.drive_end_s = float(drive_step_m), float(drive_end_s)
        self._arrived_at: Pose2D | None = None           # recorded drive: the base at the last arrival
        self._scan_at = 0.0                              # when the last scan was placed or heard (monotonic)
        self.drive_over = False
        self.tf = TfBuffer()
        self.spec: MissionSpec | None = None
        self.range_m = math.inf
        self._look_around = False                        # a sensor short of a full circle turns once at the start
        self._look_seen: np.ndarray | None = None        # the headings that turn has shown (72 bins)
        self.seq = 0
        self.frame = 0
        self.started = self.finished = False
        self.refused = 0
        self.distance_m = 0.0
        self._base: Pose2D | None = None                 # the base at the last scan placed
        self._goal: ScoutGoal | None = None
        self._moved_at = 0.0                             # when the base last moved (monotonic)
        self._moved_from: Pose2D | None = None
        self._pending: list = []                         # scans waiting for their transform: (LaserScan, since)
        self._held: deque = deque()                      # recorded drive, placed scans held for the planner:
                                                         # (LaserScan, laser, base, mount), in order
        self._released_stamp: int | None = None          # ... the header stamp of the last one released
        self._last_scan: ScoutScan | None = None
        self._sent_at = 0.0
        self.skipped = {"undecodable": 0, "no transform": 0, "too many beams": 0, "held too long": 0}
        self.wait_for = frozenset(wait_for)
        self._active_in: dict[str, str] = {}
        self.ready_timeout_s, self._waiting_since = float(ready_timeout_s), 0.0
        self.gate = RunGate(bus, "bridge")
        self._subs = bridge_subscriptions(self, bus, keys)
        topics = {scan_topic: LASER_SCAN, tf_topic: TF_MESSAGE, tf_static_topic: TF_MESSAGE}
        if odom_topic:
            topics[odom_topic] = ODOMETRY
        self._static_topic = tf_static_topic
        for topic, typename in topics.items():
            link.subscribe(topic, typename)

    # -- the command line ----------------------------------------------------------------------------------------
    @staticmethod
    def add_arguments(parser: argparse.ArgumentParser) -> None:
        add_robot_argument(parser)
        g = parser.add_argument_group("ROS 2 robot (--robot ros2)")
        g.add_argument("--ros-namespace", default="", help="zenoh-bridge-ros2dds's namespace (its keys' prefix)")
        g.add_argument("--scan-topic", default="/scan")
        g.add_argument("--tf-topic", default="/tf")
        g.add_argument("--tf-static-topic", default="/tf_static")
        g.add_argument("--odom-topic", default="", help="nav_msgs/Odometry, for a robot that sends no odom -> "
                                                         "base_link on /tf")
        g.add_argument("--plan-topic", default="/plan", help="where the scout's next path goes (nav_msgs/Path)")
        g.add_argument("--map-frame", default="map")
        g.add_argument("--base-frame", default="base_link")
        g.add_argument("--goal-tolerance-m", type=float, default=0.25,
                       help="the base this near the path's end (Nav2's xy_goal_tolerance) ...")
        g.add_argument("--yaw-tolerance-rad", type=float, default=0.25,
                       help="... and this near its last heading (Nav2's yaw_goal_tolerance) has arrived")
        g.add_argument("--stall-s", type=float, default=3.0,
                       help="a base still this long before arriving refused the path")
        g.add_argument("--drive", choices=DRIVES, default="robot",
                       help="robot: it follows the planner's paths; recorded: a drive recorded before (a ROS 2 bag "
                            "played by `scoutworker replay BAG_DIR`), which nobody steers")
        g.add_argument("--drive-step-m", type=_positive, default=1.0,
                       help="recorded drive: the base this far from the last arrival is the next one")
        g.add_argument("--drive-end-s", type=_positive, default=5.0,
                       help="recorded drive: no scan for this long ends the drive")

    @classmethod
    def from_args(cls, args: argparse.Namespace):
        def factory(bus, keys):
            return cls(bus, keys, link=ZenohRosLink(bus.session, args.ros_namespace), scan_topic=args.scan_topic,
                       tf_topic=args.tf_topic, tf_static_topic=args.tf_static_topic, odom_topic=args.odom_topic,
                       plan_topic=args.plan_topic, map_frame=args.map_frame, base_frame=args.base_frame,
                       goal_tolerance_m=args.goal_tolerance_m, yaw_tolerance_rad=args.yaw_tolerance_rad,
                       stall_s=args.stall_s, drive=args.drive, drive_step_m=args.drive_step_m,
                       drive_end_s=args.drive_end_s)
        factory.journaled = False          # replaying goals would send a real robot old paths (module text)
        return factory

    # -- the mission ---------------------------------------------------------------------------------------------
    @property
    def has_mission(self) -> bool:
        return self.spec is not None

    def _on_mission(self, key: str, spec: MissionSpec) -> None:
        if self.spec is not None:
            return
        try:
            scenario = scenario_of(spec)
        except (SimError, ArithmeticError) as exc:
            log.error("cannot read the mission: %s", exc)
            return
        self.spec, self.range_m = spec, float(scenario.sensor.range_m)
        self._fov = float(scenario.sensor.fov_rad)
        self._look_around = self._fov < 2 * math.pi - 1e-9 and not self.recorded   # a recorded drive turns as it did
        self.gate.take(spec)
        self._waiting_since = time.monotonic()
        if not self._start_if_ready():
            self.bus.publish(self.keys.node_state, NodeState(mission=self.keys.name, stamp_ns=now_ns(),
                                                             run=self.gate.stamp, service="bridge", state="waiting"))

    active = BridgeNode.active                            # which services are active, heard as the sim bridge does
    _on_state = BridgeNode._on_state

    def _start_if_ready(self) -> bool:
        if self.spec is not None and not self.started and self.wait_for <= self.active:
            self.started = True
        return self.started


    def _on_goal(self, key: str, goal: ScoutGoal) -> None:
        if self.spec is None or self.finished or goal.seq != self.seq or self._goal is not None:
            return
        self._goal, self._moved_at, self._moved_from = goal, time.monotonic(), self._base
        if self.recorded:
            if self.drive_over:
                self._end_of_drive()
            return                                        # nobody follows it: not sent
        self.link.publish(self.plan_topic, PATH, self.codec.path(time.time_ns(), self.map_frame, goal.path))

    def _on_status(self, key: str, status: MissionStatus) -> None:
        if self.spec is None or status.state == "running":
            return
        if status.state == "failed" and not self.started:
            self.spec = None
            self.gate.release()
            return
        if not self.finished:
            self.finished = True
            self._goal = None
            lost = [f"{n} scans ({what})" for what, n in self.skipped.items() if n]
            if self.link.dropped:
                lost.append(f"{self.link.dropped} payloads (the queue was full)")
            if lost:
                log.warning("dropped in this mission: %s", ", ".join(lost))
            if not self.recorded:
                self.link.publish(self.plan_topic, PATH, self.codec.path(time.time_ns(), self.map_frame, []))  # stop

    def next_tick_s(self) -> float:
        return 0.01                                       # the robot's payloads are read at 100 Hz

    # -- the robot -----------------------------------------------------------------------------------------------
    def tick(self) -> None:
        for topic, typename, payload in self.link.poll():
            try:
                msg = self.codec.decode(payload, typename)
            except RosDecodeError as exc:
                self.skipped["undecodable"] += 1
                log.warning("dropping a payload on %s: %s", topic, exc)
                continue
            try:
                self._take(topic, typename, msg)
            except (AttributeError, TypeError, ValueError, OverflowError) as exc:
                self.skipped["undecodable"] += 1
                log.warning("dropping a %s on %s: %s", typename, topic, exc)
            if self.recorded and not self.finished and self._pending:
                self._hold()                              # each scan with the transforms of its time, however
                                                          # many a poll brings (the tf history holds 200)
        self._place_scans()
        if self.spec is not None and not self.started and time.monotonic() - self._waiting_since > \
                self.ready_timeout_s:
            log.warning("starting without every service active after %.0f s", self.ready_timeout_s)
            self.started = True
        if (self.recorded and self.started and not self.finished and not self.drive_over
                and self._last_scan is not None and not self._pending and not self._held
                and time.monotonic() - self._scan_at > self.drive_end_s):
            self.drive_over = True
            log.info("the recorded drive has ended (no scan for %.0f s): the planner ends on what it saw",
                     self.drive_end_s)
            if self._goal is not None:
                self._end_of_drive()
        if (self.started and not self.finished and self._goal is None and self._last_scan is not None
                and time.monotonic() - self._sent_at > SCAN_RETRY_S):
            self._sent_at = time.monotonic()
            self.bus.publish(self.keys.scan, self._last_scan)      # its goal is overdue: the scan again

    def _take(self, topic: str, typename: str, msg) -> None:
        if typename == TF_MESSAGE:
            self.tf.add_message(msg, static=topic == self._static_topic)
        elif typename == ODOMETRY:
            self.tf.add_odometry(msg)
        elif typename == LASER_SCAN:
            if len(msg.ranges) > MAX_BEAMS:
                self.skipped["too many beams"] += 1
                log.warning("dropping a scan of %d beams (at most %d)", len(msg.ranges), MAX_BEAMS)
                return
            self._pending.append((msg, time.monotonic()))
            if self.recorded:
                self._scan_at = time.monotonic()          # the drive goes on (after a pause, too)
                self.drive_over = False

    def _place_scans(self) -> None:
        """Each waiting scan whose transform has come, in order; one waiting too long is dropped. Before the
        mission starts (and after it ends) the robot's scans are of no use and are let go; a recorded drive's are
        held for the planner (module text)."""
        if self.recorded and not self.finished:
            self._hold()                                  # placed while the transforms at their stamps are held
            if self.started:
                self._release()
            return
        if not self.started or self.finished:
            self._pending.clear()
            self._held.clear()
            return
        while self._pending:
            msg, since = self._pending[0]
            found = self._transforms(msg)
            if found is None:
                if time.monotonic() - since < TF_WAIT_S:
                    return                                # the transform at its stamp may still come
                self._pending.pop(0)
                self.skipped["no transform"] += 1
                log.warning("dropping a scan: no transform %s -> %s at its stamp after %.1f s", self.map_frame,
                            msg.header.frame_id, TF_WAIT_S)
                continue
            self._pending.pop(0)
            self._scan_or_drop(msg, *found)

    def _transforms(self, msg, tolerance_ns: int = 100_000_000) -> tuple[Pose2D, Pose2D, Pose2D] | None:
        """The laser and the base in the map, and the laser on the base, at a scan's stamp; None while one is
        missing (``tolerance_ns``: how far beyond the newest transform, or before the oldest, a stamp may lie)."""
        stamp = stamp_ns_of(msg.header)
        found = (self.tf.lookup(self.map_frame, msg.header.frame_id, stamp, tolerance_ns),
                 self.tf.lookup(self.map_frame, self.base_frame, stamp, tolerance_ns),
                 self.tf.lookup(self.base_frame, msg.header.frame_id, stamp, tolerance_ns))
        return None if None in found else found

    def _scan_or_drop(self, msg, laser: Pose2D, base: Pose2D, mount: Pose2D) -> None:
        try:
            self._scan(msg, laser, base, mount)
        except (ValueError, TypeError, OverflowError) as exc:   # a scan whose values make no ScoutScan
            self.skipped["undecodable"] += 1
            log.warning("dropping a scan: %s", exc)

    def _hold(self) -> None:
        """A recorded drive: each waiting scan whose transforms have come is held with them (the transform history
        holds seconds, a bag played early may be minutes ahead of the planner), at most MAX_WAITING_SCANS (the
        oldest go beyond, counted); one whose transforms do not come is dropped."""
        while self._pending:
            msg, since = self._pending[0]
            # a transform at or after the scan's stamp, as tf2's message filter waits for: a drive played fast
            # brings the next scan before the transform of its own time, and the last one is not where it was
            found = self._transforms(msg, tolerance_ns=0)
            if found is None:
                if time.monotonic() - since < RECORDED_TF_WAIT_S:
                    return
                self._pending.pop(0)
                self.skipped["no transform"] += 1
                log.warning("dropping a scan: no transform %s -> %s at its stamp after %.1f s", self.map_frame,
                            msg.header.frame_id, RECORDED_TF_WAIT_S)
                continue
            self._pending.pop(0)
            self._held.append((msg, *found))
        while len(self._held) > MAX_WAITING_SCANS:
            if not self.skipped["held too long"]:
                log.warning("dropping the oldest held scans: more than %d wait for the planner (play the drive "
                            "slower); the mission is no longer the drive's", MAX_WAITING_SCANS)
            self.skipped["held too long"] += 1
            self._held.popleft()

    def _release(self) -> None:
        """A recorded drive: the held scans, in order, up to the one that answers the goal under way (or the first
        scan) and the rest of a scan sent in parts at its stamp; none while the planner has not sent its goal."""
        while self._held and (self._goal is not None or self._last_scan is None
                              or stamp_ns_of(self._held[0][0].header) == self._released_stamp):
            held = self._held.popleft()
            self._released_stamp = stamp_ns_of(held[0].header)     # a scan sent in parts goes out whole
            self._scan_or_drop(*held)

    def _scan(self, msg, laser: Pose2D, base: Pose2D, mount: Pose2D) -> None:
        """One placed scan: whether the motion under way ended (arrived, or refused), then the ScoutScan, built
        before any state changes (a scan that makes none is dropped whole)."""
        now = time.monotonic()
        step = math.hypot(base.x - self._base.x, base.y - self._base.y) if self._base is not None else 0.0
        ok, err, arrived, stop = True, "", self._last_scan is None and self._looked_around(base, laser.yaw, now), False
        if self.recorded:
            # nobody follows the goal: the drive's next stretch answers it (module text)
            arrived = arrived or (self._goal is not None and self._arrived_at is not None and math.hypot(
                base.x - self._arrived_at.x, base.y - self._arrived_at.y) >= self.drive_step_m)
        elif self._goal is not None:
            end = self._goal.path[-1] if len(self._goal.path) else (base.x, base.y, base.yaw)
            gap = math.hypot(base.x - end[0], base.y - end[1])
            if gap <= self.goal_tolerance_m and abs(math.remainder(base.yaw - end[2], math.tau)) <= \
                    self.yaw_tolerance_rad:
                arrived = True
            elif now - self._moved_at > self.stall_s:
                arrived, ok, stop = True, False, True
                err = f"the robot stopped {gap:.2f} m from the path's end for {self.stall_s:g} s"
        angles, ranges, range_max = self.beams(msg, laser.yaw)
        scan = ScoutScan(mission=self.keys.name, stamp_ns=now_ns(), run=self.gate.stamp,
                         seq=self.seq + (self._goal is not None and arrived), pose=(base.x, base.y, base.yaw),
                         angles_rad=angles, ranges_m=ranges, range_max_m=range_max,
                         scout_distance_m=self.distance_m + step, motion_ok=ok, error=err, frame=self.frame,
                         arrived=arrived, sensor_offset=(mount.x, mount.y, mount.yaw))
        self.distance_m += step
        self._base = base
        if self._moved_from is None or math.hypot(base.x - self._moved_from.x, base.y - self._moved_from.y) > 0.02 \
                or abs(math.remainder(base.yaw - self._moved_from.yaw, math.tau)) > 0.02:
            self._moved_at, self._moved_from = now, base
        if stop:
            self.refused += 1
            log.warning("refused motion to node %d: %s", self._goal.node_id, err)
            self.link.publish(self.plan_topic, PATH, self.codec.path(time.time_ns(), self.map_frame, []))
        if self._goal is not None and arrived:
            self._goal = None
            self.seq += 1
        self.frame += 1
        self._scan_at = now
        self.drive_over = False                           # a drive that goes on after a pause is not over
        if arrived:
            self._last_scan, self._sent_at, self._arrived_at = scan, now, base
        self.bus.publish(self.keys.scan, scan)

    def _end_of_drive(self) -> None:
        """The recorded drive is over: the goal under way is answered as refused, with the scan of the last
        arrival again (mapped already) and the whole drive's distance."""
        last = self._last_scan
        assert last is not None and self._goal is not None
        self._goal = None
        self.seq += 1
        scan = dataclasses.replace(last, stamp_ns=now_ns(), seq=self.seq, motion_ok=False, arrived=True,
                                   scout_distance_m=self.distance_m, error="the recorded drive has ended")
        self._last_scan, self._sent_at = scan, time.monotonic()
        self.bus.publish(self.keys.scan, scan)

    def _looked_around(self, base: Pose2D, laser_yaw: float, now: float) -> bool:
        """Before scan 0: whether the start's look-around is done. A sensor short of a full circle turns in place
        once, as the simulated scout does, so that the planner knows the cells around the robot; the turn is a
        path of poses at the start, and its scans map like any other."""
        if not self._look_around:
            return True
        # headings seen so far, in 5 degree bins: the scans' fields of view, however the turn was sampled
        bins = (np.arange(72) + 0.5) * (2 * math.pi / 72)
        seen = np.abs(np.remainder(bins - laser_yaw + math.pi, 2 * math.pi) - math.pi) <= self._fov / 2
        if self._look_seen is None:
            # a full turn in steps under half a turn (each one's direction is then plain), back to the start's yaw
            steps = max(3, int(math.ceil(2 * math.pi / self._fov - 1e-9)))
            self._look_seen = seen
            self._moved_at, self._moved_from = now, base
            self.link.publish(self.plan_topic, PATH, self.codec.path(
                time.time_ns(), self.map_frame,
                [(base.x, base.y, math.remainder(base.yaw + 2 * math.pi * k / steps, math.tau))
                 for k in range(1, steps + 1)]))
            return False
        self._look_seen |= seen
        if self._look_seen.all():
            return True
        if now - self._moved_at > self.stall_s:
            log.warning("the robot did not turn round at the start; going on with what it sees")
            return True
        return False

    def beams(self, msg, laser_yaw: float) -> tuple[np.ndarray, np.ndarray, float]:
        """The beams of a LaserScan as (angles in the map frame [rad], ranges [m], inf = no return, range max):
        REP-117's reading (module text), cut to the mission's sensor range."""
        r = np.asarray(msg.ranges, dtype=np.float64)
        with np.errstate(over="ignore", invalid="ignore"):
            angles = laser_yaw + float(msg.angle_min) + float(msg.angle_increment) * np.arange(r.size)
        if not np.isfinite(angles).all() or (r.size > 1 and abs(float(msg.angle_increment)) * r.size > 4 * math.pi):
            raise ValueError(f"beam angles from angle_min {msg.angle_min} and angle_increment "
                             f"{msg.angle_increment} are not those of a lidar")
        sensor_max = float(msg.range_max) if math.isfinite(msg.range_max) and msg.range_max > 0 else math.inf
        range_max = min(sensor_max, self.range_m)
        range_min = max(0.0, float(msg.range_min)) if math.isfinite(msg.range_min) else 0.0
        # +inf: no return; a return the sensor vouches for (range_min..range_max) is kept; the rest says nothing
        keep = (r == np.inf) | (np.isfinite(r) & (r >= range_min) & (r <= sensor_max))
        r = np.where(r > range_max, np.inf, r)                       # beyond the mission's range: no return there
        return angles[keep].astype(np.float32), r[keep].astype(np.float32), range_max
