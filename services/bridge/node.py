"""BridgeNode: SimpleSim as the scout, in lock-step with the planner (next scan only after the next goal) or
streaming (scans at a fixed rate while it drives, as a real robot's lidar)."""

from __future__ import annotations

import argparse
import functools
import logging
import time
from collections.abc import Callable, Iterable

import numpy as np

from scoutworker.protocol.bus import Bus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MissionSpec, MissionStatus, NodeState, ScoutGoal, ScoutScan
from scoutworker.services.bridge.robots import add_robot_argument
from scoutworker.services.nodes import MISSION_SERVICES, RunGate, explorer_footprint, now_ns, scenario_of
from scoutworker.sim.errors import MotionError, SimError
from scoutworker.sim.world import Drive, SimpleSim

log = logging.getLogger(__name__)


#: The services whose work the first scan starts; the bridge holds it until they are active.
WAITS_FOR = tuple(s for s in MISSION_SERVICES if s != "bridge")
#: After this long [s] without them the bridge starts anyway (and says which are missing).
READY_TIMEOUT_S = 10.0
#: How long the bridge waits for the goal of its last scan before it sends the scan again [s]. The scan, the map
#: patch it makes or the goal may be lost (a router restart, a link cut longer than Zenoh's lease, a process
#: restart); the mapper answers a repeated scan with its patch again and the planner with its goal again.
SCAN_RETRY_S = 2.0
#: The bridge's modes: ``lockstep`` (deterministic benchmarks) and ``streaming``.
MODES = ("lockstep", "streaming")


def _positive(text: str) -> float:
    """A finite number > 0 on the command line (argparse exits 2 naming the flag otherwise)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def bridge_subscriptions(node, bus: Bus, keys: MissionKeys) -> list:
    """What every bridge hears: the mission, goals, status and the services' states (the last three of its run)."""
    gated = node.gate.wrap
    return [bus.subscribe(keys.mission, node._on_mission), bus.subscribe(keys.scout_goal, gated(node._on_goal)),
            bus.subscribe(keys.status, gated(node._on_status)), bus.subscribe(keys.node_state, gated(node._on_state))]


class BridgeNode:
    """Publishes ``ScoutScan`` k after executing ``ScoutGoal`` k-1; a refused motion is reported in the scan
    (``motion_ok`` false, ``error``) and the scout stays put.

    Scan 0 waits until every service of ``wait_for`` has reported ``active`` for the mission (``NodeState``):
    otherwise the first scans race the others' set-up (footprint masks, clearance fields) for the CPU, and the
    first iterations run late. The bridge says ``waiting`` so services that were already active announce
    themselves again; :meth:`tick` (called by the service shell) starts anyway after ``ready_timeout_s``.
    """

    def __init__(self, bus: Bus, keys: MissionKeys, wait_for: Iterable[str] = WAITS_FOR,
                 ready_timeout_s: float = READY_TIMEOUT_S, *, mode: str = "lockstep", scan_rate_hz: float = 10.0,
                 speed_m_s: float = 1.0, clock: Callable[[], float] = time.monotonic):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if not (0 < scan_rate_hz < float("inf") and 0 < speed_m_s < float("inf")):
            raise ValueError(f"scan rate and speed must be finite and > 0, got {scan_rate_hz} Hz, {speed_m_s} m/s")
        self.bus, self.keys = bus, keys
        self.streaming = mode == "streaming"
        self.period_s = 1.0 / float(scan_rate_hz)         # streaming: between two scans
        self.step_m = float(speed_m_s) * self.period_s    # streaming: driven between two scans
        self.clock = clock
        self.frame = 0                                     # streaming: scans taken in this run
        self.late = 0                                      # streaming: scans taken a period or more late
        self._drive: Drive | None = None                   # streaming: the motion under way
        self._next_scan_at = 0.0
        self.sim: SimpleSim | None = None
        self.seq = 0
        self.refused = 0                                   # motions the simulator refused in this mission
        self.finished = False
        self.started = False
        self.wait_for = frozenset(wait_for)
        self._active_in: dict[str, str] = {}               # service -> the run it last said it is active in
        self.ready_timeout_s = float(ready_timeout_s)
        self._waiting_since = 0.0
        self._last_scan: ScoutScan | None = None
        self._sent_at = 0.0                                # when the last scan was last sent
        self._sent = 0                                     # how many times
        self.gate = RunGate(bus, "bridge")
        self._subs = bridge_subscriptions(self, bus, keys)

    @staticmethod
    def add_arguments(parser: argparse.ArgumentParser) -> None:
        """The bridge's flags on its command line (manifest parameters ``scan_mode``, ``scan_rate_hz``,
        ``speed_m_s``; ``--mode`` is Zenoh's)."""
        add_robot_argument(parser)
        parser.add_argument("--scan-mode", choices=MODES, default="lockstep",
                            help="lockstep: one scan per goal, after it is driven (deterministic, the benchmarks'); "
                                 "streaming: scans at --scan-rate-hz while the scout drives at --speed-m-s and "
                                 "while it waits, the planner deciding on the scan where it arrived")
        parser.add_argument("--scan-rate-hz", type=_positive, default=10.0, help="streaming: scans per second")
        parser.add_argument("--speed-m-s", type=_positive, default=1.0, help="streaming: the scout's speed [m/s]")

    @classmethod
    def from_args(cls, args: argparse.Namespace):
        """The node factory of a command line (:meth:`add_arguments`)."""
        return functools.partial(cls, mode=args.scan_mode, scan_rate_hz=args.scan_rate_hz, speed_m_s=args.speed_m_s)

    @property
    def has_mission(self) -> bool:
        """Whether this service runs a mission (the shell asks for one again while not)."""
        return self.sim is not None

    def _on_mission(self, key: str, spec: MissionSpec) -> None:
        if self.sim is not None:
            log.info("mission already running; ignoring a repeated MissionSpec")
            return
        try:
            scenario = scenario_of(spec)
            # worker-as-scout explores with the worker's body: the simulated robot is the worker
            self.sim = SimpleSim(scenario, spec.scout_start_index, footprint=explorer_footprint(scenario, spec.method))
        except (SimError, ArithmeticError) as exc:
            log.error("cannot start the simulator: %s", exc)
            return
        self.mission = spec.mission
        self.gate.take(spec)
        self._waiting_since = time.monotonic()
        if not self._start_if_ready():
            log.info("holding the first scan until %s are active", ", ".join(sorted(self.wait_for - self.active)))
            self.bus.publish(self.keys.node_state, NodeState(mission=self.keys.name, stamp_ns=now_ns(),
                                                             run=self.gate.stamp, service="bridge", state="waiting"))

    @property
    def active(self) -> set[str]:
        """The services active in the run this bridge serves (none before it takes a mission)."""
        return {s for s, run in self._active_in.items() if run == self.gate.run}

    def _on_state(self, key: str, state: NodeState) -> None:
        if state.state == "active":
            self._active_in[state.service] = state.run      # heard before a mission too: checked against its run
            self._start_if_ready()

    def tick(self) -> None:
        """Start without the missing services once the ready timeout has passed; send the last scan again while
        its goal is overdue (SCAN_RETRY_S)."""
        if self.sim is None:
            return
        if self.started and self.streaming and not self.finished:
            now = self.clock()
            if now >= self._next_scan_at:
                if now - self._next_scan_at >= self.period_s:
                    self.late += 1                           # the process fell behind: scan now, keep the rate
                self._next_scan_at = max(self._next_scan_at + self.period_s, now)
                self.bus.run_event("stream_scan", self.stream_scan)   # an input: replayed by name
        if self.started:
            if self._drive is not None:
                return                                       # driving: the planner has nothing to answer yet
            if not self.finished and self._last_scan is not None and time.monotonic() - self._sent_at > SCAN_RETRY_S:
                self._sent += 1
                if self._sent in (2, 5) or self._sent % 30 == 0:
                    log.warning("no goal for scan %d after %.0f s; sending it again", self.seq,
                                (self._sent - 1) * SCAN_RETRY_S)
                self._sent_at = time.monotonic()
                self.bus.publish(self.keys.scan, self._last_scan)
            return
        if time.monotonic() - self._waiting_since < self.ready_timeout_s:
            return
        log.warning("%s not active after %.0f s; starting the mission without waiting for them",
                    ", ".join(sorted(self.wait_for - self.active)), self.ready_timeout_s)
        self.bus.run_event("start_anyway", self.start_anyway)        # an input, for a bridge rebuilt from them

    def start_anyway(self) -> None:
        """Start without the services that are not active yet (the ready timeout passed)."""
        if self.sim is None or self.started:
            return
        self.started = True
        self._publish_scan(True, "")

    def _start_if_ready(self) -> bool:
        if self.sim is None or self.started or not self.wait_for <= self.active:
            return self.started
        self.started = True
        self._publish_scan(True, "")
        return True

    def next_tick_s(self) -> float:
        """How soon :meth:`tick` has work [s]: the next scan when streaming (the service shell spins no longer)."""
        if not (self.streaming and self.started) or self.finished:
            return float("inf")
        return self._next_scan_at - self.clock()

    def stream_scan(self) -> None:
        """Streaming: drive one scan period further along the goal's path and scan there. The scan at the path's
        end is the iteration's (``arrived``); the others, on the way and while waiting for a goal, only map."""
        if self.sim is None or self.finished:
            return
        arrived = self._drive is not None and self._drive.advance(self.step_m)
        if arrived:
            self._drive = None
            self.seq += 1
            self._publish_scan(True, "")
        else:
            self.bus.publish(self.keys.scan, self._scan(*self.sim.scan(), True, "", arrived=False))

    def _on_goal(self, key: str, goal: ScoutGoal) -> None:
        if self.sim is None or self.finished or goal.seq != self.seq or self._drive is not None:
            return                                         # stale or duplicate goal: lock-step ignores it
        self.started = True                                # (a bridge resuming from its journal)
        if self.streaming:
            try:
                self._drive = self.sim.drive(goal.path)    # driven scan by scan (stream_scan)
            except MotionError as exc:
                log.warning("refused motion to node %d: %s", goal.node_id, exc)
                self.refused += 1
                self.seq += 1
                self._publish_scan(False, str(exc))
            return
        try:
            self.sim.move(goal.path)
            ok, err = True, ""
        except MotionError as exc:
            log.warning("refused motion to node %d: %s", goal.node_id, exc)
            ok, err = False, str(exc)
            self.refused += 1
        self.seq += 1
        self._publish_scan(ok, err)

    def _on_status(self, key: str, status: MissionStatus) -> None:
        # a status before this bridge runs a mission is about one it never started (say a refused MissionSpec)
        if self.sim is None or status.state == "running":
            return
        if status.state == "failed" and not self.started:
            log.error("the mission was refused before it started: %s", status.error_msg)
            self.sim = None                                  # ready for the next MissionSpec
            self.gate.release()
            return
        self.finished = True
        if self.late:
            log.warning("%d scans of this mission were taken a scan period or more late", self.late)

    def _publish_scan(self, ok: bool, err: str) -> None:
        """The scan of iteration ``seq``, the one the planner decides on (sent again while its goal is overdue)."""
        angles, ranges = self.sim.scan_around() if self.seq == 0 else self.sim.scan()
        self._last_scan = self._scan(angles, ranges, ok, err, arrived=True)
        self._sent_at, self._sent = time.monotonic(), 1
        if self.streaming and self.seq == 0:
            self._next_scan_at = self.clock() + self.period_s
        self.bus.publish(self.keys.scan, self._last_scan)

    def _scan(self, angles, ranges, ok: bool, err: str, *, arrived: bool) -> ScoutScan:
        frame = -1
        if self.streaming:
            frame, self.frame = self.frame, self.frame + 1
        return ScoutScan(
            mission=self.keys.name, stamp_ns=now_ns(), run=self.gate.stamp, seq=self.seq, pose=self.sim.pose,
            angles_rad=np.asarray(angles, dtype=np.float32), ranges_m=np.asarray(ranges, dtype=np.float32),
            range_max_m=float(self.sim.sensor.range_m), scout_distance_m=self.sim.distance_m, motion_ok=ok,
            error=err, frame=frame, arrived=arrived)
