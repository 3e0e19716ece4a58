"""Tests of scoutworker.services.recorder: MCAP recording, splitting, replay, info, recovery and the CLI."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import jsonschema
import msgpack
import numpy as np
import pytest
from mcap.reader import make_reader

from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.codec import encode
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import MissionStatus, ScoutGoal
from scoutworker.protocol.schema import schema_data
from scoutworker.protocol.session import free_tcp_endpoint, make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.services.recorder import (
    RecordingExistsError,
    RecordingNotFoundError,
    format_info,
    info,
    recover,
    replay,
)
from scoutworker.services.recorder.__main__ import main
from scoutworker.services.recorder.record import READ_ERRORS, Recorder, recording_files, split_path

pytestmark = pytest.mark.slow                  # recorders over Zenoh and in subprocesses

K = MissionKeys("rt")
STAMP_NS = 1_700_000_000_000_000_000
GARBAGE = b"\xc1 not msgpack"
REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    return int(free_tcp_endpoint().rsplit(":", 1)[1])


def goal(seq: int, points: int = 2) -> ScoutGoal:
    path = np.random.default_rng(seq).uniform(0, 50, (points, 3))   # random floats: the codec sends them raw
    return ScoutGoal(mission="rt", stamp_ns=STAMP_NS + seq, seq=seq, node_id=seq, path=path)


def status(seq: int) -> MissionStatus:
    return MissionStatus(mission="rt", stamp_ns=STAMP_NS + 100 + seq, seq=seq, phase=1,
                         state="running", reason="", error_code=0, error_msg="", coverage=0.5,
                         scout_distance_m=1.0, phase1_distance_m=1.0, iterations=seq,
                         decision_ms=2.0, scout_path=np.zeros((1, 2)))


def read_all(path: Path):
    """(summary, [(schema, channel, message), ...]) read with the official reader."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        return reader.get_summary(), list(reader.iter_messages(log_time_order=False))


@pytest.fixture
def pair():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    a = ZenohBus.open(make_config(mode="peer", listen=[endpoint], connect=[]))
    b = ZenohBus.open(make_config(mode="peer", connect=[endpoint], listen=[]))
    deadline = time.monotonic() + 5.0
    while not b.session.info.peers_zid() and time.monotonic() < deadline:
        time.sleep(0.01)
    yield a, b
    b.close()
    a.close()


def test_record_over_zenoh(pair, tmp_path):
    pub, sub = pair
    out = tmp_path / "run.mcap"
    recorder = Recorder(sub, out, keys=(K.all,))
    for key in (K.scout_goal, K.status, K.scan):
        assert pub.wait_for_subscribers(key)
    sent = [(K.scout_goal, encode(goal(0))), (K.status, encode(status(0))),
            (K.scout_goal, encode(goal(1))), (K.scan, GARBAGE), (K.scout_goal, encode(goal(2)))]
    before = time.time_ns()
    for key, data in sent:
        pub.publish_raw(key, data)
    deadline = time.monotonic() + 5.0
    while recorder.summary.messages < len(sent) and time.monotonic() < deadline:
        recorder.spin_once(0.05)
    after = time.time_ns()
    summary = recorder.close()
    assert summary.files == [out]
    assert (summary.messages, summary.undecodable) == (5, 1)
    assert summary.per_key == {K.scout_goal: 3, K.status: 1, K.scan: 1}

    mcap_summary, records = read_all(out)
    channels = {c.topic: c for c in mcap_summary.channels.values()}
    assert sorted(channels) == sorted([K.scout_goal, K.status, K.scan])
    assert {t: (c.message_encoding, c.metadata) for t, c in channels.items()} == {
        K.scout_goal: ("msgpack", {"type": "sw.ScoutGoal/2"}),
        K.status: ("msgpack", {"type": "sw.MissionStatus/2"}),
        K.scan: ("msgpack", {"type": "unknown"})}
    schemas = {s.name: (s.encoding, s.data) for s in mcap_summary.schemas.values()}
    assert schemas == {tag: ("jsonschema", schema_data(tag)) for tag in ("sw.ScoutGoal/2", "sw.MissionStatus/2")}
    for _, channel, message in records:                # every decodable message validates against its schema
        if channel.schema_id:
            schema = json.loads(mcap_summary.schemas[channel.schema_id].data)
            jsonschema.validate(msgpack.unpackb(message.data), schema, cls=jsonschema.Draft202012Validator)
    assert channels[K.scan].schema_id == 0
    assert [(c.topic, m.data) for _, c, m in records] == sent
    assert [(c.topic, m.sequence) for _, c, m in records] == [
        (K.scout_goal, 1), (K.status, 1), (K.scout_goal, 2), (K.scan, 1), (K.scout_goal, 3)]
    publish = [m.publish_time for _, _, m in records]
    log = [m.log_time for _, _, m in records]
    assert publish[:3] + publish[4:] == [STAMP_NS, STAMP_NS + 100, STAMP_NS + 1, STAMP_NS + 2]
    assert publish[3] == log[3]  # undecodable: publish time = receive time
    assert log == sorted(log) and before <= log[0] and log[-1] <= after
    assert mcap_summary.statistics.message_count == 5


def test_inprocess_bus_records_reencoded_messages(tmp_path):
    bus = InProcessBus()
    out = tmp_path / "inproc.mcap"
    with Recorder(bus, out, keys=(K.all, K.scout_goal)) as recorder:  # included key dropped
        assert recorder.keys == (K.all,)
        bus.publish(K.scout_goal, goal(7))
        bus.publish(K.status, status(1))
        bus.spin()
    _, records = read_all(out)
    assert [(c.topic, m.data, m.publish_time) for _, c, m in records] == [
        (K.scout_goal, encode(goal(7)), STAMP_NS + 7), (K.status, encode(status(1)),
                                                        STAMP_NS + 101)]


def test_split_by_size(tmp_path):
    out = tmp_path / "big.mcap"
    payloads = [encode(goal(i, points=40)) for i in range(7)]
    assert {len(p) for p in payloads} == {1067}  # 2 per 2800-byte file, with ~500 B margin
    recorder = Recorder(InProcessBus(), out, keys=(K.all,), max_size_mb=0.0028,
                        flush_period_s=1e9)
    for i, data in enumerate(payloads):
        recorder.write(K.scout_goal, data, STAMP_NS + i)
    summary = recorder.close()
    assert summary.files == [split_path(out, i) for i in range(4)]
    assert recording_files(out) == summary.files
    per_file = [[(m.data, m.sequence) for _, _, m in read_all(f)[1]] for f in summary.files]
    assert [len(f) for f in per_file] == [2, 2, 2, 1]
    assert [item for f in per_file for item in f] == [(p, i + 1) for i, p in enumerate(payloads)]
    assert not out.exists()


def test_split_by_duration(tmp_path):
    out = tmp_path / "long"
    recorder = Recorder(InProcessBus(), out, keys=(K.all,), max_duration_s=1.0)
    offsets_s = [0.0, 0.5, 0.99, 1.0, 1.5, 2.2]
    for i, offset in enumerate(offsets_s):
        recorder.write(K.scout_goal, encode(goal(i)), STAMP_NS + int(offset * 1e9))
    files = recorder.close().files
    assert [f.name for f in files] == ["long_0.mcap", "long_1.mcap", "long_2.mcap"]
    assert [[m.log_time - STAMP_NS for _, _, m in read_all(f)[1]] for f in files] == [
        [0, 500_000_000, 990_000_000], [1_000_000_000, 1_500_000_000], [2_200_000_000]]


def test_existing_output_is_not_overwritten(tmp_path):
    out = tmp_path / "run.mcap"
    out.write_bytes(b"precious")
    with pytest.raises(RecordingExistsError, match="exists"):
        Recorder(InProcessBus(), out)
    assert out.read_bytes() == b"precious"
    Recorder(InProcessBus(), out, overwrite=True).close()
    assert read_all(out)[0].statistics.message_count == 0


def write_fixture(path: Path) -> list[tuple[str, bytes, int]]:
    """Three goals and two statuses over 2 s of receive time; returns (key, data, log_ns)."""
    rows = [(K.scout_goal, encode(goal(0)), 1_000_000_000),
            (K.status, encode(status(0)), 1_250_000_000),
            (K.scout_goal, encode(goal(1)), 1_500_000_000),
            (K.status, encode(status(1)), 2_000_000_000),
            (K.scout_goal, encode(goal(2)), 3_000_000_000)]
    recorder = Recorder(InProcessBus(), path, keys=(K.all,))
    for key, data, log_ns in rows:
        recorder.write(key, data, log_ns)
    recorder.close()
    return rows


def test_replay_rate0_republishes_identical_payloads_in_order(pair, tmp_path):
    pub, sub = pair
    rows = write_fixture(tmp_path / "fix.mcap")
    got = []
    sub.subscribe_raw(K.all, lambda key, data, _: got.append((key, data)))
    for key in (K.scout_goal, K.status):
        assert pub.wait_for_subscribers(key)
    assert replay(tmp_path / "fix.mcap", pub, rate=0) == 5
    deadline = time.monotonic() + 5.0
    while len(got) < 5 and time.monotonic() < deadline:
        sub.spin_once(0.05)
    assert got == [(key, data) for key, data, _ in rows]


def test_replay_filters_offset_and_timing(tmp_path):
    path = tmp_path / "fix.mcap"
    write_fixture(path)
    bus = InProcessBus()
    got = []
    bus.subscribe(K.all, lambda key, msg: got.append((key, time.monotonic())))
    assert replay(path, bus, rate=0, keys=[K.status]) == 2
    assert replay(path, bus, rate=0, start_offset_s=0.5) == 3  # log times >= 1.5 s
    bus.spin()
    assert [k for k, _ in got] == [K.status, K.status, K.scout_goal, K.status, K.scout_goal]
    got.clear()
    started = time.monotonic()
    assert replay(path, bus, rate=4.0, start_offset_s=0.5) == 3  # 1.5 s of log time / 4
    elapsed = time.monotonic() - started
    assert 0.37 <= elapsed < 1.0
    stop = threading.Event()
    stop.set()
    assert replay(path, bus, rate=0, loop=True, stop=stop) == 0
    with pytest.raises(ValueError, match="rate must be >= 0"):
        replay(path, bus, rate=-1)
    with pytest.raises(RecordingNotFoundError):
        replay(tmp_path / "missing.mcap", bus)


def test_info_fields_exact(tmp_path):
    path = tmp_path / "fix.mcap"
    write_fixture(path)
    report = info(path)
    assert report == {
        "path": str(path), "size_bytes": os.path.getsize(path), "complete": True,
        "library": "scoutworker-recorder", "start_ns": 1_000_000_000,
        "end_ns": 3_000_000_000, "duration_s": 2.0, "message_count": 5,
        "channels": [
            {"id": 2, "key": K.status, "type": "sw.MissionStatus/2", "encoding": "msgpack",
             "count": 2, "frequency_hz": 1.0},
            {"id": 1, "key": K.scout_goal, "type": "sw.ScoutGoal/2", "encoding": "msgpack",
             "count": 3, "frequency_hz": 1.5},
        ]}
    text = format_info(report).splitlines()
    assert text[0] == f"Files:             {path}"
    assert text[3:7] == [
        "Duration:          2.000000000s",
        "Start:             Jan 01 1970 00:00:01.000000000 UTC (1.000000000)",
        "End:               Jan 01 1970 00:00:03.000000000 UTC (3.000000000)",
        "Messages:          5"]
    assert text[7] == (f"Topic information: Topic: {K.status} | Type: sw.MissionStatus/2 | "
                       "Count: 2 | Frequency: 1.00 Hz | Serialization Format: msgpack")


def test_recover_rebuilds_truncated_file(tmp_path):
    path = tmp_path / "fix.mcap"
    rows = write_fixture(path)
    data = path.read_bytes()
    (chunk,) = read_all(path)[0].chunk_indexes
    chunk_end = chunk.chunk_start_offset + chunk.chunk_length
    torn = tmp_path / "torn.mcap"
    torn.write_bytes(data[:chunk_end])  # writer killed right after finishing the chunk
    with pytest.raises(READ_ERRORS):
        read_all(torn)
    assert info(torn)["complete"] is False
    assert info(torn)["message_count"] == 5
    counts = recover(torn, tmp_path / "fixed.mcap")
    assert (counts.schemas, counts.channels, counts.messages, counts.metadata,
            counts.truncated) == (2, 2, 5, 1, True)
    _, records = read_all(tmp_path / "fixed.mcap")
    assert [(c.topic, m.data, m.log_time) for _, c, m in records] == rows
    assert [m.sequence for _, _, m in records] == [1, 1, 2, 2, 3]

    torn.write_bytes(data[:chunk_end - chunk.chunk_length // 2])  # killed inside the chunk
    counts = recover(torn, tmp_path / "fixed.mcap", overwrite=True)
    assert (counts.messages, counts.metadata, counts.truncated) == (0, 1, True)
    assert read_all(tmp_path / "fixed.mcap")[0].statistics.message_count == 0

    counts = recover(path, tmp_path / "copy.mcap")  # a complete file is copied as is
    assert (counts.messages, counts.truncated) == (5, False)
    assert [(c.topic, m.data, m.log_time) for _, c, m in read_all(tmp_path / "copy.mcap")[1]] \
        == rows
    with pytest.raises(RecordingExistsError):
        recover(path, tmp_path / "copy.mcap")
    with pytest.raises(ValueError, match="same file"):
        recover(path, path, overwrite=True)


def start_recorder(out: Path, endpoint: str, *flags: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "scoutworker.services.recorder", "-o", str(out), "--mission", "rt",
           "--connect", endpoint, "--mode", "peer", *flags]
    env = dict(os.environ)
    return subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.fixture
def listener():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bus = ZenohBus.open(make_config(mode="peer", listen=[endpoint], connect=[]))
    yield bus, endpoint
    bus.close()


def wait_for_recorder(bus: ZenohBus, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + 8.0
    while bus.alive(K.alive("recorder"), timeout_s=0.2) != [K.alive("recorder")]:
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline, "recorder never declared its liveliness token"
    assert bus.wait_for_subscribers(K.scout_goal)


def _interrupted(proc: subprocess.Popen, settle_s: float) -> str:
    """SIGINT a recorder once ``settle_s`` has let the last messages arrive; its stderr, after a clean exit."""
    time.sleep(settle_s)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    return stderr


def test_recorder_process_stops_cleanly_on_sigint(listener, tmp_path):
    bus, endpoint = listener
    out = tmp_path / "clean.mcap"
    proc = start_recorder(out, endpoint)
    try:
        wait_for_recorder(bus, proc)
        payloads = [encode(goal(i)) for i in range(3)]
        for data in payloads:
            bus.publish_raw(K.scout_goal, data)
        stderr = _interrupted(proc, 0.3)
    finally:
        proc.kill()
    assert "recorded 3 messages" in stderr
    assert [m.data for _, _, m in read_all(out)[1]] == payloads


def test_recorder_killed_then_recovered(listener, tmp_path):
    bus, endpoint = listener
    out = tmp_path / "killed.mcap"
    proc = start_recorder(out, endpoint)
    sent: list[tuple[float, bytes]] = []
    try:
        wait_for_recorder(bus, proc)
        started = time.monotonic()
        i = 0
        while time.monotonic() - started < 2.0:
            data = encode(goal(i))
            bus.publish_raw(K.scout_goal, data)
            sent.append((time.monotonic(), data))
            i += 1
            time.sleep(0.01)
        killed_at = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == -signal.SIGKILL
    with open(out, "rb") as stream:  # the official reader finds no summary
        try:
            mcap_summary = make_reader(stream).get_summary()
        except READ_ERRORS:
            mcap_summary = None
    assert mcap_summary is None
    fixed = tmp_path / "fixed.mcap"
    counts = recover(out, fixed)
    summary, records = read_all(fixed)
    assert summary.statistics.message_count == counts.messages == len(records)
    # flushed at least once a second (+ a 0.1 s spin, + latency margin): older messages survive
    must_have = sum(1 for t, _ in sent if t < killed_at - 1.3)
    assert must_have >= 20
    assert counts.messages >= must_have
    assert [m.data for _, _, m in records] == [data for _, data in sent[:counts.messages]]


def _publish_for(bus, seconds: float, first: int) -> list[bytes]:
    sent, t0, i = [], time.monotonic(), first
    while time.monotonic() - t0 < seconds:
        sent.append(encode(goal(i)))
        bus.publish_raw(K.scout_goal, sent[-1])
        i += 1
        time.sleep(0.01)
    return sent


@pytest.mark.parametrize("split", [False, True])
def test_a_recorder_killed_and_started_again_with_resume_goes_on_with_its_recording(listener, tmp_path, split):
    """What the launcher does with a recorder that dies: the new one keeps the complete messages of the killed
    one's file and records after them into the same recording, which ends complete and in order."""
    bus, endpoint = listener
    out = tmp_path / "resumed.mcap"
    flags = ("--max-size", "0.01") if split else ()
    first = start_recorder(out, endpoint, *flags)
    try:
        wait_for_recorder(bus, first)
        before = _publish_for(bus, 2.5, 0)
        first.send_signal(signal.SIGKILL)
        first.communicate(timeout=30)
    finally:
        first.kill()
    deadline = time.monotonic() + 15.0                           # the killed one's token gone, so that the
    while bus.alive(K.alive("recorder"), timeout_s=0.2) and time.monotonic() < deadline:   # wait below is
        time.sleep(0.1)                                                                     # for the new one
    second = start_recorder(out, endpoint, "--resume", *flags)
    try:
        wait_for_recorder(bus, second)
        after = _publish_for(bus, 0.5, len(before))
        err = _interrupted(second, 0.5)
    finally:
        second.kill()
    assert "resumed the recording" in err
    data, sequences = [], []
    for file in recording_files(out):
        summary, records = read_all(file)                        # every file complete: the official reader
        assert summary.statistics.message_count == len(records)
        data += [m.data for _, _, m in records]
        sequences += [m.sequence for _, c, m in records if c.topic == K.scout_goal]
    assert sequences == list(range(1, len(sequences) + 1))      # one count through the files and the restart
    if split:
        assert len(recording_files(out)) >= 3
    kept = data.index(after[0])
    assert data[:kept] == before[:kept] and kept >= len(before) - 150    # all but the killed one's last second
    assert data[kept:] == after[:len(data) - kept]               # then what came after the restart, in order,
    assert len(data) - kept >= len(after) - 10                   # but for what was in flight at SIGINT
    assert not list(tmp_path.glob("*.interrupted"))


def test_cli_info_recover_and_config_error(tmp_path, capsys):
    path = tmp_path / "fix.mcap"
    write_fixture(path)
    assert main(["info", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)[0]["message_count"] == 5
    assert main(["recover", str(path), str(tmp_path / "copy.mcap"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["messages"] == 5
    assert main(["recover", str(path), str(tmp_path / "copy2.mcap")]) == 0
    assert "recovered 5 messages" in capsys.readouterr().out
    assert main(["info", str(tmp_path / "missing.mcap")]) == 1
    with pytest.raises(SystemExit) as exit_info:
        main(["-o", str(tmp_path / "x.mcap"), "--connect", "bogus"])
    assert exit_info.value.code == 2
    assert "invalid --connect endpoint 'bogus'" in capsys.readouterr().err


def test_iter_recorded_reads_a_file_whose_writer_was_killed(tmp_path):
    """Without a summary the indexed reader yields nothing; replay and plot stream the records instead."""
    from scoutworker.services.recorder.replay import iter_recorded

    path = tmp_path / "fix.mcap"
    rows = write_fixture(path)
    (chunk,) = read_all(path)[0].chunk_indexes
    torn = tmp_path / "torn.mcap"
    torn.write_bytes(path.read_bytes()[:chunk.chunk_start_offset + chunk.chunk_length])
    got = [(c.topic, m.data, m.log_time) for c, m in iter_recorded(torn)]
    assert got == rows
    torn.write_bytes(path.read_bytes()[:chunk.chunk_start_offset + chunk.chunk_length // 2])   # torn chunk
    assert list(iter_recorded(torn)) == []
