"""PlannerNode: scan k + map patch k in, scout goal k (and graph, status) out; asks the validator in Phase 2.

A streaming robot's scans on the way are the mapper's: the planner applies every patch as it comes and decides
on the scan where the scout arrived (``arrived``) once the map holds it, over everything mapped since."""

from __future__ import annotations

import logging
import time

import numpy as np

from scoutworker.protocol.bus import Bus
from scoutworker.protocol.graphs import ScoutGraphDeltas
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.limits import MAX_STRING_CHARS
from scoutworker.protocol.messages import (
    MapPatch,
    MissionSpec,
    MissionStatus,
    NodeState,
    ScoutGoal,
    ScoutGraph,
    ScoutScan,
    WorkerComponents,
)
from scoutworker.recon.baselines import make_policy, method_of
from scoutworker.recon.errors import ReconError
from scoutworker.recon.grid import Window
from scoutworker.recon.planner import REASONS, Components, DecisionKind, ScoutPlanner
from scoutworker.services.nodes import (
    Lifecycle,
    MapMirror,
    RunGate,
    map_grid,
    now_ns,
    planner_config,
    robot_models,
    scenario_of,
    sensor_model,
)
from scoutworker.sim.errors import SimError

log = logging.getLogger(__name__)

#: error_code of a planner that could not run (Nav2 style: stable code + text).
PLANNER_FAILED = 100
#: How long the planner waits for the validator's components before it asks again [s]. The request or the
#: answer may be lost (a link cut longer than Zenoh's lease, a validator restart); the validator answers a
#: repeated request for the same iteration with the same components, and a late duplicate answer is ignored.
COMPONENTS_RETRY_S = 2.0


class PlannerNode:
    def __init__(self, bus: Bus, keys: MissionKeys):
        self.bus, self.keys = bus, keys
        self.planner: ScoutPlanner | None = None
        self.mirror: MapMirror | None = None
        self.scans: dict[int, ScoutScan] = {}
        self._window: Window | None = None  # the map changed there since the planner last observed it
        self._mapped = -1                   # the mark (ScoutScan.mark) of the latest scan the map holds
        self.seq = 0                       # the iteration being decided
        self.goal_node: int | None = None
        self.waiting_components = False
        self._asked_at = 0.0               # when the components of this iteration were last asked for
        self._asked = 0                    # how many times
        self._asked_for = ""               # the answer awaited: "" (components) or "thorough"
        self.done = False
        self._reason = ""                  # why the mission finished
        self.phase1_distance_m = None
        self.distance_m = 0.0
        self.path_xy: list[tuple[float, float]] = []
        self._decision_ms = 0.0
        self._last_goal: ScoutGoal | None = None
        self._graphs = ScoutGraphDeltas()  # G_S on the wire: deltas, and the whole graph a snapshot query gets
        self.gate = RunGate(bus, "planner")
        self.lifecycle = Lifecycle(bus, keys, "planner", on_state=self._on_node_state, gate=self.gate)
        gated = self.gate.wrap
        self._subs = [bus.subscribe(keys.mission, self._on_mission), bus.subscribe(keys.scan, gated(self._on_scan)),
                      bus.subscribe(keys.map_patch, gated(self._on_patch)),
                      bus.subscribe(keys.worker_components, gated(self._on_components)),
                      bus.declare_queryable(keys.scout_graph_snapshot, self._graphs.snapshot)]

    # -- inputs ------------------------------------------------------------------------------------------------
    @property
    def has_mission(self) -> bool:
        """Whether this service runs a mission (the shell asks for one again while not)."""
        return self.planner is not None

    def _on_mission(self, key: str, spec: MissionSpec) -> None:
        if self.planner is not None:
            return
        self.gate.take(spec)
        try:
            sc = scenario_of(spec)
            models = robot_models(sc, spec.method)
            config = planner_config(sc, spec.method)
            policy = make_policy(spec.method, eta=config.eta, seed=spec.seed)
            self.planner = ScoutPlanner(map_grid(sc), models.scout, sensor_model(sc), models.worker,
                                        sc.worker_start[:2], sc.goals, sc.scout_start(spec.scout_start_index),
                                        config, policy, seed=spec.seed,
                                        explore_all=method_of(spec.method).explore_all)
        except (SimError, ReconError, ValueError, ArithmeticError, ModuleNotFoundError) as exc:
            # the mission is refused, not the planner: it reports why and stays ready for the next MissionSpec
            # (a method whose extra this installation left out, too)
            log.error("refusing the mission: %s", exc)
            self._publish_status("failed", "planner_failed", PLANNER_FAILED, f"cannot start the planner: {exc}")
            self.gate.release()
            return
        self.mirror = MapMirror(self.bus, self.keys, self.planner.apply_patch, self.gate)
        # the state before the first scan (G_S = the start node): viewers show it at once, and the first
        # iteration no longer pays for the first transfer on these keys
        self._publish_graph("")
        self._publish_status("running", "", 0, "")
        self.lifecycle.activate()

    def _on_scan(self, key: str, scan: ScoutScan) -> None:
        if self.planner is None or not scan.arrived:
            return                                         # a streaming robot's scan on the way: the mapper's
        if self.done or scan.seq < self.seq or (scan.seq == self.seq and self.waiting_components):
            self._answer_again(scan.seq)
            return
        self.scans[scan.seq] = scan
        self._step()

    def _answer_again(self, seq: int) -> None:
        """The bridge sent scan ``seq`` again, its goal overdue: send what we made of it again, in case it was lost
        (the goal; when the mission is over, the final graph and status). Waiting for the validator, nothing: the
        components are asked for again by :meth:`tick`."""
        if self.done and seq == self.seq:
            self._send_graph_again()
            self._publish_status("finished", self._reason, REASONS[self._reason], "")
        elif self._last_goal is not None and seq == self._last_goal.seq and seq == self.seq - 1:
            self.bus.publish(self.keys.scout_goal, self._last_goal)

    def _on_patch(self, key: str, patch: MapPatch) -> None:
        if self.mirror is None or self.done:
            return
        win = self.mirror.on_patch(patch)
        if win is not None:
            self._window = win if self._window is None else self._window.union(win)
        self._mapped = max(self._mapped, patch.mark)
        self._step()

    def _observe(self) -> None:
        """Bring the planner's view up to the map: every patch applied since it last looked, as one window."""
        if self._window is not None:
            self.planner.observe(self._window)
            self._window = None

    def _on_components(self, key: str, comp: WorkerComponents) -> None:
        if self.done or not self.waiting_components or comp.seq != self.seq or comp.request != self._asked_for:
            return                                         # not the answer to this iteration's request
        self.waiting_components = False
        t0 = time.perf_counter()
        self._observe()                                    # streaming: the scans mapped while the validator worked
        decision = self.planner.decide(Components(comp.node_ids, comp.labels, comp.goal_labels, comp.all_connected))
        self._decision_ms += (time.perf_counter() - t0) * 1e3
        self._act(decision)

    def tick(self) -> None:
        """Ask the validator again while its components are overdue (see COMPONENTS_RETRY_S)."""
        if self.done or not self.waiting_components or time.monotonic() - self._asked_at < COMPONENTS_RETRY_S:
            return
        self._asked += 1
        if self._asked in (2, 5) or self._asked % 30 == 0:
            log.warning("no components from the validator for iteration %d after %.0f s; asking again",
                        self.seq, (self._asked - 1) * COMPONENTS_RETRY_S)
        self._asked_at = time.monotonic()
        self._send_graph_again()

    def _on_node_state(self, state: NodeState) -> None:
        """A validator that goes active while we wait for components has (re)started and missed our request."""
        if state.service == "validator" and state.state == "active" and self.waiting_components and not self.done:
            log.info("the validator is active again: asking for the components of iteration %d again", self.seq)
            self._send_graph_again()

    # -- the step ------------------------------------------------------------------------------------------------
    def _step(self) -> None:
        k = self.seq
        if self.waiting_components or k not in self.scans or self._mapped < self.scans[k].mark:
            return                                         # the map does not hold scan k yet
        scan = self.scans.pop(k)
        p = self.planner
        self.distance_m = scan.scout_distance_m
        self.path_xy.append((scan.pose[0], scan.pose[1]))
        if self.goal_node is not None:
            if scan.motion_ok:
                p.arrive(self.goal_node, scan.pose)
            else:
                p.refuse(self.goal_node)
            self.goal_node = None
        t0 = time.perf_counter()
        self._observe()
        if scan.motion_ok:
            # where the scout is, if not at its viewpoint: a robot that starts off the scenario's pose, a drive
            # recorded before (it follows no goal)
            p.locate(scan.pose)
        decision = p.decide()
        self._decision_ms = (time.perf_counter() - t0) * 1e3
        self._act(decision)

    def _act(self, decision) -> None:
        p = self.planner
        if p.phase == 2 and self.phase1_distance_m is None:
            self.phase1_distance_m = self.distance_m
        if decision.kind in (DecisionKind.COMPONENTS, DecisionKind.THOROUGH):
            self.waiting_components = True
            self._asked_at, self._asked = time.monotonic(), 1
            # once the validator was asked to build as its final check does (a THOROUGH decision sets it), every
            # later request says so too: a validator restarted without its journal takes it up again
            thorough = p.thorough
            self._asked_for = "thorough" if thorough else ""
            self._publish_graph("thorough" if thorough else "components")
            return
        if decision.kind is DecisionKind.FINISH:
            self.done, self._reason = True, decision.reason
            self._publish_graph("final")
            self._publish_status("finished", decision.reason, REASONS[decision.reason], "")
            return
        self.goal_node = decision.node_id
        self._last_goal = ScoutGoal(mission=self.keys.name, stamp_ns=now_ns(), run=self.gate.stamp, seq=self.seq,
                                    node_id=decision.node_id, path=decision.path)
        self.bus.publish(self.keys.scout_goal, self._last_goal)
        self._publish_graph("")
        self._publish_status("running", "", 0, "")
        self.seq += 1

    # -- outputs -------------------------------------------------------------------------------------------------
    def _publish_graph(self, request: str) -> None:
        g = self.planner.graph
        n = len(g)
        gains = np.zeros(n)
        gains[: len(self.planner.last_gains)] = self.planner.last_gains[:n]
        self.bus.publish(self.keys.scout_graph, self._graphs.message(ScoutGraph(
            mission=self.keys.name, stamp_ns=now_ns(), run=self.gate.stamp, seq=self.seq,
            map_version=self.mirror.version,
            phase=self.planner.phase, node_ids=np.arange(n, dtype=np.int64), poses=g.poses.copy(),
            visited=g.visited.copy(), gains=gains, edges=g.edges_array(), request=request,
            scout_pose=tuple(float(v) for v in g.poses[self.planner.current]))))

    def _send_graph_again(self) -> None:
        """The last graph message (a request) once more, unchanged: it or the answer to it may have been lost."""
        if self._graphs.sent is not None:                  # always, once the mission is taken
            self.bus.publish(self.keys.scout_graph, self._graphs.sent)

    def _publish_status(self, state: str, reason: str, code: int, msg: str) -> None:
        p = self.planner
        self.bus.publish(self.keys.status, MissionStatus(
            mission=self.keys.name, stamp_ns=now_ns(), run=self.gate.stamp, seq=self.seq, phase=p.phase if p else 0,
            state=state,
            reason=reason, error_code=code, error_msg=msg[:MAX_STRING_CHARS], coverage=float(p.coverage) if p else 0.0,
            scout_distance_m=self.distance_m,
            phase1_distance_m=self.phase1_distance_m if self.phase1_distance_m is not None else self.distance_m,
            iterations=p.iterations if p else 0, decision_ms=self._decision_ms,
            scout_path=np.array(self.path_xy, dtype=float).reshape(-1, 2)))
