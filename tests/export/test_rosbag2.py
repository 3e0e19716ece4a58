"""scoutworker export --rosbag2: a recorded mission written as a ROS 2 bag, read back with ``rosbags``' own reader
and CDR deserialiser, and compared with the mission itself."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from scoutworker.cli import main
from scoutworker.export.rosbag2 import TOPICS, export_rosbag2
from scoutworker.protocol.codec import decode
from scoutworker.protocol.messages import MissionSpec, ScoutGoal
from scoutworker.services.recorder import iter_recorded

STORE = get_typestore(Stores.ROS2_HUMBLE)


def _read(bag: Path) -> dict[str, list]:
    """Topic -> [(bag time, message)], deserialised from the bag's connections."""
    out: dict[str, list] = {}
    with Reader(bag) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
        for connection, t_ns, raw in reader.messages():
            out.setdefault(connection.topic, []).append((t_ns, STORE.deserialize_cdr(raw, connection.msgtype)))
    return out


def _stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def test_the_bag_holds_the_same_map_scans_and_routes(recorded, tmp_path):
    path, nodes, collector, scans = recorded
    out = tmp_path / "bag"
    summary = export_rosbag2(path, out, map_period_s=0.0)
    assert (out / "metadata.yaml").is_file() and not list(tmp_path.glob(".*partial*"))
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] and all((out / p).is_file() for p in meta["relative_file_paths"])
    assert not any(b".partial" in f.read_bytes() for f in out.iterdir())      # every name is the bag's own
    bag = _read(out)
    assert {t: len(v) for t, v in bag.items()} == {t: n for t, n in summary.written.items() if n}
    # the map: the mapper's final grid, cell for cell, with the geometry of its spec
    spec = nodes["planner"].planner.spec
    grid = nodes["mapper"].grid
    last = bag["/map"][-1][1]
    assert (last.info.height, last.info.width) == grid.shape and last.header.frame_id == "map"
    assert last.info.resolution == pytest.approx(spec.resolution_m, rel=1e-6)        # float32 in ROS
    assert (last.info.origin.position.x, last.info.origin.position.y) == pytest.approx(tuple(spec.origin_xy_m))
    np.testing.assert_array_equal(last.data.reshape(grid.shape), grid)
    # every scan: a pose, a transform and its beams in base_link (the recorded angles are in map)
    assert len(bag["/tf"]) == len(bag["/scout/pose"]) == len(scans)
    for (t_ns, tf), (_, pose), scan in zip(bag["/tf"], bag["/scout/pose"], scans):
        (transform,) = tf.transforms
        assert (transform.header.frame_id, transform.child_frame_id) == ("map", "base_link")
        assert _stamp_ns(transform.header) == t_ns
        x, y, yaw = scan.pose
        assert (transform.transform.translation.x, transform.transform.translation.y) == pytest.approx((x, y))
        q = pose.pose.orientation
        assert 2 * math.atan2(q.z, q.w) == pytest.approx(math.remainder(yaw, 2 * math.tau), abs=1e-9)
    beams = sum(len(m.ranges) for _, m in bag["/scan"])
    assert beams == sum(len(s.ranges_m) for s in scans)
    first = bag["/scan"][0][1]
    assert first.header.frame_id == "base_link" and first.range_max == pytest.approx(scans[0].range_max_m)
    angles = first.angle_min + first.angle_increment * np.arange(len(first.ranges))
    np.testing.assert_allclose(angles, np.asarray(scans[0].angles_rad)[:len(angles)] - scans[0].pose[2], atol=1e-6)
    np.testing.assert_array_equal(first.ranges, np.asarray(scans[0].ranges_m)[:len(first.ranges)])
    # the validated route, the goals and the scout's plans
    route = bag["/worker/route"][-1][1]
    np.testing.assert_allclose([(p.pose.position.x, p.pose.position.y) for p in route.poses], collector.route.route)
    recorded_msgs = [decode(r.data) for _, r in iter_recorded(path)]
    mission = next(m for m in recorded_msgs if isinstance(m, MissionSpec))
    goals = [(p.position.x, p.position.y) for p in bag["/goals"][0][1].poses]
    start = tuple(mission.scenario["worker"]["start"][:2])
    assert goals == pytest.approx([start, *map(tuple, mission.scenario["goals"])])
    plans = [m for m in recorded_msgs if isinstance(m, ScoutGoal) and len(m.path)]
    assert len(bag["/scout/plan"]) == len(plans)
    np.testing.assert_allclose([(p.pose.position.x, p.pose.position.y) for p in bag["/scout/plan"][0][1].poses],
                               plans[0].path[:, :2])


def test_whole_maps_come_at_a_bounded_rate_and_the_last_is_kept(recorded, tmp_path):
    path, nodes, *_ = recorded
    every = export_rosbag2(path, tmp_path / "every", map_period_s=0.0).written["/map"]
    export_rosbag2(path, tmp_path / "hourly", map_period_s=3600.0)
    hourly = _read(tmp_path / "hourly")
    assert every > 2 and len(hourly["/map"]) == 2                                # the first and the last
    np.testing.assert_array_equal(hourly["/map"][-1][1].data.reshape(nodes["mapper"].grid.shape),
                                  nodes["mapper"].grid)


def test_the_command_writes_a_bag_replaces_only_a_bag_and_refuses_in_one_line(recorded, tmp_path, capsys):
    path, *_ = recorded
    out = tmp_path / "bag"
    assert main(["export", "--rosbag2", str(path), str(out)]) == 0
    said = capsys.readouterr().out
    assert said.startswith(f"wrote {out}: mission fx: /map ") and ", /worker/route " in said
    assert main(["export", "--rosbag2", str(path), str(out)]) == 2
    assert capsys.readouterr().err.strip() == f"scoutworker: {out} exists (--overwrite replaces it)"
    assert main(["export", "--rosbag2", str(path), str(out), "--overwrite"]) == 0
    capsys.readouterr()
    other = tmp_path / "not_a_bag"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    assert main(["export", "--rosbag2", str(path), str(other), "--overwrite"]) == 2
    assert capsys.readouterr().err.strip() == f"scoutworker: {other} exists and is not a ROS 2 bag: not replaced"
    assert (other / "keep.txt").read_text() == "mine"
    assert main(["export", "--rosbag2", str(tmp_path / "nothing.mcap"), str(tmp_path / "b2")]) == 2
    assert not (tmp_path / "b2").exists()


def test_a_laser_off_the_base_gets_its_own_frame_and_its_beams_end_where_they_did(tmp_path):
    """A ROS 2 robot's scan (sensor_offset: the laser's mount on the base) is written in frame ``laser``, with the
    mount as a transform on ``base_link``: composed, each beam ends where the recorded one did in the map."""
    from scoutworker.mission import mission_spec
    from scoutworker.protocol.bus import InProcessBus
    from scoutworker.protocol.keys import MissionKeys
    from scoutworker.protocol.messages import ScoutScan
    from scoutworker.services.recorder import Recorder
    from scoutworker.sim.scenario import load_scenario, scenario_path
    keys, bus = MissionKeys("laser"), InProcessBus()
    spec = mission_spec(load_scenario(scenario_path("single_passage")), keys, method="ours", seed=0, start_index=0)
    angles = np.array([0.3, 0.8, 1.3], dtype=np.float32)                       # in map
    scan = ScoutScan(mission=keys.name, stamp_ns=1, run=spec.run, seq=0, pose=(4.0, 12.0, 0.5),
                     angles_rad=angles, ranges_m=np.array([1.0, 2.0, 3.0], dtype=np.float32), range_max_m=5.0,
                     scout_distance_m=0.0, motion_ok=True, error="", frame=0, arrived=True,
                     sensor_offset=(0.2, -0.1, 0.3))
    path = tmp_path / "one.mcap"
    with Recorder(bus, path, keys=(keys.all,)):
        bus.publish(keys.mission, spec)
        bus.publish(keys.scan, scan)
        bus.spin()
    export_rosbag2(path, tmp_path / "bag", map_period_s=0.0)
    bag = _read(tmp_path / "bag")
    (_, tf), = bag["/tf"]
    (_, laser_scan), = bag["/scan"]
    frames = {t.child_frame_id: t for t in tf.transforms}
    assert set(frames) == {"base_link", "laser"} and frames["laser"].header.frame_id == "base_link"
    assert laser_scan.header.frame_id == "laser"

    def planar(t):
        q = t.transform.rotation
        return t.transform.translation.x, t.transform.translation.y, 2 * math.atan2(q.z, q.w)
    bx, by, byaw = planar(frames["base_link"])
    lx, ly, lyaw = planar(frames["laser"])
    ox, oy = bx + math.cos(byaw) * lx - math.sin(byaw) * ly, by + math.sin(byaw) * lx + math.cos(byaw) * ly
    beam = laser_scan.angle_min + laser_scan.angle_increment * np.arange(len(laser_scan.ranges)) + byaw + lyaw
    ends = np.column_stack([ox + laser_scan.ranges * np.cos(beam), oy + laser_scan.ranges * np.sin(beam)])
    sx, sy, _ = scan.sensor_pose
    want = np.column_stack([sx + scan.ranges_m * np.cos(angles), sy + scan.ranges_m * np.sin(angles)])
    np.testing.assert_allclose(ends, want, atol=1e-5)


class _Raw:
    """A bus that keeps what is published raw."""

    def __init__(self):
        self.sent: list[tuple[str, bytes]] = []

    def publish_raw(self, key: str, data: bytes) -> None:
        self.sent.append((key, bytes(data)))


def test_a_bag_plays_as_a_ros2_robot_sends_it(recorded, tmp_path):
    """``replay BAG_DIR``: the robot's topics of the bag, CDR bytes unchanged, on zenoh-bridge-ros2dds keys, in bag
    time order; the bag's other topics (its /map, /scout/plan) are not played."""
    from scoutworker.protocol.ros2 import LASER_SCAN, TF_MESSAGE, RosCodec
    from scoutworker.services.recorder.rosbag2_play import play_rosbag2

    path, *_ = recorded
    export_rosbag2(path, tmp_path / "bag")
    read = _read(tmp_path / "bag")
    bus = _Raw()
    assert play_rosbag2(tmp_path / "bag", bus, rate=0, namespace="robot1") == len(read["/scan"]) + len(read["/tf"])
    assert {key for key, _ in bus.sent} == {"robot1/scan", "robot1/tf"}
    codec = RosCodec()
    scans = [codec.decode(data, LASER_SCAN) for key, data in bus.sent if key == "robot1/scan"]
    assert [list(s.ranges) for s in scans] == [list(m.ranges) for _, m in read["/scan"]]
    stamps = [_stamp_ns(codec.decode(d, LASER_SCAN).header) if k.endswith("scan") else
              _stamp_ns(codec.decode(d, TF_MESSAGE).transforms[0].header) for k, d in bus.sent]
    assert stamps == sorted(stamps)
    later = _Raw()
    offset_s = (read["/scan"][-1][0] - read["/scan"][0][0]) / 1e9 / 2
    assert 0 < play_rosbag2(tmp_path / "bag", later, rate=0, start_offset_s=offset_s) < len(bus.sent)


def test_a_bag_that_cannot_be_played_is_one_line_and_exit_2(recorded, tmp_path, capsys):
    from scoutworker.services.recorder.rosbag2_play import BagPlayError, check_bag

    path, *_ = recorded
    bag = tmp_path / "bag"
    export_rosbag2(path, bag)
    with pytest.raises(BagPlayError, match=r"none of /odom in the bag \(it has /goals, /map, /scan"):
        check_bag(bag, ["/odom"])
    with pytest.raises(BagPlayError, match="not a ROS 2 name"):
        check_bag(bag, ["/sc an"])
    plain = tmp_path / "plain"
    plain.mkdir()
    with pytest.raises(BagPlayError, match="not a ROS 2 bag"):
        check_bag(plain)
    (plain / "metadata.yaml").write_text("rosbag2_bagfile_information: [")
    with pytest.raises(BagPlayError, match="cannot read the bag: "):
        check_bag(plain)
    cases = [([str(bag), "--topics", "/odom"], "none of /odom in the bag"),
             ([str(bag), "--loop"], "--keys and --loop are for MCAP recordings"),
             ([str(path), "--topics", "/scan"], "--topics and --ros-namespace are for ROS 2 bags")]
    for argv, said in cases:
        # each fails before it connects: no router is needed
        assert main(["replay", *argv, "--connect", "tcp/127.0.0.1:9"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("scoutworker: ") and said in err and "\n" not in err


def _launch(args: list[str], env: dict) -> tuple[subprocess.Popen, list[str], threading.Event]:
    """``scoutworker launch ARGS`` with its stderr read on a thread: (process, lines so far, set once the bridge
    is ready)."""
    proc = subprocess.Popen([sys.executable, "-m", "scoutworker", "launch", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:
        for line in proc.stderr:
            lines.append(line)
            if "bridge ready on mission" in line:
                ready.set()
    threading.Thread(target=read, daemon=True).start()
    return proc, lines, ready


@pytest.mark.slow
def test_a_ros2_bag_of_a_drive_played_into_the_live_services_gives_its_route(recorded, tmp_path):
    """A drive recorded before, as a ROS 2 bag: the recorded single_passage mission exported with ``export
    --rosbag2``; the bag (/scan, /tf) is played by ``scoutworker replay BAG`` into live services whose ros2 bridge
    takes a recorded drive (``--drive recorded``: nobody follows the planner's paths, the drive's scans answer
    them), played as fast as it can be (``--rate 0``): the bridge holds the scans for the planner, so the mission
    is the recorded one, decision for decision, whatever the timing: the same arrivals, scout path and route, a
    worker route round by the wide gap, certified on the ground truth."""
    from scoutworker.protocol.session import free_tcp_endpoint
    from scoutworker.sim.generate import build
    from scoutworker.sim.scenario import load_scenario, scenario_path

    from ..services.conftest import route_feasible_on_truth
    from ..services.test_mission import _crosses, _dense

    path, _, collector, scans = recorded
    export_rosbag2(path, tmp_path / "bag")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    endpoint = free_tcp_endpoint()
    scenario = str(scenario_path("single_passage"))
    proc, lines, ready = _launch(["local", "--listen", endpoint, "--scenario", scenario, "--param",
                                  "bridge.robot=ros2", "--param", "bridge.drive=recorded", "--param",
                                  "bridge.drive_end_s=2", "--result", str(tmp_path / "replayed.json"), "--quiet",
                                  "--timeout", "120", "--stall", "60"], env)
    try:
        assert ready.wait(60), "".join(lines)[-3000:]
        played = subprocess.run([sys.executable, "-m", "scoutworker", "replay", str(tmp_path / "bag"), "--connect",
                                 endpoint, "--delay", "1", "--rate", "0"], capture_output=True, text=True, env=env,
                                timeout=60)
        assert played.returncode == 0, played.stderr[-2000:]
        proc.wait(timeout=150)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = "".join(lines)
    assert proc.returncode == 0, log[-3000:]
    got = json.loads((tmp_path / "replayed.json").read_text())
    sc = load_scenario(scenario)
    label = f"{got['status']}, {got['termination']}, {got['iterations']} iterations, {got['scout_distance_m']:.1f} m"
    assert (collector.route.status, got["status"]) == ("validated", "validated"), label
    fp = sc.worker_footprint
    assert route_feasible_on_truth(got["route"], sc.world, fp.length_m, fp.width_m), label
    route = _dense(got["route"])
    assert not any(_crosses(route, p) for p in build("single_passage").features["narrow_passages"]), label
    assert any(_crosses(route, g) for g in build("single_passage").features["wide_gaps"]), label
    # the scout was where the drive was: every pose the replayed mission passed is one of the recording's
    drove = {tuple(np.round(s.pose[:2], 3)) for s in scans}
    assert {tuple(np.round(p, 3)) for p in got["scout_path"]} <= drove, label
    # paced by the planner, the drive played as fast as it can be gives the recorded mission itself
    assert got["iterations"] == collector.status.iterations, label
    np.testing.assert_allclose(np.array(got["scout_path"])[:, :2], collector.status.scout_path[:, :2], atol=1e-3)
    np.testing.assert_array_equal(np.array(got["route"]), collector.route.route.round(6))
    assert "dropping a scan" not in log and "dropped in this mission" not in log, label
