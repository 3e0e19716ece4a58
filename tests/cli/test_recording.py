"""Tests of the recording sub-commands of ``scoutworker`` (record, replay, info, plot, recover) and the mission
record read back from a recording."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
from mcap.reader import make_reader
from PIL import Image

from scoutworker.cli import main
from scoutworker.figures.recording import RecordingContentError, figure_record_from_mcap
from scoutworker.mission import MissionCollector, MissionRun, figure_record, mission_spec
from scoutworker.protocol.bus import InProcessBus
from scoutworker.protocol.codec import encode
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.messages import (
    MapPatch,
    MissionSpec,
    MissionStatus,
    RouteStatus,
    ScoutGoal,
    ScoutGraph,
    WorkerComponents,
)
from scoutworker.protocol.session import free_tcp_endpoint, make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.services.bridge.node import BridgeNode
from scoutworker.services.mapper.node import MapperNode
from scoutworker.services.planner.node import PlannerNode
from scoutworker.services.recorder import Recorder
from scoutworker.services.validator.node import ValidatorNode
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # whole missions recorded, CLI subprocesses

REPO = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONUNBUFFERED="1")
K = MissionKeys("cli")
T0_NS = 1_000_000_000


# -- fixtures -----------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def mission_recording(tmp_path_factory):
    """An in-process single_passage mission recorded by a Recorder on its bus: (path, nodes, collector, scenario)."""
    scenario = load_scenario(REPO / "sim" / "scenarios" / "single_passage.yaml")
    path = tmp_path_factory.mktemp("inproc") / "session.mcap"
    bus = InProcessBus()
    nodes = {"bridge": BridgeNode(bus, K), "mapper": MapperNode(bus, K), "planner": PlannerNode(bus, K),
             "validator": ValidatorNode(bus, K)}
    collector = MissionCollector(bus, K)
    with Recorder(bus, path, keys=(K.all,)):
        bus.publish(K.mission, mission_spec(scenario, K, method="ours", seed=0, start_index=0))
        bus.spin()
    assert collector.done and collector.route.status == "validated"
    return path, nodes, collector, scenario


def _spec(mission: str, map_file: str) -> MissionSpec:
    scenario = {"name": "tiny", "world": {"map": map_file},
                "scout": {"starts": [[0.1, 0.1, 0.0], [0.5, 0.3, 1.5]]},
                "worker": {"start": [0.2, 0.1, 0.0]}, "goals": [[0.9, 0.5], [0.3, 0.7]]}
    return MissionSpec(mission=mission, stamp_ns=T0_NS, seed=0, method="greedy", scout_start_index=1,
                       scenario=scenario)


def _patch(version: int, row0: int, col0: int, cells, mission: str = "cli") -> MapPatch:
    return MapPatch(mission=mission, stamp_ns=T0_NS + version, seq=version - 1, version=version, row0=row0,
                    col0=col0, cells=np.array(cells, dtype=np.int8), rows=4, cols=5, resolution_m=0.2,
                    origin_xy_m=(0.0, 0.0))


def _route(seq: int, status: str, final: bool) -> RouteStatus:
    route = np.array([[0.2, 0.1], [0.9, 0.5], [0.3, 0.7]]) if status == "validated" else np.zeros((0, 2))
    return RouteStatus(mission="cli", stamp_ns=T0_NS + seq, seq=seq, status=status, route=route,
                       route_length_m=1.52 if status == "validated" else 0.0,
                       goal_indices_on_route=np.array([0, 1, 2] if status == "validated" else [], np.int64),
                       unresolved=np.zeros((0, 2), np.int64) if status == "validated" else np.array([[0, 1]]),
                       final=final)


def _status(seq: int, distance_m: float) -> MissionStatus:
    return MissionStatus(mission="cli", stamp_ns=T0_NS + seq, seq=seq, phase=2, state="running", reason="",
                         error_code=0, error_msg="", coverage=0.5, scout_distance_m=distance_m,
                         phase1_distance_m=1.0, iterations=seq, decision_ms=1.0,
                         scout_path=np.array([[0.5, 0.3]] + [[0.5, 0.3 + 0.1 * i] for i in range(1, seq + 1)]))


def write_tiny(path: Path) -> None:
    """A hand-built recording of mission ``cli`` (map file absent) with a foreign mission ``other`` mixed in.

    Patches are written out of version order: v2 (row 1, cols 1..3 occupied) before v1 (rows 0..1 free).
    """
    graph = ScoutGraph(mission="cli", stamp_ns=T0_NS, seq=1, map_version=2, phase=2,
                       node_ids=np.arange(3), poses=np.array([[0.1, 0.1, 0], [0.5, 0.3, 0], [0.9, 0.5, 0]]),
                       visited=np.array([True, True, False]), gains=np.zeros(3),
                       edges=np.array([[0, 1], [1, 2]]), request="final", scout_pose=(0.5, 0.3, 0.0))
    comps = WorkerComponents(mission="cli", stamp_ns=T0_NS, seq=1, map_version=2, node_ids=np.array([0, 1, 2]),
                             labels=np.array([0, 0, 0]), goal_labels=np.array([0, 0, 0]),
                             edges=np.array([[-1, 0], [0, 1], [1, 2], [2, -2], [1, -3]]), bridges=0,
                             all_connected=True)
    goal = ScoutGoal(mission="cli", stamp_ns=T0_NS, seq=0, node_id=1, path=np.zeros((2, 3)))
    rows = [(K.mission, _spec("cli", "/nonexistent/scoutworker/tiny_map.yaml")),
            ("sw/other/mission", _spec("other", "/nonexistent/other.yaml")),
            (K.map_patch, _patch(2, 1, 1, [[100, 100, 100]])),
            (K.map_patch, _patch(1, 0, 0, [[0, 0, 0, 0, 0], [0, 0, 0, 0, 0]])),
            ("sw/other/map/patch", _patch(1, 0, 0, [[100] * 5] * 4, mission="other")),
            (K.scout_goal, goal), (K.status, _status(1, 0.4)), (K.scout_graph, graph),
            (K.worker_components, comps), (K.worker_route, _route(1, "validated", True)),
            (K.worker_route, _route(2, "unresolved", False)), (K.status, _status(2, 0.7))]
    recorder = Recorder(InProcessBus(), path, keys=("sw/**",))
    for i, (key, msg) in enumerate(rows):
        recorder.write(key, encode(msg), T0_NS + i * 250_000_000)
    recorder.close()


free_endpoint = free_tcp_endpoint


@pytest.fixture
def listener():
    endpoint = free_endpoint()
    bus = ZenohBus.open(make_config(mode="peer", listen=[endpoint], connect=[]))
    yield bus, endpoint
    bus.close()


def scoutworker(*argv: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "scoutworker", *argv], cwd=REPO, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


# -- plot and figure_record_from_mcap -------------------------------------------------------------------------------

def test_plot_from_the_recording_alone_matches_the_mission(mission_recording, tmp_path, capsys):
    path, nodes, collector, scenario = mission_recording
    png = tmp_path / "mission.png"
    assert main(["plot", str(path), "-o", str(png)]) == 0
    assert capsys.readouterr().out == f"wrote {png}\n"
    with Image.open(png) as image:
        assert (image.format, image.size) == ("PNG", (1200, 900))   # 50 x 30 m world: 8.0 x 6.0 in at 150 dpi

    record = figure_record_from_mcap(path)
    route = collector.route
    assert np.array_equal(record["route"], route.route) and record["route"].dtype == np.float64
    assert record["route_length_m"] == route.route_length_m
    assert (record["scenario"], record["method"], record["status"]) == ("single_passage", "ours", "validated")
    assert np.array_equal(record["map"]["cells"], nodes["planner"].planner.grid)
    assert np.array_equal(record["map"]["cells"], nodes["mapper"].grid)
    assert (record["map"]["resolution_m"], record["map"]["origin_xy_m"]) == (0.2, (0.0, 0.0))
    assert np.array_equal(record["truth"]["obstacles"], scenario.world.obstacles)
    assert np.array_equal(record["scout_path"], collector.status.scout_path)
    assert record["scout_distance_m"] == collector.status.scout_distance_m
    assert record["scout_start"] == (4.0, 14.0, 0.1466) and record["worker_start"] == (4.0, 12.0, 0.1466)
    assert record["goals"].tolist() == [[46.0, 18.2]]
    assert np.array_equal(record["scout_graph"]["poses"], collector.graph.poses)
    assert np.array_equal(record["worker_components"]["labels"], collector.components.labels)
    assert record["unresolved"].shape == (0, 2)


def _as_version_1(data: bytes) -> bytes:
    """A payload as the first protocol version wrote it: the same fields but ``run``, tags ``/1``."""
    obj = msgpack.unpackb(data, raw=False)
    obj.pop("run")
    obj["_type"] = obj["_type"][:-2] + "/1"
    return msgpack.packb(obj, use_bin_type=True)


def test_a_recording_of_protocol_version_1_still_plots_and_reads(mission_recording, tmp_path, capsys):
    """Recordings made before the run id (tags /1, no ``run``) keep their tags when copied (the recorder writes
    each payload under its own tag) and are still drawn and summarised."""
    path, _, collector, _ = mission_recording
    old = tmp_path / "v1.mcap"
    recorder = Recorder(InProcessBus(), old, keys=(K.all,))
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            recorder.write(channel.topic, _as_version_1(message.data), message.log_time)
    recorder.close()
    with open(old, "rb") as f:
        tags = {channel.metadata["type"] for _, channel, _ in make_reader(f).iter_messages()}
    assert tags and all(tag.endswith("/1") for tag in tags)
    png = tmp_path / "v1.png"
    assert main(["plot", str(old), "-o", str(png)]) == 0
    record = figure_record_from_mcap(old)
    assert np.array_equal(record["route"], collector.route.route) and record["status"] == "validated"
    assert main(["info", str(old)]) == 0
    assert "sw.MapPatch/1" in capsys.readouterr().out


def test_figure_record_applies_patches_in_version_order_and_leaves_out_a_missing_truth(tmp_path):
    path = tmp_path / "tiny.mcap"
    write_tiny(path)
    record = figure_record_from_mcap(path)
    assert "truth" not in record
    assert record["map"]["cells"].tolist() == [[0, 0, 0, 0, 0], [0, 100, 100, 100, 0],
                                               [-1, -1, -1, -1, -1], [-1, -1, -1, -1, -1]]
    assert (record["scenario"], record["method"], record["status"]) == ("tiny", "greedy", "validated")
    assert record["scout_start"] == (0.5, 0.3, 1.5) and record["worker_start"] == (0.2, 0.1, 0.0)
    assert record["goals"].tolist() == [[0.9, 0.5], [0.3, 0.7]]
    assert record["route"].tolist() == [[0.2, 0.1], [0.9, 0.5], [0.3, 0.7]]   # the final one, not the later one
    assert record["scout_distance_m"] == 0.7 and len(record["scout_path"]) == 3
    assert record["scout_graph"]["edges"].tolist() == [[0, 1], [1, 2]]
    assert record["worker_components"]["edges"][:, 1].tolist() == [0, 1, 2, -2, -3]

    other = figure_record_from_mcap(path, mission="other")
    assert (other["map"]["cells"] == 100).all() and other["route"] is None and other["status"] == "unresolved"
    with pytest.raises(RecordingContentError, match="no messages of mission 'nope'"):
        figure_record_from_mcap(path, mission="nope")
    assert main(["plot", str(path), "-o", str(tmp_path / "tiny.png")]) == 0
    with Image.open(tmp_path / "tiny.png") as image:
        assert image.size == (1200, 1110)   # 1.0 x 0.8 m map: 8.0 x (7.0 * 0.8 + 1.8 = 7.4) in at 150 dpi


# -- info -----------------------------------------------------------------------------------------------------------

def test_info_prints_channels_types_and_counts(tmp_path, capsys):
    path = tmp_path / "tiny.mcap"
    write_tiny(path)
    assert main(["info", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"Files:             {path}"
    assert lines[3] == "Duration:          2.750000000s"
    assert lines[6] == "Messages:          12"
    topics = [line[19:] for line in lines[7:]]
    assert topics == [
        f"Topic: {k} | Type: {t} | Count: {n} | Frequency: {n / 2.75:.2f} Hz | Serialization Format: msgpack"
        for k, t, n in [("sw/cli/map/patch", "sw.MapPatch/2", 2), ("sw/cli/mission", "sw.MissionSpec/2", 1),
                        ("sw/cli/mission/status", "sw.MissionStatus/2", 2), ("sw/cli/scout/goal", "sw.ScoutGoal/2", 1),
                        ("sw/cli/scout/graph", "sw.ScoutGraph/2", 1),
                        ("sw/cli/worker/components", "sw.WorkerComponents/2", 1),
                        ("sw/cli/worker/route", "sw.RouteStatus/2", 2), ("sw/other/map/patch", "sw.MapPatch/2", 1),
                        ("sw/other/mission", "sw.MissionSpec/2", 1)]]
    assert main(["info", str(path), "--json"]) == 0
    (report,) = json.loads(capsys.readouterr().out)
    assert (report["message_count"], report["complete"], len(report["channels"])) == (12, True, 9)


# -- errors: one line, exit status 2 ------------------------------------------------------------------------------

@pytest.mark.parametrize("command", [["info", "{f}"], ["plot", "{f}", "-o", "{d}/x.png"],
                                     ["recover", "{f}", "{d}/y.mcap"],
                                     ["replay", "{f}", "--delay", "0", "--connect", "tcp/127.0.0.1:9"]])
@pytest.mark.parametrize("kind", ["missing", "corrupt"])
def test_missing_or_corrupt_file_exits_2_with_one_line(command, kind, tmp_path, capsys):
    f = tmp_path / f"{kind}.mcap"
    if kind == "corrupt":
        f.write_bytes(b"not an mcap file at all")
    argv = [a.format(f=f, d=tmp_path) for a in command]
    assert main(argv) == 2
    captured = capsys.readouterr()
    (line,) = captured.err.splitlines()
    if kind == "missing":
        assert line == f"scoutworker: no recording at {f} (nor {tmp_path}/{kind}_0.mcap)"
    else:                        # "not a valid MCAP file, invalid magic ..." / "not an MCAP file (bad magic)"
        assert line.startswith(f"scoutworker: {f}: not a") and "MCAP file" in line and "magic" in line
    assert captured.out == ""


def test_plot_of_a_recording_without_mission_data_exits_2(tmp_path, capsys):
    path = tmp_path / "no_map.mcap"
    recorder = Recorder(InProcessBus(), path)
    recorder.write(K.scout_goal, encode(ScoutGoal(mission="cli", stamp_ns=1, seq=0, node_id=1,
                                                  path=np.zeros((2, 3)))), T0_NS)
    recorder.close()
    assert main(["plot", str(path), "-o", str(tmp_path / "x.png")]) == 2
    assert capsys.readouterr().err == (f"scoutworker: {path}: nothing to draw: no mission, map, graph, route or "
                                       "status message recorded\n")

    recorder = Recorder(InProcessBus(), path, overwrite=True)     # a status, but no map and no MissionSpec
    recorder.write(K.status, encode(_status(1, 0.4)), T0_NS)
    recorder.close()
    assert main(["plot", str(path), "-o", str(tmp_path / "x.png")]) == 2
    assert capsys.readouterr().err == (f"scoutworker: {path}: mission 'cli': no map patch and no ground truth "
                                       "to draw\n")
    assert not (tmp_path / "x.png").exists()


# -- record, replay and recover over Zenoh through the CLI --------------------------------------------------------

def test_recover_a_cli_recorder_killed_by_sigkill(listener, tmp_path, capsys):
    bus, endpoint = listener
    out = tmp_path / "killed.mcap"
    proc = scoutworker("record", "-o", str(out), "--mission", "cli", "--mode", "peer", "--connect", endpoint)
    sent: list[tuple[float, bytes]] = []
    try:
        deadline = time.monotonic() + 15.0
        while bus.alive(K.alive("recorder"), timeout_s=0.2) != [K.alive("recorder")]:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "the recorder never declared its liveliness token"
        assert bus.wait_for_subscribers(K.scout_goal)
        started = time.monotonic()
        while time.monotonic() - started < 2.0:
            seq = len(sent)
            data = encode(ScoutGoal(mission="cli", stamp_ns=T0_NS + seq, seq=seq, node_id=seq, path=np.zeros((2, 3))))
            bus.publish_raw(K.scout_goal, data)
            sent.append((time.monotonic(), data))
            time.sleep(0.01)
        killed_at = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        _, stderr = proc.communicate(timeout=10)
    finally:
        proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert f"recording sw/cli/** to {out}" in stderr        # the progress line shows without -v

    assert main(["info", str(out)]) == 0
    assert "Storage id:        mcap (no summary: recover it)" in capsys.readouterr().out
    fixed = tmp_path / "fixed.mcap"
    assert main(["recover", str(out), str(fixed)]) == 0
    line = capsys.readouterr().out
    with open(fixed, "rb") as stream:                         # the official reader opens the result
        reader = make_reader(stream)
        count = reader.get_summary().statistics.message_count
        data = [m.data for _, _, m in reader.iter_messages()]
    assert line.startswith(f"recovered {count} messages on 1 channels into {fixed} (source truncated: ")
    must_have = sum(1 for t, _ in sent if t < killed_at - 1.3)  # flushed once a second, + spin and margin
    assert must_have >= 20 and count >= must_have
    assert data == [d for _, d in sent[:count]]


def test_cli_replay_publishes_only_the_selected_keys(listener, tmp_path):
    bus, endpoint = listener
    path = tmp_path / "tiny.mcap"
    write_tiny(path)
    got: list[tuple[str, bytes]] = []
    bus.subscribe_raw("sw/**", lambda key, data, _: got.append((key, data)))
    proc = scoutworker("replay", str(path), "--keys", K.map_patch, K.worker_route, "--rate", "0",
                       "--mode", "peer", "--connect", endpoint)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    assert "replayed 4 messages" in stderr
    deadline = time.monotonic() + 5.0
    while len(got) < 4 and time.monotonic() < deadline:
        bus.spin_once(0.05)
    assert got == [(K.map_patch, encode(_patch(2, 1, 1, [[100, 100, 100]]))),
                   (K.map_patch, encode(_patch(1, 0, 0, [[0, 0, 0, 0, 0], [0, 0, 0, 0, 0]]))),
                   (K.worker_route, encode(_route(1, "validated", True))),
                   (K.worker_route, encode(_route(2, "unresolved", False)))]


def test_the_picture_of_a_recording_is_the_picture_of_the_mission(mission_recording):
    """One record, two sources: what the recording gives equals what the in-process run gives, field by field;
    the run adds what only the process holds (the driven path, the preferred route, a proof's region)."""
    path, nodes, collector, scenario = mission_recording
    run = MissionRun(collector.result(scenario, "ours", 0, 0.0), collector, nodes, InProcessBus(), 0)
    live, played = figure_record(run, scenario), figure_record_from_mcap(path)
    assert set(played) == set(live) - {"preferred_route", "closed_region"}

    def same(a, b) -> bool:
        if isinstance(a, dict):
            return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
        return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))

    for key in sorted(set(played) - {"scout_path"}):
        assert same(live[key], played[key]), key
    # the recording's path is the visited viewpoints; the run's is the driven path through them
    viewpoints, driven = played["scout_path"], live["scout_path"]
    assert len(driven) >= len(viewpoints) and np.allclose(driven[0], viewpoints[0][:2])


def test_a_recording_that_lacks_a_graph_delta_draws_the_graph_before_it_and_says_so(mission_recording, tmp_path,
                                                                                   caplog):
    """The scout graph is recorded as whole graphs and deltas: read back whole, it is the planner's; with one
    delta left out, the graph drawn is the last one that applied (the planner's next whole graph would mend it)."""
    from scoutworker.protocol.codec import decode
    path, nodes, collector, _ = mission_recording
    full = figure_record_from_mcap(path)["scout_graph"]
    planner = nodes["planner"].planner.graph
    assert np.array_equal(full["poses"], planner.poses) and np.array_equal(full["edges"], planner.edges_array())
    cut = tmp_path / "cut.mcap"
    recorder = Recorder(InProcessBus(), cut, keys=(K.all,))
    graphs = 0
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.topic == K.scout_graph:
                graphs += 1
                if graphs == 6:
                    lost = decode(message.data)
                    continue
            recorder.write(channel.topic, message.data, message.log_time)
    recorder.close()
    assert not lost.whole
    record = figure_record_from_mcap(cut)
    assert len(record["scout_graph"]["poses"]) == lost.base_nodes            # as of the message before the gap
    assert "scout graph deltas of mission 'cli' follow a message the recording lacks" in caplog.text
