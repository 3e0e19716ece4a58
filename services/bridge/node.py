"""BridgeNode: SimpleSim in lock-step with the planner (next scan only after the next goal)."""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable

import numpy as np

from scoutworker.protocol.bus import Bus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MissionSpec, MissionStatus, NodeState, ScoutGoal, ScoutScan
from scoutworker.services.nodes import MISSION_SERVICES, RunGate, explorer_footprint, now_ns, scenario_of
from scoutworker.sim.errors import MotionError, SimError
from scoutworker.sim.world import SimpleSim

log = logging.getLogger(__name__)


#: The services whose work the first scan starts; the bridge holds it until they are active.
WAITS_FOR = tuple(s for s in MISSION_SERVICES if s != "bridge")
#: After this long [s] without them the bridge starts anyway (and says which are missing).
READY_TIMEOUT_S = 10.0
#: How long the bridge waits for the goal of its last scan before it sends the scan again [s]. The scan, the map
#: patch it makes or the goal may be lost (a router restart, a link cut longer than Zenoh's lease, a process
#: restart); the mapper answers a repeated scan with its patch again and the planner with its goal again.
SCAN_RETRY_S = 2.0


class BridgeNode:
    """Publishes ``ScoutScan`` k after executing ``ScoutGoal`` k-1; a refused motion is reported in the scan
    (``motion_ok`` false, ``error``) and the scout stays put.

    Scan 0 waits until every service of ``wait_for`` has reported ``active`` for the mission (``NodeState``):
    otherwise the first scans race the others' set-up (footprint masks, clearance fields) for the CPU, and the
    first iterations run late. The bridge says ``waiting`` so services that were already active announce
    themselves again; :meth:`tick` (called by the service shell) starts anyway after ``ready_timeout_s``.
    """

    def __init__(self, bus: Bus, keys: MissionKeys, wait_for: Iterable[str] = WAITS_FOR,
                 ready_timeout_s: float = READY_TIMEOUT_S):
        self.bus, self.keys = bus, keys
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
        gated = self.gate.wrap
        self._subs = [bus.subscribe(keys.mission, self._on_mission),
                      bus.subscribe(keys.scout_goal, gated(self._on_goal)),
                      bus.subscribe(keys.status, gated(self._on_status)),
                      bus.subscribe(keys.node_state, gated(self._on_state))]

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
        if self.started:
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

    def _on_goal(self, key: str, goal: ScoutGoal) -> None:
        if self.sim is None or self.finished or goal.seq != self.seq:
            return                                         # stale or duplicate goal: lock-step ignores it
        self.started = True                                # (a bridge resuming from its journal)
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

    def _publish_scan(self, ok: bool, err: str) -> None:
        angles, ranges = self.sim.scan_around() if self.seq == 0 else self.sim.scan()
        self._last_scan = self._scan(angles, ranges, ok, err)
        self._sent_at, self._sent = time.monotonic(), 1
        self.bus.publish(self.keys.scan, self._last_scan)

    def _scan(self, angles, ranges, ok: bool, err: str) -> ScoutScan:
        return ScoutScan(
            mission=self.keys.name, stamp_ns=now_ns(), run=self.gate.stamp, seq=self.seq, pose=self.sim.pose,
            angles_rad=np.asarray(angles, dtype=np.float32), ranges_m=np.asarray(ranges, dtype=np.float32),
            range_max_m=float(self.sim.sensor.range_m), scout_distance_m=self.sim.distance_m, motion_ok=ok,
            error=err)
