"""Tests of scoutworker.protocol.zenoh_bus and scoutworker.protocol.session over real Zenoh sessions on loopback."""

from __future__ import annotations

import argparse
import logging
import threading
import time

import numpy as np
import pytest
import zenoh

from scoutworker.protocol.codec import ENCODING, encode
from scoutworker.protocol.errors import BusClosedError, KeyExprError
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MapPatch, MapSnapshot, MissionSpec, ScoutGoal
from scoutworker.protocol.session import (
    ConfigError,
    add_zenoh_arguments,
    config_from_args,
    free_tcp_endpoint,
    make_config,
)
from scoutworker.protocol.zenoh_bus import ZenohBus

pytestmark = pytest.mark.slow                  # Zenoh sessions

K = MissionKeys("zt")
STAMP_NS = 1_700_000_000_000_000_000


def free_port() -> int:
    return int(free_tcp_endpoint().rsplit(":", 1)[1])


@pytest.fixture
def pair():
    """Two peer buses, ``b`` connected to ``a`` over tcp loopback, multicast scouting off."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    a = ZenohBus.open(make_config(mode="peer", listen=[endpoint], connect=[]))
    b = ZenohBus.open(make_config(mode="peer", connect=[endpoint], listen=[]))
    deadline = time.monotonic() + 5.0
    while not b.session.info.peers_zid() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert b.session.info.peers_zid(), "sessions did not connect"
    yield a, b
    b.close()
    a.close()


def spin_until(bus: ZenohBus, done, timeout_s: float = 3.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        bus.spin_once(0.05)
    assert done(), "timed out waiting for delivery"


def goal(seq: int) -> ScoutGoal:
    return ScoutGoal(mission="zt", stamp_ns=STAMP_NS + seq, seq=seq, node_id=10 + seq,
                     path=np.array([[0.0, 0.0, 0.0], [1.0, float(seq), 0.5]]))


def big_patch() -> MapPatch:
    cells = np.zeros((300, 300), np.int8)  # 90 kB: larger than one Zenoh batch
    cells[::7, ::3] = 100
    cells[1::5] = -1
    return MapPatch(mission="zt", stamp_ns=STAMP_NS, seq=1, version=2, row0=0, col0=0,
                    cells=cells, rows=300, cols=300, resolution_m=0.05, origin_xy_m=(0.0, 0.0))


def test_publish_subscribe_round_trip_in_order(pair):
    a, b = pair
    got = []
    b.subscribe(K.all, lambda key, msg: got.append((key, msg)))
    assert a.wait_for_subscribers(K.scout_goal)
    assert a.wait_for_subscribers(K.map_patch)
    sent = [(K.scout_goal, goal(0)), (K.map_patch, big_patch()), (K.scout_goal, goal(1))]
    for key, msg in sent:
        a.publish(key, msg)
    spin_until(b, lambda: len(got) == 3)
    assert got == sent
    assert a.stats.published == {K.scout_goal: 2, K.map_patch: 1}
    assert a.stats.bytes == {K.scout_goal: len(encode(goal(0))) + len(encode(goal(1))),
                             K.map_patch: len(encode(big_patch()))}
    assert b.stats.delivered == {K.scout_goal: 2, K.map_patch: 1}
    assert b.stats.dropped == {}


def test_callbacks_run_on_the_spinning_thread(pair):
    a, b = pair
    threads = []
    b.subscribe(K.scout_goal, lambda key, msg: threads.append(threading.get_ident()))
    assert a.wait_for_subscribers(K.scout_goal)
    a.publish(K.scout_goal, goal(0))
    time.sleep(0.2)
    assert threads == []  # nothing runs until spin
    spin_until(b, lambda: len(threads) == 1)
    assert threads == [threading.get_ident()]


def test_garbage_payload_dropped_counted_and_warned_once(pair, caplog):
    a, b = pair
    got = []
    b.subscribe(K.scout_goal, lambda key, msg: got.append(msg))
    assert a.wait_for_subscribers(K.scout_goal)
    a.publish_raw(K.scout_goal, b"\xc1not msgpack")
    a.publish_raw(K.scout_goal, b"\xc1again")  # within the rate-limit period: not logged
    a.publish(K.scout_goal, goal(2))
    with caplog.at_level(logging.WARNING, logger="scoutworker.protocol.zenoh_bus"):
        spin_until(b, lambda: len(got) == 1)
    assert got == [goal(2)]
    assert b.stats.dropped == {K.scout_goal: 2}
    assert b.stats.delivered == {K.scout_goal: 1}
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert warnings == [f"dropping message on {K.scout_goal}: payload: not valid msgpack "
                        "(FormatError)"]


def test_raw_subscription_gets_bytes_and_receive_stamp(pair):
    a, b = pair
    got = []
    b.subscribe_raw(K.all, lambda key, data, stamp_ns: got.append((key, data, stamp_ns)))
    assert a.wait_for_subscribers(K.scan)
    before = time.time_ns()
    a.publish_raw(K.scan, b"\x01\x02 raw")
    spin_until(b, lambda: len(got) == 1)
    key, data, stamp_ns = got[0]
    assert (key, data) == (K.scan, b"\x01\x02 raw")
    assert before <= stamp_ns <= time.time_ns()
    assert b.stats.dropped == {}


def test_samples_use_msgpack_encoding(pair):
    a, b = pair
    encodings = []
    sub = b.session.declare_subscriber(K.scout_goal, lambda s: encodings.append(str(s.encoding)))
    assert a.wait_for_subscribers(K.scout_goal)
    a.publish(K.scout_goal, goal(0))
    deadline = time.monotonic() + 3.0
    while not encodings and time.monotonic() < deadline:
        time.sleep(0.01)
    sub.undeclare()
    assert encodings == [ENCODING]


def test_undeclared_subscription_discards_queued_samples(pair):
    a, b = pair
    got = []
    sub = b.subscribe(K.scout_goal, lambda key, msg: got.append(msg))
    assert a.wait_for_subscribers(K.scout_goal)
    a.publish(K.scout_goal, goal(0))
    deadline = time.monotonic() + 3.0
    while b.pending == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert b.pending == 1
    sub.undeclare()
    sub.undeclare()  # idempotent
    assert b.spin_once(0.0) == 0
    assert got == []


def test_queryable_answered_by_remote_spin(pair):
    a, b = pair
    spec = MissionSpec(mission="zt", stamp_ns=STAMP_NS, seed=3, method="nbv",
                       scout_start_index=0, scenario={"name": "corridor"})
    calls = []
    a.declare_queryable(K.mission, lambda: calls.append(threading.get_ident()) or spec)
    stop = threading.Event()

    def spin_a() -> None:
        while not stop.is_set():
            a.spin_once(0.02)

    spinner = threading.Thread(target=spin_a)
    spinner.start()
    try:
        deadline = time.monotonic() + 3.0
        reply = None
        while reply is None and time.monotonic() < deadline:  # until the declaration arrives
            reply = b.get(K.mission, timeout_s=1.0)
    finally:
        stop.set()
        spinner.join()
    assert reply == spec
    assert calls == [spinner.ident]  # the handler ran on a's spinning thread


def _spec() -> MissionSpec:
    return MissionSpec(mission="zt", stamp_ns=STAMP_NS, seed=3, method="nbv", scout_start_index=0,
                       scenario={"name": "corridor"})


def _snapshot(mission: str = "zt") -> MapSnapshot:
    return MapSnapshot(mission=mission, stamp_ns=STAMP_NS, version=4, cells=np.zeros((2, 3), np.int8),
                       resolution_m=0.2, origin_xy_m=(0.0, 0.0))


def test_get_answers_own_queryable_without_spinning(pair):
    a, _ = pair
    a.declare_queryable(K.map_snapshot, _snapshot)
    started = time.monotonic()
    assert a.get(K.map_snapshot, timeout_s=2.0) == _snapshot()
    assert time.monotonic() - started < 1.0


def test_a_reply_of_another_type_or_mission_is_dropped(pair):
    """Replies are checked as samples are: the type their key carries, the mission their key names."""
    a, _ = pair                                                          # own queryables: answered at once
    a.declare_queryable(K.map_snapshot, lambda: goal(5))
    assert a.get(K.map_snapshot, timeout_s=1.0) is None
    a.declare_queryable(K.mission, lambda: _snapshot())
    assert a.get(K.mission, timeout_s=1.0) is None
    c = MissionKeys("other")
    a.declare_queryable(c.map_snapshot, lambda: _snapshot("zt"))      # a snapshot of mission zt on other's key
    assert a.get(c.map_snapshot, timeout_s=1.0) is None
    assert a.stats.dropped == {K.map_snapshot: 1, K.mission: 1, c.map_snapshot: 1}


def test_get_without_reply_returns_none(pair):
    a, b = pair
    a.declare_queryable(K.mission, lambda: None)
    assert a.get(K.mission, timeout_s=0.5) is None  # handler declines: no reply
    assert b.get(K.status, timeout_s=0.5) is None  # nobody serves this key
    with pytest.raises(ValueError, match="timeout_s must be > 0"):
        b.get(K.status, timeout_s=0.0)


def test_samples_received_during_get_are_kept_for_spin(pair):
    a, b = pair
    got = []
    a.subscribe(K.scout_goal, lambda key, msg: got.append(msg))
    a.declare_queryable(K.mission, _spec)
    a.publish(K.scout_goal, goal(1))  # local delivery, queued before the query
    assert a.get(K.mission, timeout_s=2.0) == _spec()
    assert got == []
    spin_until(a, lambda: got == [goal(1)])


def test_get_from_a_callback_keeps_delivery_order(pair):
    a, _ = pair
    got, replies = [], []

    def on_goal(key, msg):
        got.append(msg.seq)
        if msg.seq == 0:
            replies.append(a.get(K.mission, timeout_s=2.0))

    a.subscribe(K.scout_goal, on_goal)
    a.declare_queryable(K.mission, _spec)
    for seq in range(4):
        a.publish(K.scout_goal, goal(seq))
    spin_until(a, lambda: len(got) == 4)
    assert got == [0, 1, 2, 3]
    assert replies == [_spec()]


def test_liveliness_token_visible_to_other_session(pair):
    a, b = pair
    token = a.declare_token(K.alive("mapper"))
    deadline = time.monotonic() + 3.0
    while b.alive(K.alive_all, timeout_s=0.5) != [K.alive("mapper")]:
        assert time.monotonic() < deadline, "token never became visible"
    token.undeclare()
    while b.alive(K.alive_all, timeout_s=0.5) != []:
        assert time.monotonic() < deadline + 3.0, "token never went away"


def test_closed_bus_refuses_work_and_close_is_idempotent(pair):
    a, _ = pair
    a.subscribe(K.all, lambda key, msg: None)
    a.close()
    a.close()
    with pytest.raises(BusClosedError):
        a.publish(K.scout_goal, goal(0))
    with pytest.raises(BusClosedError):
        a.spin_once()


def test_invalid_keys_rejected(pair):
    a, _ = pair
    with pytest.raises(KeyExprError, match="concrete key"):
        a.publish(K.all, goal(0))
    with pytest.raises(TypeError, match="protocol messages"):
        a.publish(K.scout_goal, {"seq": 1})


def test_spin_once_waits_at_most_timeout(pair):
    _, b = pair
    started = time.monotonic()
    assert b.spin_once(0.2) == 0
    assert 0.19 <= time.monotonic() - started < 1.0
    assert b.spin_once(0.0) == 0


# -- scoutworker.protocol.session -------------------------------------------------------------------


def parse(*argv: str) -> argparse.Namespace:
    return add_zenoh_arguments(argparse.ArgumentParser()).parse_args(list(argv))


def test_flags_map_onto_config():
    conf = config_from_args(parse("--mode", "client", "-e", "tcp/10.0.0.1:7447",
                                  "--connect", "tcp/10.0.0.2:7447", "-l", "tcp/0.0.0.0:0"))
    assert conf.get_json("mode") == '"client"'
    assert conf.get_json("connect/endpoints") == '["tcp/10.0.0.1:7447","tcp/10.0.0.2:7447"]'
    assert conf.get_json("listen/endpoints") == '["tcp/0.0.0.0:0"]'
    assert conf.get_json("scouting/multicast/enabled") == "false"


def test_multicast_scouting_off_unless_asked():
    assert parse().multicast_scouting is False
    assert parse("--no-multicast-scouting").multicast_scouting is False
    assert parse("--multicast-scouting").multicast_scouting is True
    assert config_from_args(parse("--multicast-scouting")).get_json(
        "scouting/multicast/enabled") == "true"


def test_shared_memory_off_unless_asked():
    # zenoh's own default is on; ours is off (its first uses delay a session's first 3 kB messages)
    assert zenoh.Config().get_json("transport/shared_memory/enabled") == "true"
    assert config_from_args(parse()).get_json("transport/shared_memory/enabled") == "false"
    assert config_from_args(parse("--no-shared-memory")).get_json("transport/shared_memory/enabled") == "false"
    assert config_from_args(parse("--shared-memory")).get_json("transport/shared_memory/enabled") == "true"


@pytest.mark.parametrize("flag, endpoint, message", [
    ("--connect", "localhost", "invalid --connect endpoint 'localhost': expected "
     "<protocol>/<address>[?<metadata>][#<config>], e.g. tcp/127.0.0.1:7447"),
    ("--connect", "tcp/127.0.0.1", "invalid --connect endpoint 'tcp/127.0.0.1': tcp address "
     "must be <host>:<port>"),
    ("--listen", "udp/127.0.0.1:70000", "invalid --listen endpoint 'udp/127.0.0.1:70000': "
     "port 70000 not in 0..65535"),
    ("--connect", "tcp/127.0.0.1:0", "invalid --connect endpoint 'tcp/127.0.0.1:0': port 0 "
     "not in 1..65535"),
])
def test_bad_endpoint_is_a_config_error(flag, endpoint, message):
    with pytest.raises(ConfigError) as info:
        config_from_args(parse(flag, endpoint))
    assert str(info.value) == message


def test_config_file_loaded_and_flags_override(tmp_path):
    path = tmp_path / "robot.json5"
    path.write_text('{ mode: "client", connect: { endpoints: ["tcp/10.1.1.1:7447"] },\n'
                    '  scouting: { multicast: { enabled: true } } }\n')
    conf = config_from_args(parse("--config", str(path)))
    assert conf.get_json("mode") == '"client"'
    assert conf.get_json("connect/endpoints") == '["tcp/10.1.1.1:7447"]'
    assert conf.get_json("scouting/multicast/enabled") == "false"
    conf = config_from_args(parse("--config", str(path), "--mode", "peer"))
    assert conf.get_json("mode") == '"peer"'


def test_unparsable_or_missing_config_file_is_one_line_error(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text('{ mode: "peer",\n  connect: [ }\n')
    with pytest.raises(ConfigError, match=r"^cannot parse zenoh config .*bad\.json5: ") as info:
        config_from_args(parse("--config", str(bad)))
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match=r"^zenoh config file not found: .*nope\.json5$"):
        config_from_args(parse("--config", str(tmp_path / "nope.json5")))


def test_config_opens_a_session():
    conf = make_config(mode="peer", listen=[f"tcp/127.0.0.1:{free_port()}"], connect=[])
    with zenoh.open(conf) as session:
        assert not session.is_closed()


def test_a_payload_over_the_limit_is_dropped_by_zenoh_before_it_reaches_us(pair):
    """scoutworker.protocol.limits.MAX_PAYLOAD_BYTES is also Zenoh's reassembly limit: a larger message never reaches
    even a raw subscriber (nothing holds it whole), and smaller ones on either side of it still arrive in order."""
    from scoutworker.protocol.limits import MAX_PAYLOAD_BYTES
    a, b = pair
    got = []
    b.subscribe_raw(K.scan, lambda key, data, stamp_ns: got.append(len(data)))
    assert a.wait_for_subscribers(K.scan)
    for size in (1000, MAX_PAYLOAD_BYTES + 2**21, 2000):
        a.publish_raw(K.scan, b"\x00" * size)
    spin_until(b, lambda: len(got) == 2, timeout_s=10.0)
    b.spin_once(0.5)
    assert got == [1000, 2000]
