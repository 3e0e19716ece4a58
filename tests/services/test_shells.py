"""Process shells: catch-up by query, liveliness, clean exit on signals, bad flags, echo summaries."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import zenoh

from scoutworker.cli.services import summarize
from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MissionSpec, ScoutGoal
from scoutworker.protocol.session import free_tcp_endpoint, make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.services.shell import catch_up

pytestmark = pytest.mark.slow                  # service processes over Zenoh

ENV = dict(os.environ, PYTHONUNBUFFERED="1")


class RecordingNode:
    def __init__(self):
        self.missions = []

    def _on_mission(self, key, spec):
        self.missions.append((key, spec.method, spec.seed))


def spec(keys: MissionKeys) -> MissionSpec:
    return MissionSpec(mission=keys.name, stamp_ns=1, seed=7, method="greedy", scout_start_index=0,
                       scenario={"name": "x"})


def test_catch_up_feeds_the_queried_mission_to_the_node():
    keys, bus, node = MissionKeys("m"), InProcessBus(), RecordingNode()
    assert not catch_up(bus, keys, node, timeout_s=0.1)
    bus.declare_queryable(keys.mission, lambda: spec(keys))
    assert catch_up(bus, keys, node, timeout_s=0.1)
    assert node.missions == [("sw/m/mission", "greedy", 7)]


def test_summarize_goal():
    goal = ScoutGoal(mission="m", stamp_ns=1, seq=3, node_id=12, path=np.zeros((4, 3)))
    assert summarize(goal) == "node 12 path 4 poses"


free_endpoint = free_tcp_endpoint


def spawn(*argv: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", *argv], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=ENV)


def _open_when_listening(endpoint: str, timeout_s: float = 20.0):
    """A client session of the router just spawned at ``endpoint``, once it listens (it may take a while under
    load)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return zenoh.open(make_config(mode="client", connect=[endpoint]))
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def test_service_declares_liveliness_catches_up_and_exits_cleanly_on_sigterm():
    endpoint = free_endpoint()
    router = spawn("scoutworker.services.router", "--listen", endpoint)
    mapper = None
    try:
        keys = MissionKeys("shell")
        with _open_when_listening(endpoint) as session:
            bus = ZenohBus(session)
            bus.declare_queryable(keys.mission, lambda: spec(keys))   # answered while we spin below
            mapper = spawn("scoutworker.services.mapper", "--mission", "shell", "--mode", "client",
                           "--connect", endpoint)
            deadline = time.monotonic() + 15.0
            alive = []
            while time.monotonic() < deadline and not alive:
                bus.spin_once(0.1)
                alive = bus.alive(keys.alive_all, timeout_s=0.3)
            assert alive == ["sw/shell/alive/mapper"]
            for _ in range(20):                       # answer the mapper's MissionSpec query if still pending
                bus.spin_once(0.05)
            mapper.send_signal(signal.SIGTERM)
            out, _ = mapper.communicate(timeout=10)
            bus.close()
        assert mapper.returncode == 0
        assert "caught up with mission 'shell' (method greedy, seed 7)" in out
        assert "received SIGTERM, shutting down" in out
        assert "mapper stopped: 0 messages published, 0 dropped, 0 of another run" in out
    finally:
        for proc in (mapper, router):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                proc.communicate(timeout=10)
    assert router.returncode == 0


def test_bad_endpoint_exits_2_with_one_line():
    proc = subprocess.run([sys.executable, "-m", "scoutworker.services.planner", "--connect", "tcp/nohost"],
                          capture_output=True, text=True, env=ENV, timeout=30)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "python -m scoutworker.services.planner: error: invalid --connect endpoint 'tcp/nohost': "
        "tcp address must be <host>:<port>"]


def test_scoutworker_run_router_rejects_bad_listen():
    proc = subprocess.run([sys.executable, "-m", "scoutworker", "run", "router", "--listen", "tcp/1.2.3.4:99999"],
                          capture_output=True, text=True, env=ENV, timeout=30)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1] == (
        "scoutworker run router: error: invalid --listen endpoint 'tcp/1.2.3.4:99999': port 99999 not in 0..65535")
