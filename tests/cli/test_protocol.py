"""The protocol version is checked when services meet (issue 11): every service announces the version it speaks,
the operator refuses a mission whose services speak another one, in one line and exit 7, before publishing it,
and a service that comes up beside a peer of another version says so in one line."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import PROTOCOL_VERSION
from scoutworker.protocol.session import ROUTER_ENV, free_tcp_endpoint, make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.services.exit_codes import EXIT_PROTOCOL_MISMATCH, EXIT_STALLED

pytestmark = pytest.mark.slow                  # a router and services in subprocesses

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "sim" / "scenarios" / "single_passage.yaml"
CLI = [sys.executable, "-m", "scoutworker"]
K = MissionKeys("default")
NEWER = PROTOCOL_VERSION + 1


@pytest.fixture
def router():
    endpoint = free_tcp_endpoint()
    env = dict(os.environ, PYTHONUNBUFFERED="1", **{ROUTER_ENV: endpoint})
    proc = subprocess.Popen([*CLI, "run", "router"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 20
    while True:                                                     # until the router takes a connection
        try:
            ZenohBus.open(make_config(mode="client", connect=[endpoint])).close()
            break
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    yield endpoint, env
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=20)


def _peers(endpoint: str, versions: dict[str, int | None]) -> ZenohBus:
    """A session holding the tokens of services of a release that speaks ``versions[name]`` (None: announces none,
    as a release before the announcement)."""
    bus = ZenohBus.open(make_config(mode="client", connect=[endpoint]))
    for name, version in versions.items():
        bus.declare_token(K.alive(name))
        if version is not None:
            bus.declare_token(K.protocol(name, version))
    time.sleep(0.5)
    return bus


def test_the_operator_refuses_services_of_another_protocol_in_one_line_before_the_mission(router):
    endpoint, env = router
    peers = _peers(endpoint, {"bridge": PROTOCOL_VERSION, "mapper": PROTOCOL_VERSION, "planner": PROTOCOL_VERSION,
                              "validator": NEWER})
    seen = ZenohBus.open(make_config(mode="client", connect=[endpoint]))
    heard: list[str] = []
    seen.subscribe_raw(K.mission, lambda key, data, stamp_ns: heard.append(key))
    try:
        proc = subprocess.run([*CLI, "mission", "start", str(SCENARIO), "--quiet", "--wait", "10"], env=env,
                              capture_output=True, text=True, timeout=60)
        time.sleep(0.3)
        for _ in range(5):
            seen.spin_once(0.05)
    finally:
        peers.close()
        seen.close()
    assert proc.returncode == EXIT_PROTOCOL_MISMATCH, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"scoutworker: protocol versions differ: validator speaks {NEWER}, this scoutworker")
    assert f"speaks {PROTOCOL_VERSION}; install one release on robot and base" in lines[0]
    assert heard == []                                                  # the mission was never published


def test_a_service_beside_a_peer_of_another_protocol_says_so_once(router):
    endpoint, env = router
    peers = _peers(endpoint, {"validator": NEWER})
    try:
        planner = subprocess.Popen([*CLI, "run", "planner"], env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + 20
        tokens: list[str] = []
        while time.monotonic() < deadline and K.protocol("planner") not in tokens:
            tokens = peers.alive(K.protocol_all, timeout_s=0.5)
        time.sleep(0.5)
        planner.send_signal(signal.SIGINT)
        log = planner.communicate(timeout=20)[0]
    finally:
        peers.close()
    assert K.protocol("planner") in tokens                              # it announces its own version
    said = [line for line in log.splitlines() if "speaks protocol" in line]
    assert len(said) == 1 and " ERROR " in said[0], log
    assert f"validator speaks protocol {NEWER}, this planner speaks {PROTOCOL_VERSION}" in said[0]


def test_a_service_that_announces_no_version_is_a_warning_not_a_refusal(router):
    """A release before the announcement: alive but silent about its version. The operator names it in one
    warning and goes on (its payloads are still checked one by one); here the mission then lacks real services,
    so it ends on the stall limit."""
    endpoint, env = router
    peers = _peers(endpoint, {"bridge": None, "mapper": PROTOCOL_VERSION, "planner": PROTOCOL_VERSION,
                              "validator": PROTOCOL_VERSION})
    try:
        proc = subprocess.run([*CLI, "mission", "start", str(SCENARIO), "--quiet", "--wait", "10", "--stall", "2",
                               "--timeout", "20"], env=env, capture_output=True, text=True, timeout=60)
    finally:
        peers.close()
    assert proc.returncode == EXIT_STALLED, proc.stderr
    assert "bridge announced no protocol version" in proc.stderr
