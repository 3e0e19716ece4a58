"""The secure profile (issue 10, item 4): TLS with mutual authentication and access control by certificate role.

A client without a certificate of the deployment's CA reads and writes nothing; a client with another role's
certificate cannot steer the scout; the mission itself runs as in process, on one machine and across a base and
a robot router.
"""

from __future__ import annotations

import io
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from scoutworker.cli.services import run_zenoh_mission
from scoutworker.launch.launcher import Launcher
from scoutworker.launch.manifest import load_manifest, load_peers
from scoutworker.launch.security import access_control, make_certificates
from scoutworker.mission import run_mission
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MissionStatus, ScoutGoal
from scoutworker.protocol.session import ConfigError, free_tcp_endpoint, make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # TLS Zenoh routers and whole missions

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
SCENARIO = Path(__file__).resolve().parents[2] / "sim" / "scenarios" / "single_passage.yaml"
FIELDS = ("status", "termination", "scout_distance_m", "iterations", "route_length_m", "route", "unresolved")


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    make_certificates(d)
    return d


@pytest.fixture(scope="module")
def reference():
    return run_mission(load_scenario(SCENARIO), seed=0).result


def _tls_endpoint() -> str:
    return free_tcp_endpoint().replace("tcp/", "tls/")


def _session(endpoint: str, certs: Path | None, identity: str | None, **kwargs) -> zenoh.Session:
    return zenoh.open(make_config(mode="client", connect=[endpoint], certs=certs, identity=identity, **kwargs))


def _mission(launcher: Launcher, endpoint: str, certs: Path, mission: str, during=None) -> dict:
    """Run single_passage through ``launcher``'s processes as the operator; ``during(status)`` on each status."""
    with launcher, _session(endpoint, certs, "operator") as session:
        bus = ZenohBus(session)
        try:
            return run_zenoh_mission(bus, load_scenario(SCENARIO), mission=mission, on_status=during, wait_s=30.0,
                                     timeout_s=120.0, stall_s=30.0)
        finally:
            bus.close()


def test_a_mission_on_the_secure_profile_ends_as_in_process(certs, reference, tmp_path):
    """With the live Foxglove server beside it (`--foxglove`): under its own role it draws the mission."""
    import re
    import socket
    endpoint = _tls_endpoint()
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    out = io.StringIO()
    launcher = Launcher(load_manifest(DEPLOY / "secure-local.yaml"), endpoint=endpoint, mission="secure",
                        output=out, state_dir=tmp_path, certs=certs, foxglove=("127.0.0.1", port))
    assert "foxglove" in launcher.names
    got = _mission(launcher, endpoint, certs, "secure")
    for field in FIELDS:
        assert got[field] == reference[field], field
    stopped = [ln for ln in out.getvalue().splitlines() if ln.startswith("[foxglove]") and "foxglove stopped" in ln]
    assert stopped, out.getvalue()[-3000:]
    written = {topic: int(n) for topic, n in re.findall(r"(/[\w/]+) (\d+)", stopped[-1])}
    # what streams through the mission (the final route may reach it after the launch stops it)
    assert written["/map"] > 0 and written["/scan"] > 0 and written["/scout/graph"] > 0, stopped[-1]


def _attacker(endpoint: str, certs: Path | None, identity: str | None, mission: str, seen: list, sent: list,
              stop) -> None:
    """As measured at 1715895: goals of the iteration under way (a path of the attacker's choosing) and "the
    mission finished", every 50 ms, whatever it can read (scans or scout graphs tell it the iteration and the
    run, which it copies: the run id tells runs apart, it is no credential)."""
    keys = MissionKeys(mission)
    with _session(endpoint, certs, identity) as session:
        bus = ZenohBus(session)
        bus.subscribe(keys.scan, lambda key, scan: seen.append((scan.seq, scan.pose[:2], scan.run)))
        bus.subscribe(keys.scout_graph, lambda key, graph: seen.append((graph.seq, graph.scout_pose[:2], graph.run)))
        while not stop.is_set():
            bus.spin_once(0.05)
            seq, (x, y), run = seen[-1] if seen else (0, (4.0, 14.0), "")
            for k in (seq, seq + 1):
                path = np.array([[x, y, 0.0], [x + 1.0, y, 0.0]])
                bus.publish(keys.scout_goal, ScoutGoal(mission=mission, stamp_ns=1, run=run, seq=k, node_id=0,
                                                       path=path))
            bus.publish(keys.status, MissionStatus(
                mission=mission, stamp_ns=1, run=run, seq=seq, phase=1, state="finished", reason="validated",
                error_code=0, error_msg="", coverage=1.0, scout_distance_m=0.0, phase1_distance_m=0.0,
                iterations=0, decision_ms=0.0, scout_path=np.zeros((0, 2))))
            sent.append(seq)
        bus.close()


@pytest.mark.parametrize("role", ["recorder", "foxglove", "validator"])
def test_a_client_with_another_role_cannot_steer_the_scout(certs, reference, tmp_path, role):
    """The recorder and the Foxglove server read every key and the validator is a mission service; none may put a
    goal or a status."""
    endpoint = _tls_endpoint()
    launcher = Launcher(load_manifest(DEPLOY / "secure-local.yaml"), endpoint=endpoint, mission="steer",
                        output=io.StringIO(), state_dir=tmp_path, certs=certs)
    seen, sent, stop = [], [], threading.Event()
    started = []

    def during(status) -> None:
        if not started:                                       # the router listens by now
            started.append(threading.Thread(target=_attacker, args=(endpoint, certs, role, "steer", seen, sent,
                                                                    stop), daemon=True))
            started[0].start()

    try:
        got = _mission(launcher, endpoint, certs, "steer", during)
    finally:
        stop.set()
        if started:
            started[0].join(timeout=10.0)
    assert len(seen) >= 5 and len(sent) >= 5                  # it did read the mission, and tried to steer it
    for field in FIELDS:
        assert got[field] == reference[field], field


def test_a_client_without_a_certificate_of_the_ca_cannot_connect(certs, tmp_path):
    endpoint = _tls_endpoint()
    other = tmp_path / "other-ca"
    make_certificates(other, roles=["planner"])                 # a certificate of the right name, another CA
    launcher = Launcher(load_manifest(DEPLOY / "secure-local.yaml"), endpoint=endpoint, mission="anon",
                        output=io.StringIO(), state_dir=tmp_path, certs=certs)
    with launcher:
        assert _session(endpoint, certs, "operator").close() is None       # the deployment's own: connects
        plain = endpoint.replace("tls/", "tcp/")
        for attempt in (lambda: zenoh.open(make_config(mode="client", connect=[plain])),    # no TLS at all
                        lambda: _session(endpoint, other, "planner")):                      # another CA
            t0 = time.monotonic()
            with pytest.raises(zenoh.ZError):
                attempt()
            assert time.monotonic() - t0 < 30.0
        conf = make_config(mode="client", connect=[endpoint])             # TLS, but no client certificate
        conf.insert_json5("transport/link/tls/root_ca_certificate", f'"{certs / "ca.pem"}"')
        with pytest.raises(zenoh.ZError):
            zenoh.open(conf)


def test_certs_without_an_identity_or_a_missing_file_are_one_line_errors(certs, tmp_path):
    with pytest.raises(ConfigError, match="--certs needs --identity"):
        make_config(mode="client", connect=["tls/127.0.0.1:7447"], certs=certs)
    with pytest.raises(ConfigError, match=r"no nobody\.pem in .*scoutworker certs"):
        make_config(mode="client", connect=["tls/127.0.0.1:7447"], certs=certs, identity="nobody")


def _allowed(acl: dict, role: str, message: str, flow: str, key: str) -> bool:
    """Whether ``acl`` lets ``role`` do ``message`` on the concrete ``key`` (rules by single-chunk * only)."""
    import re
    ids = {r for p in acl["policies"] if role in p["subjects"] for r in p["rules"]}
    for rule in acl["rules"]:
        if rule["id"] in ids and message in rule["messages"] and flow in rule["flows"]:
            for expr in rule["key_exprs"]:
                pattern = "^" + re.escape(expr).replace(r"\*\*", ".*").replace(r"\*", "[^/]+") + "$"
                if re.match(pattern, key):
                    return True
    return False


def test_the_access_control_allows_each_role_only_what_its_manifest_lists():
    local = load_manifest(DEPLOY / "secure-local.yaml")
    acl = access_control(local)
    assert acl["default_permission"] == "deny"
    roles = {s["id"] for s in acl["subjects"]}
    assert roles == {"bridge", "mapper", "planner", "validator", "recorder", "foxglove", "operator"}
    put = {role for role in roles if _allowed(acl, role, "put", "ingress", "sw/m/scout/goal")}
    assert put == {"planner"}
    assert {role for role in roles if _allowed(acl, role, "put", "ingress", "sw/m/mission")} == {"operator"}
    assert {role for role in roles if _allowed(acl, role, "put", "ingress", "sw/m/mission/status")} == {"planner"}
    assert not any(_allowed(acl, "recorder", "put", "ingress", f"sw/m/{k}") for k in ("scout/goal", "x", "mission"))
    assert _allowed(acl, "recorder", "put", "egress", "sw/m/scout/scan")      # it reads everything
    # the live Foxglove server reads everything, asks for the mission and the whole map, and writes nothing
    assert not any(_allowed(acl, "foxglove", "put", "ingress", f"sw/m/{k}") for k in ("scout/goal", "x", "mission"))
    assert _allowed(acl, "foxglove", "put", "egress", "sw/m/scout/graph")
    assert all(_allowed(acl, "foxglove", "query", "ingress", f"sw/m/{k}") for k in ("mission", "map/snapshot"))
    assert not _allowed(acl, "foxglove", "declare_queryable", "ingress", "sw/m/map/snapshot")
    assert _allowed(acl, "bridge", "liveliness_token", "ingress", "sw/m/alive/bridge")
    assert not _allowed(acl, "bridge", "liveliness_token", "ingress", "sw/m/alive/planner")
    # each announces the protocol version it speaks, any version, under its own name only; the operator reads them
    assert _allowed(acl, "bridge", "liveliness_token", "ingress", "sw/m/protocol/2/bridge")
    assert _allowed(acl, "bridge", "liveliness_token", "ingress", "sw/m/protocol/3/bridge")
    assert not _allowed(acl, "bridge", "liveliness_token", "ingress", "sw/m/protocol/2/planner")
    assert _allowed(acl, "operator", "liveliness_query", "ingress", "sw/m/protocol/2/bridge")
    assert _allowed(acl, "bridge", "liveliness_query", "ingress", "sw/m/protocol/2/planner")   # its check
    assert not _allowed(acl, "bridge", "liveliness_query", "ingress", "sw/m/alive/planner")
    assert _allowed(acl, "operator", "liveliness_token", "egress", "sw/m/protocol/3/validator")


def test_each_router_of_the_robot_and_base_profile_grants_the_other_router_what_is_behind_it():
    base, robot = load_manifest(DEPLOY / "secure-base.yaml"), load_manifest(DEPLOY / "secure-robot.yaml")
    assert [p.name for p in load_peers(base)] == ["secure-robot"] and [p.name for p in load_peers(robot)] == [
        "secure-base"]
    on_base, on_robot = access_control(base, load_peers(base)), access_control(robot, load_peers(robot))
    assert {s["id"] for s in on_base["subjects"]} == {"validator", "recorder", "foxglove", "operator", "router-robot"}
    assert {s["id"] for s in on_robot["subjects"]} == {"bridge", "mapper", "planner", "router-base"}
    assert _allowed(on_base, "router-robot", "put", "ingress", "sw/m/scout/goal")        # the planner's, behind it
    assert not _allowed(on_base, "router-robot", "put", "ingress", "sw/m/mission")
    assert _allowed(on_robot, "router-base", "put", "ingress", "sw/m/mission")           # the operator's
    assert not _allowed(on_robot, "router-base", "put", "ingress", "sw/m/scout/goal")
    assert base.zenoh["certs"] == robot.zenoh["certs"] == str(DEPLOY / "certs")


def test_a_mission_across_a_secure_base_and_robot_ends_as_in_process(certs, reference, tmp_path):
    """Two routers on this machine, the robot's linked to the base's over TLS with the router-robot certificate."""
    base_at, robot_at = _tls_endpoint(), _tls_endpoint()
    out = io.StringIO()
    base = Launcher(load_manifest(DEPLOY / "secure-base.yaml"), endpoint=base_at, mission="split", output=out,
                    state_dir=tmp_path / "base", certs=certs)
    robot = Launcher(load_manifest(DEPLOY / "secure-robot.yaml"), endpoint=robot_at, mission="split", output=out,
                     state_dir=tmp_path / "robot", certs=certs, uplink=base_at)
    with robot:
        got = _mission(base, base_at, certs, "split")
    for field in FIELDS:
        assert got[field] == reference[field], field
