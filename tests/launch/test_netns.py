"""Robot and base station in two network namespaces joined by a veth pair: the mission crosses the link.

Needs root and iproute2 (``ip netns``); skipped otherwise. The namespaces are made by ``scoutworker.launch.netns`` and
always removed, with every process left in them, by the fixture.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scoutworker.launch.netns import (
    NetnsError,
    NetnsPair,
    alive_in,
    modules_in,
    skip_reason,
    wait_alive,
    wait_for_iteration,
)
from scoutworker.launch.netns import netns_pair as make_netns_pair
from scoutworker.mission import run_mission
from scoutworker.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
SCENARIO = ROOT / "sim" / "scenarios" / "single_passage.yaml"
ROUTER_PORT = 7447                      # base.yaml's default listen port; free in a fresh namespace
STOP_TIMEOUT_S = 10.0                   # the launcher's grace: 5 s for the services, 5 s for the router
MCAP_MAGIC = b"\x89MCAP0\r\n"
LEASE_MS = 3000                         # Zenoh's lease in the link-cut test (its default: 10 s)
CUT_S = 8.0                             # how long the link is down there

pytestmark = [pytest.mark.skipif(skip_reason() is not None, reason=skip_reason() or ""),
              pytest.mark.slow]                  # network namespaces, Zenoh routers and whole missions


@pytest.fixture
def netns_pair():
    ctx = make_netns_pair()
    try:
        pair = ctx.__enter__()
    except NetnsError as exc:
        pytest.skip(f"cannot create network namespaces here: {exc}")
    try:
        yield pair
    finally:
        ctx.__exit__(None, None, None)


ENV = dict(os.environ, PYTHONUNBUFFERED="1")
CLI = [sys.executable, "-m", "scoutworker"]


def _launch(pair: NetnsPair, ns: str, *argv: str) -> subprocess.Popen:
    """``scoutworker launch ARGV`` inside namespace ``ns``, its output piped."""
    return subprocess.Popen(pair.exec(ns, *CLI, "launch", *argv), cwd=ROOT, env=ENV, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _stop(proc: subprocess.Popen) -> str:
    """SIGINT a launcher, wait for it, return its output."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out


def _result(operator, path: Path, expected: dict, logs: str) -> dict:
    """The operator's result, checked to be ``expected`` (timing aside)."""
    assert operator.returncode == 0, logs
    got = json.loads(path.read_text())
    got.pop("timing_ms")
    expected = dict(expected)
    expected.pop("timing_ms")
    assert got == expected, logs
    return got


def test_mission_across_robot_and_base_namespaces(netns_pair, tmp_path):
    pair = netns_pair
    path = SCENARIO
    expected = run_mission(load_scenario(path), method="ours", seed=0).result
    base_endpoint = f"tcp/{pair.base_ip}:{ROUTER_PORT}"
    recording, result = tmp_path / "session.mcap", tmp_path / "out.json"

    # The base uses base.yaml's defaults (router on tcp/0.0.0.0:7447); the robot is told where the base is.
    base = _launch(pair, pair.base, str(DEPLOY / "base.yaml"), "--record", str(recording))
    robot = _launch(pair, pair.robot, str(DEPLOY / "robot.yaml"), "--connect", base_endpoint)
    base_out = robot_out = ""
    try:
        operator = subprocess.run(
            # The base's own config: a client of the local router, waiting for it to come up.
            pair.exec(pair.base, *CLI, "start", str(path), "--config", str(DEPLOY / "zenoh-base.json5"),
                      "--mode", "client", "--result", str(result), "--quiet", "--wait", "15", "--timeout", "30"),
            cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=50)
        # While everything still runs: which namespace holds which service, and which tokens are alive.
        base_modules, robot_modules = modules_in(pair.base), modules_in(pair.robot)
        alive = alive_in(pair, pair.robot, base_endpoint)
    finally:
        robot_out, base_out = _stop(robot), _stop(base)
    logs = f"--- operator\n{operator.stderr[-2000:]}\n--- base\n{base_out[-3000:]}\n--- robot\n{robot_out[-3000:]}"
    got = _result(operator, result, expected, logs)
    assert got["status"] == "validated"

    svc = {name: f"scoutworker.services.{name}"
           for name in ("router", "bridge", "mapper", "planner", "validator", "recorder")}
    assert {svc["router"], svc["validator"], svc["recorder"]} <= base_modules
    assert base_modules.isdisjoint({svc["bridge"], svc["mapper"], svc["planner"]})
    assert {svc["router"], svc["bridge"], svc["mapper"], svc["planner"]} <= robot_modules
    assert robot_modules.isdisjoint({svc["validator"], svc["recorder"]})
    assert alive == [f"sw/default/alive/{s}" for s in ("bridge", "mapper", "planner", "recorder", "validator")]

    assert recording.read_bytes()[:len(MCAP_MAGIC)] == MCAP_MAGIC
    for service in ("router", "validator", "recorder"):
        assert f"[{service}] " in base_out
    for service in ("router", "bridge", "mapper", "planner"):
        assert f"[{service}] " in robot_out


def _short_lease(tmp_path: Path) -> Path:
    """A copy of deploy/ whose robot and base sessions have Zenoh's lease at ``LEASE_MS``: a cut longer than the
    lease, the case under test, then takes seconds, not tens of them."""
    deploy = tmp_path / "deploy"
    shutil.copytree(DEPLOY, deploy)
    for name in ("zenoh-base.json5", "zenoh-robot.json5"):
        f = deploy / name
        text = f.read_text()
        lease = f"transport: {{ link: {{ tx: {{ lease: {LEASE_MS} }} }}, unicast:"
        shorter = text.replace("transport: { unicast:", lease)
        assert shorter != text, f"{name}: no transport block to put the lease in"
        f.write_text(shorter)
    return deploy


def test_a_long_link_cut_mid_mission_is_survived_with_the_same_result(netns_pair, tmp_path):
    """The link between robot and base goes down for 8 s, over twice Zenoh's lease (3 s here, so that a cut
    longer than the lease takes seconds; a 15 s cut used to hang it for good at the default 10 s lease), while the
    mission runs. The robot's loop runs on the robot's own router meanwhile; the planner asks the validator again
    until the link is back, and the mission ends as if never cut."""
    pair = netns_pair
    path = ROOT / "sim" / "scenarios" / "double_passage.yaml"
    expected = run_mission(load_scenario(path), method="ours", seed=0).result
    base_endpoint = f"tcp/{pair.base_ip}:{ROUTER_PORT}"
    result = tmp_path / "out.json"
    deploy = _short_lease(tmp_path)

    base = _launch(pair, pair.base, str(deploy / "base.yaml"))
    robot = _launch(pair, pair.robot, str(deploy / "robot.yaml"), "--connect", base_endpoint)
    base_out = robot_out = ""
    try:
        local = f"tcp/127.0.0.1:{ROUTER_PORT}"
        assert wait_alive(pair, pair.base, local, ("bridge", "mapper", "planner", "validator"), 30.0), \
            "services not all alive after 30 s"
        operator = subprocess.Popen(
            pair.exec(pair.base, *CLI, "start", str(path), "--config", str(deploy / "zenoh-base.json5"),
                      "--mode", "client", "--result", str(result), "--quiet", "--wait", "15", "--timeout", "120"),
            cwd=ROOT, env=ENV, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        assert wait_for_iteration(pair, pair.base, local, 2, 30.0)      # iteration 2 reported: mid-mission
        assert operator.poll() is None, "the mission ended before the cut"
        pair.link(up=False)
        cut = time.monotonic()
        time.sleep(LEASE_MS / 1000 + 1.5)
        seen_in_cut = alive_in(pair, pair.base, local)   # the robot's tokens, once the lease has run out
        time.sleep(max(0.0, CUT_S - (time.monotonic() - cut)))
        pair.link(up=True)
        out, err = operator.communicate(timeout=100)
    finally:
        robot_out, base_out = _stop(robot), _stop(base)
    logs = f"--- operator\n{err[-2000:]}\n--- base\n{base_out[-3000:]}\n--- robot\n{robot_out[-4000:]}"
    _result(operator, result, expected, logs)
    assert "asking again" in robot_out, logs          # the planner did wait for the validator across the cut
    robot_side = {f"sw/default/alive/{s}" for s in ("bridge", "mapper", "planner")}
    assert "sw/default/alive/validator" in seen_in_cut, (seen_in_cut, logs)   # the query did see the base's own
    assert not robot_side & set(seen_in_cut), (seen_in_cut, logs)    # the cut outlasted the lease: the base lost them
