"""Tests of scoutworker.protocol.bus: the InProcessBus's ordering, wildcards, queries, drops and stats."""

from __future__ import annotations

import logging

import pytest

from scoutworker.protocol.bus import Bus, BusStats, InProcessBus
from scoutworker.protocol.codec import encode
from scoutworker.protocol.errors import BusClosedError, KeyExprError
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MapSnapshot, MissionSpec, ScoutGoal, ScoutScan

K = MissionKeys("m1")


class Recorder:
    """Subscriber callback that records ``(name, key, message)`` into a shared log."""

    def __init__(self, log: list, name: str) -> None:
        self.log, self.name = log, name

    def __call__(self, key, msg) -> None:
        self.log.append((self.name, key, msg))


@pytest.fixture
def bus():
    with InProcessBus() as b:
        yield b


def test_bus_is_abstract():
    with pytest.raises(TypeError, match="abstract"):
        Bus()


def test_fifo_delivery_in_subscription_order(bus, samples):
    log: list = []
    bus.subscribe(K.scan, Recorder(log, "a"))
    bus.subscribe(K.all, Recorder(log, "b"))
    bus.subscribe(K.scan, Recorder(log, "c"))
    scan, goal = samples[ScoutScan], samples[ScoutGoal]
    bus.publish(K.scan, scan)
    bus.publish(K.scout_goal, goal)
    assert log == [] and bus.pending == 2  # nothing is delivered before spinning
    assert bus.spin() == 4
    assert [(name, key) for name, key, _ in log] == [
        ("a", K.scan), ("b", K.scan), ("c", K.scan), ("b", K.scout_goal)]
    assert log[0][2] == scan and log[3][2] == goal
    assert log[0][2] is not scan  # it went through the codec
    assert log[0][2] is log[1][2]  # decoded once, shared by all subscribers


def test_wildcards(bus, samples):
    log: list = []
    bus.subscribe("sw/m1/scout/*", Recorder(log, "scout"))
    bus.subscribe("sw/*/map/**", Recorder(log, "map"))
    bus.subscribe("sw/m2/**", Recorder(log, "other mission"))
    bus.publish(K.scan, samples[ScoutScan])
    bus.publish(K.scout_goal, samples[ScoutGoal])
    bus.publish(K.map_snapshot, samples[MapSnapshot])
    bus.publish(K.mission, samples[MissionSpec])
    bus.spin()
    assert [(name, key) for name, key, _ in log] == [
        ("scout", K.scan), ("scout", K.scout_goal), ("map", K.map_snapshot)]


def test_reentrant_publish_goes_to_the_back(bus, samples):
    log: list = []
    goal = samples[ScoutGoal]

    def planner(key, msg):
        log.append(("planner", key))
        bus.publish(K.scout_goal, goal)

    bus.subscribe(K.scan, planner)
    bus.subscribe(K.scout_goal, lambda key, msg: log.append(("bridge", key)))
    bus.subscribe(K.mission, lambda key, msg: log.append(("all", key)))
    bus.publish(K.scan, samples[ScoutScan])
    bus.publish(K.mission, samples[MissionSpec])
    assert bus.spin_once() == 2  # only the two queued when called
    assert log == [("planner", K.scan), ("all", K.mission)]
    assert bus.pending == 1
    assert bus.spin_once() == 1
    assert log[-1] == ("bridge", K.scout_goal)
    assert bus.spin_once(timeout_s=1.0) == 0


def test_spin_max_messages(bus, samples):
    log: list = []
    bus.subscribe(K.all, Recorder(log, "all"))
    for _ in range(3):
        bus.publish(K.scan, samples[ScoutScan])
    assert bus.spin(max_messages=2) == 2 and bus.pending == 1
    assert bus.spin(max_messages=0) == 0 and bus.pending == 1
    assert bus.spin() == 1 and len(log) == 3
    with pytest.raises(ValueError, match="max_messages must be >= 0, got -1"):
        bus.spin(max_messages=-1)


def test_raising_callback_is_logged_and_others_still_run(bus, samples, caplog):
    log: list = []

    def broken(key, msg):
        raise RuntimeError("boom")

    bus.subscribe(K.scan, broken)
    bus.subscribe(K.scan, Recorder(log, "ok"))
    bus.publish(K.scan, samples[ScoutScan])
    with caplog.at_level(logging.ERROR, logger="scoutworker.protocol.bus"):
        assert bus.spin() == 2
    assert len(log) == 1
    [record] = caplog.records
    assert record.getMessage() == f"subscriber {K.scan} callback raised on message from {K.scan}"
    assert record.exc_info[0] is RuntimeError


def test_nested_spin_is_refused(bus, samples):
    errors: list = []

    def spins(key, msg):
        try:
            bus.spin()
        except RuntimeError as exc:
            errors.append(str(exc))

    bus.subscribe(K.scan, spins)
    bus.publish(K.scan, samples[ScoutScan])
    bus.spin()
    assert errors == ["InProcessBus spun from inside one of its callbacks; publish instead and "
                      "let the outer spin deliver"]


def test_garbage_is_dropped_logged_and_counted(bus, samples, caplog):
    log: list = []
    bus.subscribe(K.all, Recorder(log, "all"))
    bus.publish_raw(K.scan, b"\x92\x01\x02")
    bus.publish_raw(K.scout_goal, encode(samples[ScoutScan]))  # a valid message of the wrong type for the key
    bus.publish(K.scan, samples[ScoutScan])
    with caplog.at_level(logging.WARNING, logger="scoutworker.protocol.bus"):
        assert bus.spin() == 1
    assert [key for _, key, _ in log] == [K.scan]
    assert bus.stats.dropped == {K.scan: 1, K.scout_goal: 1}
    messages = [r.getMessage() for r in caplog.records]
    assert messages[0] == f"dropping message on {K.scan}: payload: expected a msgpack map, got list"
    assert messages[1].startswith(f"dropping message on {K.scout_goal}: sw.ScoutScan/2")
    assert "sw.ScoutGoal/2" in messages[1] and len(messages) == 2


def test_a_message_of_another_mission_on_this_missions_key_is_dropped_and_counted(bus, samples, caplog):
    """A client of another mission (or one forging a key) cannot speak on this mission's keys."""
    import dataclasses
    log: list = []
    bus.subscribe(K.all, Recorder(log, "all"))
    ours = samples[ScoutScan]
    assert ours.mission == K.name
    foreign = dataclasses.replace(ours, mission="other")
    bus.publish_raw(K.scan, encode(foreign))
    bus.publish_raw(K.scan, encode(ours))
    with caplog.at_level(logging.WARNING, logger="scoutworker.protocol.bus"):
        assert bus.spin() == 1
    assert len(log) == 1 and log[0][2].mission == K.name
    assert bus.stats.dropped == {K.scan: 1}
    assert caplog.records[0].getMessage() == (f"dropping message on {K.scan}: sw.ScoutScan/2: field 'mission': "
                                              "is 'other', but the key belongs to mission 'm1'")


def test_garbage_without_subscriber_is_not_decoded(bus):
    bus.subscribe(K.scout_goal, lambda key, msg: None)
    bus.publish_raw(K.scan, b"\xc1")
    assert bus.spin() == 0
    assert bus.stats.dropped == {} and bus.stats.published == {K.scan: 1}


def test_stats(bus, samples):
    scan, goal = samples[ScoutScan], samples[ScoutGoal]
    bus.subscribe(K.all, lambda key, msg: None)
    bus.subscribe(K.scan, lambda key, msg: None)
    bus.publish(K.scan, scan)
    bus.publish(K.scan, scan)
    bus.publish(K.scout_goal, goal)
    bus.publish_raw(K.status, b"xyz")
    bus.spin()
    n_scan, n_goal = len(encode(scan)), len(encode(goal))
    assert bus.stats == BusStats(
        published={K.scan: 2, K.scout_goal: 1, K.status: 1},
        delivered={K.scan: 4, K.scout_goal: 1},
        bytes={K.scan: 2 * n_scan, K.scout_goal: n_goal, K.status: 3},
        dropped={K.status: 1})
    assert bus.stats.total("published") == 4 and bus.stats.total("delivered") == 5


def test_without_roundtrip_objects_pass_through(samples):
    bus = InProcessBus(roundtrip=False)
    got: list = []
    bus.subscribe(K.scan, lambda key, msg: got.append(msg))
    bus.declare_queryable(K.map_snapshot, lambda: samples[MapSnapshot])
    bus.publish(K.scan, samples[ScoutScan])
    bus.spin()
    assert got[0] is samples[ScoutScan]
    assert bus.get(K.map_snapshot) is samples[MapSnapshot]
    assert bus.stats.bytes == {} and bus.stats.published == {K.scan: 1}


def test_undeclare(bus, samples):
    log: list = []
    first = bus.subscribe(K.scan, Recorder(log, "first"))
    second = bus.subscribe(K.scan, Recorder(log, "second"))
    bus.subscribe(K.scan, lambda key, msg: second.undeclare())
    bus.publish(K.scan, samples[ScoutScan])
    bus.spin()
    assert [name for name, _, _ in log] == ["first", "second"]
    first.undeclare()
    first.undeclare()  # idempotent
    bus.publish(K.scan, samples[ScoutScan])
    bus.spin()
    assert len(log) == 2  # both undeclared now


def test_undeclared_during_dispatch_misses_the_current_message(bus, samples):
    log: list = []
    holder: list = []
    bus.subscribe(K.scan, lambda key, msg: holder[0].undeclare())
    holder.append(bus.subscribe(K.scan, Recorder(log, "late")))
    bus.publish(K.scan, samples[ScoutScan])
    assert bus.spin() == 1 and log == []


def test_get_asks_queryables_in_order(bus, samples, caplog):
    snap = samples[MapSnapshot]
    assert bus.get(K.map_snapshot) is None

    def broken():
        raise RuntimeError("no map yet")

    bus.declare_queryable(K.map_snapshot, broken)
    bus.declare_queryable(K.map_snapshot, lambda: None)
    bus.declare_queryable("sw/m1/map/*", lambda: snap)
    bus.declare_queryable(K.map_snapshot, lambda: samples[ScoutGoal])
    with caplog.at_level(logging.ERROR, logger="scoutworker.protocol.bus"):
        reply = bus.get(K.map_snapshot, timeout_s=0.1)
    assert reply == snap and reply is not snap
    assert [r.getMessage() for r in caplog.records] == [
        f"queryable handler {K.map_snapshot} raised on query {K.map_snapshot}"]
    assert bus.get(K.mission) is None


@pytest.mark.parametrize("roundtrip", [True, False])
def test_get_with_wildcard_and_bad_reply(samples, caplog, roundtrip):
    bus = InProcessBus(roundtrip=roundtrip)
    bus.declare_queryable(K.mission, lambda: "not a message")
    bus.declare_queryable(K.mission, lambda: samples[MissionSpec])
    with caplog.at_level(logging.ERROR, logger="scoutworker.protocol.bus"):
        assert bus.get("sw/m1/*") == samples[MissionSpec]
    [record] = caplog.records
    assert str(record.exc_info[1]) == "reply is a str, not a protocol message"


def test_publish_checks_key_and_message(bus, samples):
    with pytest.raises(KeyExprError, match="a concrete key is required"):
        bus.publish("sw/m1/*", samples[ScoutScan])
    with pytest.raises(KeyExprError, match="rejected by zenoh"):
        bus.publish("sw//m1", samples[ScoutScan])
    with pytest.raises(TypeError, match="^can only publish protocol messages, got dict$"):
        bus.publish(K.scan, {"seq": 1})
    with pytest.raises(KeyExprError, match="rejected by zenoh"):
        bus.subscribe("sw/m1/", lambda key, msg: None)
    assert bus.pending == 0 and bus.stats.published == {}


def test_close(samples):
    bus = InProcessBus()
    log: list = []
    sub = bus.subscribe(K.scan, Recorder(log, "a"))
    bus.publish(K.scan, samples[ScoutScan])
    bus.close()
    bus.close()  # idempotent
    assert bus.pending == 0 and log == []
    sub.undeclare()  # already undeclared by close: no error
    for call in (lambda: bus.publish(K.scan, samples[ScoutScan]),
                 lambda: bus.publish_raw(K.scan, b""), lambda: bus.spin(),
                 lambda: bus.subscribe(K.scan, print), lambda: bus.get(K.mission)):
        with pytest.raises(BusClosedError, match="^the in-process bus is closed$"):
            call()


def test_a_payload_of_an_older_protocol_version_is_delivered_and_named_once_per_key(samples, caplog):
    """A robot and a base station on different versions: version 1 payloads (no run id) still decode, and the
    first on each key says so in one line."""
    import msgpack

    import scoutworker.protocol.bus
    scoutworker.protocol.bus._OLDER_VERSION_SEEN.clear()
    keys = MissionKeys(samples[ScoutScan].mission)
    bus = InProcessBus()
    log: list = []
    bus.subscribe(keys.all, Recorder(log, "all"))
    old = {k: v for k, v in msgpack.unpackb(encode(samples[ScoutScan])).items() if k != "run"}
    old["_type"] = "sw.ScoutScan/1"
    with caplog.at_level(logging.WARNING, logger="scoutworker.protocol.bus"):
        for _ in range(3):
            bus.publish_raw(keys.scan, msgpack.packb(old, use_bin_type=True))
        bus.publish(keys.scan, samples[ScoutScan])
        assert bus.spin() == 4
    assert len(log) == 4 and log[0][2].run == "" and log[3][2].run == samples[ScoutScan].run
    lines = [r.getMessage() for r in caplog.records]
    assert lines == [f"sw.ScoutScan/1 on {keys.scan} is of an older protocol version than this build's "
                     "sw.ScoutScan/2: a process of an older scoutworker is publishing (or an older recording is "
                     "played back); upgrade it"]
