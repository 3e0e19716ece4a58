"""Replaying only the recorded scans (and the mission) into live mapper, planner and validator reproduces the route.

Why the replay is gated rather than timed: ``replay --rate R`` keeps the recorded spacing, but that is
not lock-step. In Phase 2 the planner waits for the validator's components before deciding goal k,
and a map patch k+1 that arrives meanwhile is applied at once (PlannerNode's MapMirror; the validator
likewise serves a graph on a newer map). On a loaded machine the live services are slower than the
recorded ones, scan k+1 comes early, and the goals diverge (seen at rate 0.5 in about one run in
three). So the test replays with :func:`scoutworker.services.recorder.replay` at rate 0 through a bus that holds
scan k until the live planner published goal k-1: exactly the bridge's lock-step, without a bridge.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from scoutworker.cli.services import MISSION_SERVICES, run_zenoh_mission, wait_for_services
from scoutworker.figures.recording import figure_record_from_mcap
from scoutworker.launch.launcher import wait_for_port
from scoutworker.mission import MissionCollector
from scoutworker.protocol.codec import decode
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MissionSpec, MissionStatus, RouteStatus, ScoutGoal, ScoutScan
from scoutworker.protocol.session import free_tcp_endpoint, make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.services.recorder import Recorder, iter_recorded, replay
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # recordings replayed over Zenoh

K = MissionKeys("replay")
REPO = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONUNBUFFERED="1")
LIVE_SERVICES = ("mapper", "planner", "validator")
#: How long the gate waits for the live planner's goal before a scan [s].
GOAL_TIMEOUT_S = 20.0


class LockStepBus:
    """Publishes through ``bus``; holds scan k until goal k-1 of the live planner was seen (spinning ``bus``)."""

    def __init__(self, bus: ZenohBus) -> None:
        self.bus = bus
        self.goals: list[ScoutGoal] = []
        bus.subscribe(K.scout_goal, lambda key, goal: self.goals.append(goal))

    def publish_raw(self, key: str, data: bytes) -> None:
        if key == K.scan:
            seq = decode(data).seq
            deadline = time.monotonic() + GOAL_TIMEOUT_S
            while seq > 0 and not any(g.seq == seq - 1 for g in self.goals):
                assert time.monotonic() < deadline, f"no goal {seq - 1} from the live planner"
                self.bus.spin_once(0.02)
        self.bus.publish_raw(key, data)


free_endpoint = free_tcp_endpoint


def spawn(*argv: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", *argv], cwd=REPO, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def service(name: str, endpoint: str) -> subprocess.Popen:
    return spawn(f"scoutworker.services.{name}", "--mission", K.name, "--mode", "client", "--connect", endpoint,
                 "--log-level", "WARNING")


def stop(procs: list[subprocess.Popen]) -> str:
    """SIGINT each process, wait for all, return their output (for failure messages)."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    out = []
    for proc in procs:
        try:
            out.append(proc.communicate(timeout=10)[0])
        except subprocess.TimeoutExpired:
            proc.kill()
            out.append(proc.communicate()[0])
    return "\n".join(out)


def recorded(path: Path, cls):
    """The messages of type ``cls`` in the recording, in log-time order."""
    return [msg for _, m in iter_recorded(path) if isinstance(msg := decode(m.data), cls)]


def test_replayed_scans_reproduce_the_recorded_route_and_goals(scenario_path, tmp_path):
    endpoint = free_endpoint()
    client = make_config(mode="client", connect=[endpoint])
    scenario = load_scenario(scenario_path("single_passage"))
    session_file = tmp_path / "session.mcap"
    router = spawn("scoutworker.services.router", "--listen", endpoint, "--log-level", "WARNING")
    procs: list[subprocess.Popen] = []
    try:
        assert wait_for_port(endpoint, 10.0), "the router never listened"
        # 1. A real mission over Zenoh, recorded from the operator's session.
        procs = [service(name, endpoint) for name in MISSION_SERVICES]
        with ZenohBus.open(client) as bus:
            recorder = Recorder(bus, session_file, keys=(K.all,))
            result = run_zenoh_mission(bus, scenario, mission=K.name, wait_s=30.0, timeout_s=60.0)
            deadline = time.monotonic() + 0.3           # what is still in flight
            while time.monotonic() < deadline:
                bus.spin_once(0.05)
            recorder.close()
        logs = stop(procs)
        assert [p.returncode for p in procs] == [0] * len(procs), logs[-3000:]

        # 2. Fresh mapper, planner and validator (no bridge), fed only the recorded mission and scans.
        procs = [service(name, endpoint) for name in LIVE_SERVICES]
        with ZenohBus.open(client) as bus:
            gate = LockStepBus(bus)
            collector = MissionCollector(bus, K)
            active: set[str] = set()
            bus.subscribe(K.node_state, lambda key, st: active.add(st.service) if st.state == "active" else None)
            wait_for_services(bus, K, LIVE_SERVICES, timeout_s=30.0)
            assert bus.wait_for_subscribers(K.scan) and bus.wait_for_subscribers(K.mission)
            # the mission first; the scans once every live service has set it up, as the bridge holds scan 0
            replayed = replay(session_file, gate, rate=0.0, keys=(K.mission,))
            deadline = time.monotonic() + 30.0
            while not active >= set(LIVE_SERVICES):
                assert time.monotonic() < deadline, f"live services active: {sorted(active)}\n{stop(procs)[-3000:]}"
                bus.spin_once(0.05)
            replayed += replay(session_file, gate, rate=0.0, keys=(K.scan,))
            deadline = time.monotonic() + 30.0
            while not collector.done and time.monotonic() < deadline:
                bus.spin_once(0.05)
            goals = gate.goals
        logs = stop(procs)
        assert collector.done, f"the replayed mission did not end\n{logs[-3000:]}"
    finally:
        stop([*procs, router])

    # The recording holds the mission, every scan and goal, and the final route the operator saw.
    (spec,) = recorded(session_file, MissionSpec)
    assert spec.scenario == scenario.to_dict()
    recorded_goals = recorded(session_file, ScoutGoal)
    (final,) = [r for r in recorded(session_file, RouteStatus) if r.final]
    assert result["status"] == "validated"
    assert final.route.round(6).tolist() == result["route"]
    assert len(recorded_goals) == result["iterations"]
    assert replayed == 1 + len(recorded(session_file, ScoutScan))

    # The replayed services decided exactly as the recorded ones.
    live = collector.route
    assert (live.status, live.route_length_m) == (final.status, final.route_length_m)
    assert np.array_equal(live.route, final.route)
    assert np.array_equal(live.goal_indices_on_route, final.goal_indices_on_route)
    assert [(g.seq, g.node_id) for g in goals] == [(g.seq, g.node_id) for g in recorded_goals]
    assert all(np.array_equal(a.path, b.path) for a, b in zip(goals, recorded_goals))
    (finished,) = [s for s in recorded(session_file, MissionStatus) if s.state == "finished"]
    assert collector.status.scout_distance_m == finished.scout_distance_m
    assert np.array_equal(collector.status.scout_path, finished.scout_path)
    # And the picture drawn from the file alone shows that route.
    assert np.array_equal(figure_record_from_mcap(session_file)["route"], final.route)
