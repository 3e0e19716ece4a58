"""Bad input: garbage on every key during a Zenoh mission is logged, counted and dropped; bad launch files exit 2."""

from __future__ import annotations

import io
import re
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zenoh

from scoutworker.cli import main
from scoutworker.cli.services import run_zenoh_mission
from scoutworker.launch.launcher import Launcher
from scoutworker.launch.manifest import load_manifest
from scoutworker.mission import run_mission
from scoutworker.protocol.codec import encode
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MapPatch
from scoutworker.protocol.session import free_tcp_endpoint, make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # Zenoh missions flooded with bad payloads

MISSION = "badinput"
KEYS = MissionKeys(MISSION)
DEPLOY_LOCAL = Path(__file__).resolve().parents[2] / "deploy" / "local.yaml"

# The four kinds of garbage, and the reason each one is dropped with (as the services log it).
_PATCH = msgpack.unpackb(encode(MapPatch(
    mission=MISSION, stamp_ns=1, seq=0, version=1, row0=0, col0=0, cells=np.zeros((4, 4), np.int8), rows=150,
    cols=250, resolution_m=0.2, origin_xy_m=(0.0, 0.0))))
GARBAGE = {
    # 0xc1 is the one byte msgpack never uses: the rest is random, the payload is never valid msgpack.
    "random bytes": (b"\xc1" + np.random.default_rng(7).bytes(63),
                     "payload: not valid msgpack (FormatError)"),
    "unknown type tag": (msgpack.packb({"_type": "sw.Teleport/2", "mission": MISSION, "stamp_ns": 1}),
                         "sw.Teleport/2: unknown message type"),
    "wrong schema version": (msgpack.packb({"_type": "sw.ScoutScan/3", "mission": MISSION, "stamp_ns": 1}),
                             "sw.ScoutScan/3: unsupported version (this build reads sw.ScoutScan/2 and version 1)"),
    "window exceeds the grid": (msgpack.packb(dict(_PATCH, row0=148)),
                                "sw.MapPatch/2: field 'cells': window at (148, 0) of shape (4, 4) exceeds grid "
                                "shape (150, 250)"),
}
KINDS = list(GARBAGE)
#: Key -> the garbage kind sent first on it. A bus logs one decode warning per key per
#: DECODE_WARNING_PERIOD_S (and counts the rest), so rotating the order shows every reason in the logs.
#: The keys in their order, the graph snapshot (a queryable no service subscribes to) last, so the window garbage
#: (dropped with a patch's reason) still comes first only on keys no mission service hears.
FIRST_KIND = {key: KINDS[i % len(KINDS)] for i, key in enumerate(
    [k for k in KEYS.typed() if k != KEYS.scout_graph_snapshot] + [KEYS.scout_graph_snapshot])}
#: What each mission service subscribes to: its manifest block, less the snapshots (only ever queried).
SUBSCRIBED = {service: [f"{KEYS.prefix}/{suffix}" for suffix in spec.subscribes
                        if suffix not in ("map/snapshot", "scout/graph/snapshot")]
              for service, spec in load_manifest(DEPLOY_LOCAL).processes.items()
              if spec.subscribes and not spec.optional}      # the optional Foxglove server is not launched here
_STOPPED = re.compile(r"^\[(\w+)\] .* (\w+) stopped: (\d+) messages published, (\d+) dropped, "
                      r"(\d+) of another run$", re.M)


free_endpoint = free_tcp_endpoint


def test_garbage_payloads_decode_to_the_documented_reasons():
    from scoutworker.protocol.codec import decode
    from scoutworker.protocol.errors import DecodeError
    for payload, reason in GARBAGE.values():
        with pytest.raises(DecodeError) as err:
            decode(payload)
        assert str(err.value) == reason


def _mission_with(payloads: dict[str, list[bytes]], scenario, timeout_s: float = 60.0):
    """Run the mission over Zenoh (deploy/local.yaml) and, at its first MissionStatus, put ``payloads`` on their
    keys in order. Returns (result, the services' logs, the operator's dropped counts, payloads sent)."""
    endpoint = free_endpoint()
    out = io.StringIO()
    launcher = Launcher(load_manifest(DEPLOY_LOCAL), endpoint=endpoint, mission=MISSION, output=out)
    sent = []
    with launcher, zenoh.open(make_config(mode="client", connect=[endpoint])) as session:
        publishers = {key: session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                                     reliability=zenoh.Reliability.RELIABLE)
                      for key in payloads}
        bus = ZenohBus(session)

        def inject(status) -> None:                    # on the first MissionStatus: mid-mission
            if sent:
                return
            for key, publisher in publishers.items():
                for payload in payloads[key]:
                    publisher.put(payload)
                    sent.append(key)

        try:
            result = run_zenoh_mission(bus, scenario, mission=MISSION, on_status=inject, wait_s=20.0,
                                       timeout_s=timeout_s)
        finally:
            bus.close()
            for publisher in publishers.values():
                publisher.undeclare()
    return result, out.getvalue(), dict(bus.stats.dropped), len(sent)


def test_garbage_on_every_key_during_a_mission_is_dropped_and_the_mission_completes(scenario_path):
    scenario = load_scenario(scenario_path("single_passage"))
    expected = run_mission(scenario, method="ours", seed=0).result
    rotated = {key: KINDS[KINDS.index(FIRST_KIND[key]):] + KINDS[:KINDS.index(FIRST_KIND[key])]
               for key in KEYS.typed()}
    result, logs, operator_dropped, sent = _mission_with(
        {key: [GARBAGE[kind][0] for kind in kinds] for key, kinds in rotated.items()}, scenario)
    assert sent == 4 * len(KEYS.typed())
    result.pop("timing_ms")
    expected.pop("timing_ms")
    assert result == expected, logs[-3000:]

    # Every service kept running to the end, and dropped exactly the garbage sent to its keys.
    stopped = {m[0]: int(m[3]) for m in _STOPPED.findall(logs) if m[0] == m[1]}
    assert stopped == {service: 4 * len(keys) for service, keys in SUBSCRIBED.items()}, logs[-3000:]
    # ... logging the key and the reason (the first garbage on each key; the rest are counted).
    for service, keys in SUBSCRIBED.items():
        for key in keys:
            line = (f"[WARNING] [scoutworker.protocol.zenoh_bus]: dropping message on {key}: "
                    f"{GARBAGE[FIRST_KIND[key]][1]}")
            assert any(ln.startswith(f"[{service}] ") and ln.endswith(line) for ln in logs.splitlines()), \
                f"{service} did not log: {line}"
    # The operator's own collector dropped the garbage on the four keys it listens to.
    assert operator_dropped == {key: 4 for key in (KEYS.status, KEYS.worker_route, KEYS.scout_graph,
                                                   KEYS.worker_components)}


def _launch(tmp_path, capsys, manifest: str, config: str | None = None, *flags: str) -> list[str]:
    path = tmp_path / "m.yaml"
    path.write_text(manifest)
    if config is not None:
        (tmp_path / "z.json5").write_text(config)
    assert main(["launch", str(path), *flags]) == 2
    return capsys.readouterr().err.strip().splitlines()


GOOD = "zenoh: {config: z.json5}\nprocesses:\n  router: {host: base}\n"


def test_launch_of_a_manifest_that_does_not_parse_exits_2(tmp_path, capsys):
    err = _launch(tmp_path, capsys, "processes: {router: [\n")
    assert err == [f"scoutworker: {tmp_path / 'm.yaml'}: not valid YAML at line 2, column 1: "
                   "expected the node content, but found '<stream end>'"]


def test_launch_of_a_manifest_naming_an_unknown_service_exits_2(tmp_path, capsys):
    err = _launch(tmp_path, capsys, "processes: {teleporter: {host: robot}}\n")
    assert err == [f"scoutworker: {tmp_path / 'm.yaml'}: unknown service 'teleporter' "
                   "(one of router, bridge, mapper, planner, validator, recorder, foxglove)"]


def test_launch_with_a_zenoh_config_that_does_not_parse_exits_2(tmp_path, capsys):
    err = _launch(tmp_path, capsys, GOOD, "{ mode: 'client', connect: { endpoints: [ }\n")
    assert len(err) == 1
    assert err[0].startswith(f"scoutworker: cannot parse zenoh config {tmp_path / 'z.json5'}: ")


def test_launch_with_a_missing_zenoh_config_exits_2(tmp_path, capsys):
    err = _launch(tmp_path, capsys, GOOD)
    assert err == [f"scoutworker: zenoh config file not found: {tmp_path / 'z.json5'}"]


def test_launch_with_a_bad_listen_endpoint_exits_2(tmp_path, capsys):
    err = _launch(tmp_path, capsys, GOOD, "{}", "--listen", "tcp/localhost")
    assert err == ["scoutworker: invalid --listen endpoint 'tcp/localhost': tcp address must be <host>:<port>"]


def test_launch_of_the_robot_with_a_bad_connect_endpoint_exits_2(capsys):
    assert main(["launch", str(DEPLOY_LOCAL.with_name("robot.yaml")), "--connect", "tcp/base"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "scoutworker: invalid --connect endpoint 'tcp/base': tcp address must be <host>:<port>"]


def test_launch_with_foxglove_needs_a_port_and_a_manifest_that_has_the_server(tmp_path, capsys):
    (tmp_path / "m.yaml").write_text(GOOD)
    with pytest.raises(SystemExit) as exit_:
        main(["launch", str(tmp_path / "m.yaml"), "--foxglove", "localhost:http"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "scoutworker launch: error: argument --foxglove: expected [HOST:]PORT with a port in 1..65535, "
        "got 'localhost:http'")
    err = _launch(tmp_path, capsys, GOOD, "{}", "--foxglove", "8765")
    assert err == ["scoutworker: --foxglove: m has no foxglove process (deploy/local.yaml and deploy/base.yaml "
                   "have one)"]
    assert main(["launch", str(DEPLOY_LOCAL), "--hosts", "robot", "--foxglove", "8765"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "scoutworker: --foxglove: the foxglove process runs on base, which --hosts robot leaves out"]
    from scoutworker.cli.launch import foxglove_address
    assert foxglove_address("[::1]:8765") == ("::1", 8765) and foxglove_address("8765") == ("127.0.0.1", 8765)


FLOOD_PER_KEY = 10_000


def _flood(rng: np.random.Generator, tag: str, n: int) -> list[bytes]:
    """``n`` random payloads for a key whose type tag is ``tag``: random bytes, and msgpack maps with the right
    tag and random fields (each refused by the decoder for a different reason)."""
    out = []
    for i in range(n):
        if i % 2:
            out.append(rng.bytes(int(rng.integers(1, 200))))
        else:
            junk = {"_type": tag, "mission": MISSION, "stamp_ns": int(rng.integers(0, 2**62))}
            for k in range(int(rng.integers(0, 6))):
                junk[f"f{k}"] = [None, int(rng.integers(-9, 9)), float(rng.normal()), "x" * int(rng.integers(0, 9)),
                                 rng.bytes(8), [1, 2], {"a": 1}][int(rng.integers(0, 7))]
            out.append(msgpack.packb(junk))
    return out


def test_a_flood_of_random_messages_on_every_key_leaves_the_result_unchanged(scenario_path):
    """10 000 random payloads on every key of the mission, sent at its start, change nothing: every service drops
    them (counted) and the mission ends with the in-process result."""
    from scoutworker.protocol.keys import message_type_for
    scenario = load_scenario(scenario_path("single_passage"))
    expected = run_mission(scenario, method="ours", seed=0).result
    rng = np.random.default_rng(11)
    floods = {key: _flood(rng, message_type_for(key).TYPE, FLOOD_PER_KEY) for key in KEYS.typed()}
    result, logs, _, sent = _mission_with(floods, scenario, timeout_s=120.0)
    assert sent == FLOOD_PER_KEY * len(KEYS.typed())
    result.pop("timing_ms")
    expected.pop("timing_ms")
    assert result == expected, logs[-3000:]
    stopped = {m[0]: int(m[3]) for m in _STOPPED.findall(logs) if m[0] == m[1]}
    assert stopped == {service: FLOOD_PER_KEY * len(keys) for service, keys in SUBSCRIBED.items()}, logs[-3000:]
