"""scoutworker export --foxglove: a recorded mission written again with Foxglove's schemas, read back here with the
official MCAP reader and protobuf (from the schemas the file carries), and compared with the mission itself."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader

from scoutworker.cli import main
from scoutworker.export.foxglove_mcap import TOPICS, export_foxglove
from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.codec import encode
from scoutworker.protocol.messages import ScoutScan
from scoutworker.services.foxglove.scene import uniform_runs
from scoutworker.services.recorder import Recorder

from .conftest import K


def _occupancy(grid_msg, shape) -> np.ndarray:
    """The int8 ``occupancy`` field of a foxglove.Grid (the first byte of each 5-byte cell)."""
    cells = np.frombuffer(grid_msg.data, dtype=np.uint8).reshape(*shape, grid_msg.cell_stride)
    return cells[..., 0].view(np.int8)


def _read(path: Path) -> dict[str, list]:
    """Topic -> [(log time, decoded protobuf message)], decoded from the schemas in the file."""
    out: dict[str, list] = {}
    classes = {}
    with open(path, "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
            if schema.id not in classes:
                files = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
                pool = descriptor_pool.DescriptorPool()
                for f in files.file:
                    pool.Add(f)
                classes[schema.id] = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            out.setdefault(channel.topic, []).append((message.log_time, classes[schema.id].FromString(message.data),
                                                      schema.name))
    return out


def test_the_export_shows_the_mission_in_foxglove_schemas(recorded, tmp_path):
    path, nodes, collector, scans = recorded
    out = tmp_path / "foxglove.mcap"
    summary = export_foxglove(path, out, map_period_s=0.0)
    got = _read(out)
    assert {topic: rows[0][2] for topic, rows in got.items()} == TOPICS
    assert {topic: len(rows) for topic, rows in got.items()} == summary.written
    for rows in got.values():
        times = [t for t, _, _ in rows]
        assert times == sorted(times)

    # the last whole map is the mission's map, cell for cell, where the planner has it
    grid = nodes["planner"].planner.grid
    spec = nodes["planner"].planner.spec
    last = got["/map"][-1][1]
    assert (last.column_count, last.row_stride, last.cell_stride) == (grid.shape[1], 5 * grid.shape[1], 5)
    assert (last.cell_size.x, last.cell_size.y) == (spec.resolution_m, spec.resolution_m)
    assert (last.pose.position.x, last.pose.position.y) == tuple(spec.origin_xy_m)
    assert [(f.name, f.offset) for f in last.fields] == [("occupancy", 0), ("red", 1), ("green", 2), ("blue", 3),
                                                         ("alpha", 4)]
    np.testing.assert_array_equal(_occupancy(last, grid.shape), grid)
    # the colours tell unknown (clear), free and occupied apart
    rgba = np.frombuffer(last.data, dtype=np.uint8).reshape(*grid.shape, 5)[..., 1:]
    assert (rgba[grid == -1][:, 3] == 0).all() and (rgba[grid == 0][:, 3] == 255).all()
    assert rgba[grid == 100][:, 0].max() < rgba[grid == 0][:, 0].min()

    # the scout: one transform per scan, at its pose; each scan's ranges in order, angles in base_link
    tf = got["/tf"]
    assert len(tf) == len(scans)
    for (_, t, _), scan in zip(tf, scans):
        x, y, yaw = scan.pose
        assert (t.parent_frame_id, t.child_frame_id) == ("map", "base_link")
        assert (t.translation.x, t.translation.y) == pytest.approx((x, y))
        assert 2 * np.arctan2(t.rotation.z, t.rotation.w) == pytest.approx(yaw)
    ranges = np.concatenate([np.array(m.ranges) for _, m, _ in got["/scan"]])
    np.testing.assert_array_equal(ranges, np.concatenate([s.ranges_m for s in scans]).astype(float))
    # one LaserScan per scan here (a 360 degree sensor), its angles in base_link: the map-frame beams less the yaw
    assert len(got["/scan"]) == len(scans) and len({s.pose[2] for s in scans}) > 1
    for (_, m, _), scan in zip(got["/scan"], scans):
        yaw = scan.pose[2]
        assert m.frame_id == "base_link"
        assert m.start_angle == pytest.approx(float(scan.angles_rad[0]) - yaw, abs=1e-5)
        assert m.end_angle == pytest.approx(float(scan.angles_rad[-1]) - yaw, abs=1e-5)

    # the validated route, as a strip through its points
    route = got["/worker/route"][-1][1].entities[0].lines[0]
    np.testing.assert_allclose([(p.x, p.y) for p in route.points], collector.route.route)
    # goals and the worker start, and the final status
    goals = got["/goals"][0][1].entities[0]
    assert len(goals.spheres) == 1 and len(goals.cubes) == 1
    assert got["/status"][-1][1].message.startswith("finished:")
    # the scout graph's last picture: each edge between the poses of its ends
    graph = collector.graph
    lines = got["/scout/graph"][-1][1].entities[0].lines[0]
    ends = np.array([(p.x, p.y) for p in lines.points]).reshape(-1, 2, 2)
    pose = {int(i): graph.poses[k, :2] for k, i in enumerate(graph.node_ids)}
    np.testing.assert_allclose(ends, [[pose[int(u)], pose[int(v)]] for u, v in graph.edges])


def test_whole_maps_come_at_a_bounded_rate_and_the_last_is_kept(recorded, tmp_path):
    path, nodes, *_ = recorded
    every = export_foxglove(path, tmp_path / "a.mcap", map_period_s=0.0).written["/map"]
    bounded = export_foxglove(path, tmp_path / "b.mcap", map_period_s=3600.0).written["/map"]
    assert every > 5 and bounded == 2                       # the first patch, then the last one
    grid = nodes["planner"].planner.grid
    last = _read(tmp_path / "b.mcap")["/map"][-1][1]
    np.testing.assert_array_equal(_occupancy(last, grid.shape), grid)


def test_a_look_around_of_sectors_and_a_scan_without_beams(tmp_path):
    """A sensor of less than a full circle turns in place at the start: its merged scan is written as one
    LaserScan per sector; a scan without beams still moves the scout and writes no LaserScan."""
    sector = np.linspace(-0.5, 0.5, 11, dtype=np.float32)
    yaw = 0.3
    look = np.concatenate([sector + yaw, sector + yaw + 1.0, sector + yaw + 2.0]).astype(np.float32)
    rows = [(look, np.arange(look.size, dtype=np.float32)), (np.zeros(0, np.float32), np.zeros(0, np.float32))]
    src = tmp_path / "in.mcap"
    with Recorder(InProcessBus(), src, keys=(K.all,)) as rec:
        for seq, (angles, ranges) in enumerate(rows):
            scan = ScoutScan(mission=K.name, stamp_ns=1, seq=seq, pose=(1.0, 2.0, yaw), angles_rad=angles,
                             ranges_m=ranges, range_max_m=20.0, scout_distance_m=0.0, motion_ok=True, error="")
            rec.write(K.scan, encode(scan), 1_000_000_000 + seq)
    summary = export_foxglove(src, tmp_path / "out.mcap")
    assert summary.written["/tf"] == 2 and summary.written["/scan"] == 3
    scans = [m for _, m, _ in _read(tmp_path / "out.mcap")["/scan"]]
    assert [(round(m.start_angle, 5), round(m.end_angle, 5)) for m in scans] == [(-0.5, 0.5), (0.5, 1.5), (1.5, 2.5)]
    assert np.concatenate([np.array(m.ranges) for m in scans]).tolist() == rows[0][1].tolist()


def test_a_failed_export_leaves_no_file(recorded, tmp_path, monkeypatch):
    import scoutworker.services.foxglove.scene as scene
    path, *_ = recorded
    monkeypatch.setattr(scene, "uniform_runs", lambda angles: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        export_foxglove(path, tmp_path / "out.mcap")
    assert list(tmp_path.iterdir()) == []


def test_the_look_around_splits_into_evenly_spaced_scans():
    sector = np.linspace(-0.8, 0.8, 5)
    merged = np.concatenate([sector, sector + 1.6, sector + 3.2])
    runs = uniform_runs(merged)
    assert [(r.start, r.stop) for r in runs] == [(0, 5), (5, 10), (10, 15)]
    assert [(r.start, r.stop) for r in uniform_runs(sector)] == [(0, 5)]


def test_the_command_says_what_it_wrote_and_refuses_in_one_line(recorded, tmp_path, capsys):
    path, *_ = recorded
    out = tmp_path / "x.mcap"
    assert main(["export", "--foxglove", str(path), str(out)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {out}: mission fx: /map ")
    assert main(["export", "--foxglove", str(path), str(out)]) == 2                  # exists
    assert main(["export", "--foxglove", str(path), str(path)]) == 2                 # onto its input
    assert main(["export", "--foxglove", str(tmp_path / "none.mcap"), str(tmp_path / "y.mcap")]) == 2
    assert main(["export", "--foxglove", str(path), str(tmp_path / "z.mcap"), "--mission", "nope"]) == 2
    assert main(["export", "--foxglove", str(path), str(tmp_path / "w.mcap"), "--map-period", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 5 and all(line.startswith("scoutworker: ") for line in err)
    assert "--map-period: must be a finite number of seconds >= 0" in err[4]
    assert "exists (--overwrite replaces it)" in err[0] and "no messages of mission 'nope'" in err[3]


@pytest.mark.slow                                               # a service in a subprocess, a Zenoh session
def test_the_live_service_serves_the_mission_over_foxgloves_websocket(recorded, tmp_path):
    """``scoutworker run foxglove``: a WebSocket server of Foxglove's protocol that draws the mission as its
    messages cross Zenoh (here the recorded mission, replayed); with ``--mcap`` it writes what it serves, which is
    what the export writes."""
    import os
    import signal
    import socket
    import subprocess
    import sys
    import time

    from scoutworker.protocol.session import free_tcp_endpoint, make_config
    from scoutworker.protocol.zenoh_bus import ZenohBus
    from scoutworker.services.recorder import replay

    path, nodes, collector, scans = recorded
    endpoint = free_tcp_endpoint()
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    bus = ZenohBus.open(make_config(mode="peer", listen=[endpoint], connect=[]))
    served = tmp_path / "live.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "scoutworker.services.foxglove", "--mission", K.name,
                             "--mode", "client", "--connect", endpoint, "--port", str(port), "--mcap", str(served),
                             "--map-period", "0.5"],
                            env=dict(os.environ, PYTHONUNBUFFERED="1"), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline, answer = time.monotonic() + 30, b""
        while time.monotonic() < deadline and not answer:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=2) as ws:
                    ws.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                               b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                               b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n")
                    answer = ws.recv(1024)
            except OSError:
                time.sleep(0.2)
        time.sleep(1.0)                                         # the service's subscription reaches the bus
        assert replay(path, bus, rate=0) > 0
        time.sleep(2.0)
    finally:
        stopped_ns = time.time_ns()
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=30)[0]
        bus.close()
    assert answer.startswith(b"HTTP/1.1 101"), (answer, out)
    assert proc.returncode == 0, out
    live = _read(served)
    assert set(live) == set(TOPICS), out
    assert len(live["/tf"]) == len(scans)
    grid = nodes["planner"].planner.grid
    np.testing.assert_array_equal(_occupancy(live["/map"][-1][1], grid.shape), grid)
    # the live scene writes the waiting map on its own clock, before shutdown (the first patch is written at once)
    assert any(t < stopped_ns for t, _, _ in live["/map"][1:]), [t for t, _, _ in live["/map"]]
    np.testing.assert_allclose([(p.x, p.y) for p in live["/worker/route"][-1][1].entities[0].lines[0].points],
                               collector.route.route)


def test_the_shipped_layout_is_the_one_built_and_shows_every_topic():
    import json

    from scoutworker.launch.manifest import SHIPPED_MANIFESTS
    from scoutworker.services.foxglove.layout import mission_layout

    shipped = (SHIPPED_MANIFESTS / "foxglove-layout.json").read_text()
    # regenerate: python -m scoutworker.services.foxglove.layout deploy/foxglove-layout.json
    assert shipped == mission_layout()
    layout = json.loads(shipped)
    three_d, logs = (item["content"] for item in layout["content"]["items"])
    assert set(three_d["config"]["topics"]) == {t for t, s in TOPICS.items() if s not in ("foxglove.FrameTransform",
                                                                                           "foxglove.Log")}
    assert three_d["config"]["fixedFrame"] == "map" and logs["config"]["topicToRender"] == "/status"


def test_a_new_run_starts_the_scene_afresh_and_messages_of_another_run_are_not_drawn(recorded, tmp_path):
    """A second run under the same mission name (a relaunch) restarts its map versions: its map is drawn from
    scratch, and a stale message of the first run that arrives late is left out."""
    from scoutworker.protocol.messages import MapPatch, MissionSpec

    def spec(run):
        return MissionSpec(mission=K.name, stamp_ns=1, run=run, seed=0, method="ours", scout_start_index=0,
                           scenario={"worker": {"start": [0.0, 0.0, 0.0]}, "goals": [[1.0, 1.0]]})

    def patch(run, version, value):
        return MapPatch(mission=K.name, stamp_ns=1, run=run, seq=version, version=version, row0=0, col0=0,
                        cells=np.full((2, 2), value, dtype=np.int8), rows=2, cols=2, resolution_m=0.5,
                        origin_xy_m=(0.0, 0.0))

    src = tmp_path / "in.mcap"
    rows = [spec("a"), patch("a", 1, 100), patch("a", 2, 100), spec("b"), patch("b", 1, 0), patch("a", 3, 100)]
    with Recorder(InProcessBus(), src, keys=(K.all,)) as rec:
        for i, msg in enumerate(rows):
            key = K.mission if isinstance(msg, MissionSpec) else K.map_patch
            rec.write(key, encode(msg), 1_000_000_000 + i)
    summary = export_foxglove(src, tmp_path / "out.mcap", map_period_s=0.0)
    maps = [_occupancy(m, (2, 2)) for _, m, _ in _read(tmp_path / "out.mcap")["/map"]]
    assert summary.written["/map"] == 3 and (maps[-1] == 0).all()       # run b's patch 1 drawn, run a's 3 not


@pytest.mark.slow                                               # a service in a subprocess, a Zenoh session
def _late_service(recorded, served):
    """A bus that answers the MissionSpec and the mapper's whole map of the recorded mission, and the live service
    started after it, writing ``served``: (bus, process, WebSocket port, the mapper's grid)."""
    import os
    import socket
    import subprocess
    import sys

    from scoutworker.protocol.codec import decode
    from scoutworker.protocol.messages import MapSnapshot, MissionSpec
    from scoutworker.protocol.session import free_tcp_endpoint, make_config
    from scoutworker.protocol.zenoh_bus import ZenohBus
    from scoutworker.services.recorder import iter_recorded

    path, nodes, *_ = recorded
    spec = next(m for m in (decode(r.data) for _, r in iter_recorded(path)) if isinstance(m, MissionSpec))
    grid = nodes["mapper"].grid
    mapper_spec = nodes["planner"].planner.spec
    snapshot = MapSnapshot(mission=K.name, stamp_ns=1, run=spec.run, version=99, cells=grid.copy(),
                           resolution_m=mapper_spec.resolution_m, origin_xy_m=tuple(mapper_spec.origin_xy_m))
    endpoint = free_tcp_endpoint()
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    bus = ZenohBus.open(make_config(mode="peer", listen=[endpoint], connect=[]))
    bus.declare_queryable(K.mission, lambda: spec)
    bus.declare_queryable(K.map_snapshot, lambda: snapshot)
    proc = subprocess.Popen([sys.executable, "-m", "scoutworker.services.foxglove", "--mission", K.name,
                             "--mode", "client", "--connect", endpoint, "--port", str(port), "--mcap", str(served)],
                            env=dict(os.environ, PYTHONUNBUFFERED="1"), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    return bus, proc, port, grid


def test_the_live_service_started_mid_mission_asks_for_the_mission_and_the_map(recorded, tmp_path):
    """Started after the mission: it asks for the MissionSpec and the mapper's whole map, as the other services do,
    and draws the goals and the map before any new message arrives."""
    import signal
    import time

    served = tmp_path / "late.mcap"
    bus, proc, _, grid = _late_service(recorded, served)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and proc.poll() is None:
            bus.spin_once(0.05)                                   # answers the service's queries
            if served.exists() and served.stat().st_size > 0 and time.monotonic() > deadline - 14:
                break
    finally:
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=30)[0]
        bus.close()
    assert proc.returncode == 0, out
    late = _read(served)
    assert len(late.get("/goals", [])) == 1, out
    np.testing.assert_array_equal(_occupancy(late["/map"][-1][1], grid.shape), grid)


def test_a_viewer_that_connects_mid_mission_is_sent_the_last_goals_and_map_at_once(recorded, tmp_path):
    """Latched topics: a Foxglove client that connects after the scene was drawn, with no new message coming,
    still receives the goals and the map as soon as it subscribes (a real WebSocket client of Foxglove's
    protocol); the recording beside the server gets no copies."""
    import json
    import signal
    import struct
    import time

    from websockets.sync.client import connect

    served = tmp_path / "latched.mcap"
    bus, proc, port, grid = _late_service(recorded, served)
    got: dict[str, bytes] = {}
    try:
        start = time.monotonic()
        while time.monotonic() - start < 5 and proc.poll() is None:
            bus.spin_once(0.05)                                   # answers the catch-up queries, then nothing new
        channels, deadline = {}, time.monotonic() + 20
        while not channels and time.monotonic() < deadline:
            try:
                ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], open_timeout=2)
            except OSError:
                time.sleep(0.2)
                continue
            with ws:
                while set(channels) < {"/goals", "/map"} and time.monotonic() < deadline:
                    frame = ws.recv(timeout=5)
                    if isinstance(frame, str) and json.loads(frame).get("op") == "advertise":
                        channels.update((c["topic"], c["id"]) for c in json.loads(frame)["channels"])
                ids = {1: "/goals", 2: "/map"}
                ws.send(json.dumps({"op": "subscribe",
                                    "subscriptions": [{"id": i, "channelId": channels[t]} for i, t in ids.items()]}))
                while len(got) < 2 and time.monotonic() < deadline:
                    frame = ws.recv(timeout=5)
                    if isinstance(frame, bytes) and frame[0] == 1:      # messageData: op, subscription, time, data
                        got[ids[struct.unpack_from("<I", frame, 1)[0]]] = frame[13:]
    finally:
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=30)[0]
        bus.close()
    assert proc.returncode == 0, out
    assert set(got) == {"/goals", "/map"}, out
    recorded_scene = _read(served)
    assert len(recorded_scene["/goals"]) == 1 and len(recorded_scene["/map"]) == 1    # no copies written
    classes = {name: cls for name, cls in ((e[2], type(e[1])) for topic in recorded_scene.values() for e in topic)}
    assert classes["foxglove.SceneUpdate"].FromString(got["/goals"]) == recorded_scene["/goals"][0][1]
    np.testing.assert_array_equal(_occupancy(classes["foxglove.Grid"].FromString(got["/map"]), grid.shape), grid)
