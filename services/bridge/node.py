"""BridgeNode: SimpleSim in lock-step with the planner (next scan only after the next goal)."""

from __future__ import annotations

import logging

import numpy as np

from protocol.bus import Bus
from protocol.keys import MissionKeys
from protocol.messages import MissionSpec, MissionStatus, ScoutGoal, ScoutScan
from services.common import now_ns, scenario_of
from sim.errors import MotionError, SimError
from sim.world import SimpleSim

log = logging.getLogger(__name__)


class BridgeNode:
    """Publishes ``ScoutScan`` k after executing ``ScoutGoal`` k-1; a refused motion is reported in the scan
    (``motion_ok`` false, ``error``) and the scout stays put."""

    def __init__(self, bus: Bus, keys: MissionKeys):
        self.bus, self.keys = bus, keys
        self.sim: SimpleSim | None = None
        self.seq = 0
        self.finished = False
        self._subs = [bus.subscribe(keys.mission, self._on_mission), bus.subscribe(keys.scout_goal, self._on_goal),
                      bus.subscribe(keys.status, self._on_status)]

    def _on_mission(self, key: str, spec: MissionSpec) -> None:
        if self.sim is not None:
            log.info("mission already running; ignoring a repeated MissionSpec")
            return
        try:
            self.sim = SimpleSim(scenario_of(spec), spec.scout_start_index)
        except SimError as exc:
            log.error("cannot start the simulator: %s", exc)
            return
        self.mission = spec.mission
        self._publish_scan(True, "")

    def _on_goal(self, key: str, goal: ScoutGoal) -> None:
        if self.sim is None or self.finished or goal.seq != self.seq:
            return                                         # stale or duplicate goal: lock-step ignores it
        try:
            self.sim.move(goal.path)
            ok, err = True, ""
        except MotionError as exc:
            log.warning("refused motion to node %d: %s", goal.node_id, exc)
            ok, err = False, str(exc)
        self.seq += 1
        self._publish_scan(ok, err)

    def _on_status(self, key: str, status: MissionStatus) -> None:
        if status.state != "running":
            self.finished = True

    def _publish_scan(self, ok: bool, err: str) -> None:
        angles, ranges = self.sim.scan_around() if self.seq == 0 else self.sim.scan()
        self.bus.publish(self.keys.scan, ScoutScan(
            mission=self.keys.name, stamp_ns=now_ns(), seq=self.seq, pose=self.sim.pose,
            angles_rad=np.asarray(angles, dtype=np.float32), ranges_m=np.asarray(ranges, dtype=np.float32),
            range_max_m=float(self.sim.sensor.range_m), scout_distance_m=self.sim.distance_m, motion_ok=ok,
            error=err))
