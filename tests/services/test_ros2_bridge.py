"""The ros2 bridge: a ROS 2 robot on Zenoh (zenoh-bridge-ros2dds keys, CDR) as the scout. Unit checks of its
conversions, then whole missions against a stand-in robot (SimpleSim behind LaserScan, tf and Path at 10 Hz)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

from scoutworker.protocol.ros2 import (
    LASER_SCAN,
    PATH,
    Pose2D,
    RosCodec,
    RosDecodeError,
    TfBuffer,
    compose,
    rmw_zenoh_key,
    ros2dds_key,
)
from scoutworker.protocol.session import free_tcp_endpoint
from scoutworker.sim.scenario import load_scenario

pytest.importorskip("rosbags")                 # the ros extra (installed by the test extra)


def test_topic_keys_follow_zenoh_bridge_ros2dds_and_rmw_zenoh():
    assert ros2dds_key("/scan") == "scan" and ros2dds_key("/scan", "robot1") == "robot1/scan"
    assert ros2dds_key("/robot/tf_static", "/ns/") == "ns/robot/tf_static"
    for bad in ("/sc an", "/1scan", "", "/a//b", "/a/*"):
        with pytest.raises(ValueError, match="not a ROS 2 name"):
            ros2dds_key(bad)
    codec = RosCodec()
    # the type hash rmw_zenoh puts in its keys, as ROS 2 Jazzy reports it for std_msgs/msg/String
    assert codec.type_hash("std_msgs/msg/String") == \
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    assert rmw_zenoh_key("/chatter", "std_msgs/msg/String", "*", 17) == "17/chatter/std_msgs::msg::dds_::String_/*"


def test_cdr_messages_round_trip_and_garbage_is_one_line():
    c = RosCodec()
    path = c.path(1_500_000_000_123, "map", [(1.0, 2.0, 0.5), (3.0, 4.0, -1.0)])
    back = c.decode(c.encode(path, PATH), PATH)
    assert back.header.frame_id == "map" and len(back.poses) == 2
    assert back.poses[1].pose.position.x == 3.0
    assert c.encode(path, PATH)[:4] == b"\x00\x01\x00\x00"            # CDR little endian encapsulation
    for garbage in (b"", b"\x00\x01\x00\x00\xff\xff\xff\x7f", os.urandom(64)):
        with pytest.raises(RosDecodeError, match="sensor_msgs/msg/LaserScan: not valid CDR"):
            c.decode(garbage, LASER_SCAN)


def test_the_tf_buffer_chains_frames_and_interpolates_between_stamps():
    tf = TfBuffer()
    tf.set("map", "odom", 0, Pose2D(1.0, 0.0, 0.0), static=True)
    tf.set("base_link", "laser", 0, Pose2D(0.2, 0.0, 0.0), static=True)
    tf.set("odom", "base_link", 1_000, Pose2D(0.0, 0.0, 0.0))
    tf.set("odom", "base_link", 2_000, Pose2D(2.0, 0.0, math.pi / 2))
    mid = tf.lookup("map", "laser", 1_500)
    assert (mid.x, mid.y, mid.yaw) == pytest.approx((1.0 + 1.0 + 0.2 * math.cos(math.pi / 4),
                                                     0.2 * math.sin(math.pi / 4), math.pi / 4))
    end = tf.lookup("map", "laser", 2_000)
    assert (end.x, end.y, end.yaw) == pytest.approx((3.0, 0.2, math.pi / 2))
    assert tf.lookup("map", "laser", 2_000 + 10**9) is None            # beyond the newest, past the tolerance
    assert tf.lookup("map", "wheel", 1_500) is None                    # no such frame
    assert tf.lookup("odom", "base_link", 1_000).x == 0.0
    assert compose(Pose2D(1, 1, math.pi), Pose2D(1, 0, 0)).x == pytest.approx(0.0)
    # what a robot may send that is no transform: not kept
    assert not tf.set("odom", "base_link", 3_000, Pose2D(float("nan"), 0.0, 0.0))
    assert not tf.set("odom", "base_link", 1_900, Pose2D(9.0, 9.0, 0.0))          # out of order
    assert tf.lookup("map", "base_link", 2_000).x == pytest.approx(3.0)
    # a clock that jumps back a second or more starts the frame's history again, as tf2 does
    assert tf.set("odom", "base_link", 2_000 - 10**9, Pose2D(5.0, 0.0, 0.0))
    assert tf.lookup("map", "base_link", 2_000 - 10**9).x == pytest.approx(6.0)


def _bridge(sensor_range=5.0, **settings):
    """A ros2 bridge node on a stub bus and link, for its conversions."""
    from scoutworker.services.bridge.ros2 import Ros2BridgeNode

    class Stub:
        codec = RosCodec()
        dropped = 0

        def subscribe(self, *a):
            return None

        def publish(self, *a):
            return None

    bus = SimpleNamespace(subscribe=lambda *a: None, publish=lambda *a: None, stats=None)
    node = Ros2BridgeNode(bus, SimpleNamespace(mission="m", scout_goal="g", status="s", node_state="n",
                                               scan="sc", name="m"), link=Stub(), **settings)
    node.range_m = sensor_range
    return node


def test_a_real_lidars_beams_are_read_as_rep_117_says():
    """+inf: nothing within range (kept as inf); NaN, -inf and values outside range_min..range_max: no
    information (dropped); a return beyond the mission's sensor range: no return within it. Angles of no lidar
    are refused."""
    node = _bridge(sensor_range=5.0)
    c = RosCodec()
    ranges = np.array([1.0, np.inf, np.nan, -np.inf, 0.01, 7.0, 4.5, 12.0], dtype=np.float32)
    scan = c.msg(LASER_SCAN, header=c.header(0, "laser"), angle_min=-0.5, angle_max=0.2, angle_increment=0.1,
                 time_increment=0.0, scan_time=0.1, range_min=0.05, range_max=10.0, ranges=ranges,
                 intensities=np.zeros(0, dtype=np.float32))
    angles, r, range_max = node.beams(scan, laser_yaw=1.0)
    assert range_max == 5.0
    assert r.tolist() == [1.0, np.inf, np.inf, 4.5]
    assert angles == pytest.approx(np.float32(1.0 + np.array([-0.5, -0.4, 0.0, 0.1])))
    for bad in (dict(angle_min=float("nan")), dict(angle_increment=1e308), dict(angle_increment=3.0)):
        fields = dict(angle_min=-0.5, angle_increment=0.1) | bad
        with pytest.raises(ValueError, match="not those of a lidar"):
            node.beams(c.msg(LASER_SCAN, header=c.header(0, "laser"), angle_max=0.2, time_increment=0.0,
                             scan_time=0.1, range_min=-1.0, range_max=10.0, ranges=ranges,
                             intensities=np.zeros(0, dtype=np.float32), **fields), laser_yaw=0.0)


def _tf(c: RosCodec, stamp_ns: int, x: float):
    from scoutworker.protocol.ros2 import TF_MESSAGE
    return c.msg(TF_MESSAGE, transforms=[c.msg(
        "geometry_msgs/msg/TransformStamped", header=c.header(stamp_ns, "map"), child_frame_id="base_link",
        transform=c.msg("geometry_msgs/msg/Transform",
                        translation=c.msg("geometry_msgs/msg/Vector3", x=x, y=0.0, z=0.0),
                        rotation=c.msg("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0)))])


def _laser(c: RosCodec, stamp_ns: int):
    return c.msg(LASER_SCAN, header=c.header(stamp_ns, "base_link"), angle_min=-0.4, angle_max=0.3,
                 angle_increment=0.1, time_increment=0.0, scan_time=0.1, range_min=0.05, range_max=10.0,
                 ranges=np.full(8, 2.0, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32))


def _drive(node, c: RosCodec, ticks: range, *, place_every_tick: bool = True) -> None:
    """The base along x at 1 m/s, /tf at 20 Hz and a scan every 4th tick (0.2 m apart)."""
    from scoutworker.protocol.ros2 import TF_MESSAGE
    for i in ticks:
        stamp = 10**9 + i * 50_000_000
        node._take("/tf", TF_MESSAGE, _tf(c, stamp, 0.05 * i))
        if i % 4 == 0:
            node._take("/scan", LASER_SCAN, _laser(c, stamp))
        if place_every_tick:
            node._place_scans()


def _paced(node, sent: list) -> None:
    """The planner's part: a goal after each arrival, until no held scan is left (each goal must release some)."""
    from scoutworker.protocol.messages import ScoutGoal
    for _ in range(len(node._held) + 1):
        if not node._held:
            return
        before = len(sent)
        node._place_scans()
        assert len(sent) == before                                     # no goal out: nothing more
        node._on_goal("g", ScoutGoal(mission="m", stamp_ns=1, seq=node.seq, node_id=1, path=np.zeros((1, 3))))
        node._place_scans()
        batch = [s.arrived for s in sent[before:]]
        if node._held:                                                 # 0.2 m a scan, the next arrival 1 m on
            assert batch == [False] * 4 + [True]
        else:
            assert not any(batch)                                      # the drive's last stretch, no arrival
    raise AssertionError("held scans left after as many goals as there were scans")


def _recorded_node():
    node = _bridge(drive="recorded")
    sent: list = []
    node.bus = SimpleNamespace(publish=lambda key, msg: sent.append(msg), subscribe=lambda *a: None, stats=None)
    return node, sent


def test_a_recorded_drive_played_before_the_mission_keeps_every_scan():
    """A bag played before the mission starts: its transforms run far past what the tf history holds (200 per
    frame), so each scan is placed as it comes, with the transforms at its stamp, and held. Once the mission
    starts the planner paces them: the first scan, then at each goal the scans up to the next arrival (the base
    1 m on), none while no goal is out; every scan, in order."""
    node, sent = _recorded_node()
    c = RosCodec()
    _drive(node, c, range(800))                                        # 40 s at 20 Hz
    assert node.tf.lookup("map", "base_link", 10**9) is None          # the premise: the first stamps are gone
    assert sent == []
    node.started, node.spec = True, SimpleNamespace()
    node._place_scans()
    node._place_scans()
    assert [s.frame for s in sent] == [0] and sent[0].arrived        # the start's scan; the planner decides
    _paced(node, sent)
    assert [s.frame for s in sent] == list(range(200)) and node.skipped["no transform"] == 0
    assert [s.pose[0] for s in sent] == pytest.approx([0.2 * k for k in range(200)])
    assert [s.seq for s in sent if s.arrived] == list(range(40))


def test_a_recorded_drive_read_in_one_poll_keeps_every_scan():
    """A bag played as fast as it can be: one poll of the link brings 800 transforms, four times what the tf history
    holds, before the bridge places anything; each scan is placed with the transforms of its time as the poll is
    read, so none is dropped."""
    node, sent = _recorded_node()
    c = RosCodec()
    payloads: list = []
    _drive(SimpleNamespace(_take=lambda topic, typename, msg: payloads.append((topic, typename, msg)),
                           _place_scans=lambda: None), c, range(800))
    node.link.poll = lambda: [(topic, typename, b"") for topic, typename, _ in payloads]
    decoded = iter(payloads)
    node.codec = SimpleNamespace(decode=lambda payload, typename: next(decoded)[2])
    node.tick()
    assert node.skipped["no transform"] == 0 and len(node._held) == 200
    node.link.poll = lambda: []
    node.started, node.spec = True, SimpleNamespace()
    node._place_scans()
    _paced(node, sent)
    assert [s.frame for s in sent] == list(range(200))


def test_a_recorded_drive_that_pauses_goes_on_when_its_scans_come_again():
    """No scan for ``drive_end_s``: the goal under way is answered as refused (the drive has ended). Scans that come
    after it resume the drive: the next goals are answered by them, every scan in order."""
    from scoutworker.protocol.messages import ScoutGoal
    node, sent = _recorded_node()
    node.drive_end_s = 0.05
    node.link.poll = lambda: []
    c = RosCodec()
    node.started, node.spec = True, SimpleNamespace()

    def goal():
        node._on_goal("g", ScoutGoal(mission="m", stamp_ns=1, seq=node.seq, node_id=1, path=np.zeros((1, 3))))

    _drive(node, c, range(0, 45))                                      # 2.2 m: 12 scans
    node._place_scans()
    _paced(node, sent)                                                 # the last scan leaves a goal out
    time.sleep(0.1)
    node.tick()
    assert node.drive_over and sent[-1].error == "the recorded drive has ended" and not sent[-1].motion_ok
    ended = len(sent)
    _drive(node, c, range(48, 125))                                    # the drive goes on: 20 scans more
    assert not node.drive_over
    goal()                                                             # the planner's answer to the refusal
    node._place_scans()
    _paced(node, sent)
    placed = [s for s in sent if s.error != "the recorded drive has ended"]
    assert [s.frame for s in placed] == list(range(32))
    assert [s.pose[0] for s in placed] == pytest.approx([0.2 * k for k in range(32)])
    assert sum(s.arrived for s in sent[ended:]) == 4                   # 1 m a goal, the last 0.2 m short


SCENARIOS = os.path.join(os.path.dirname(__file__), "..", "..", "sim", "scenarios")


class Streamed:
    """One mission over Zenoh processes (``scoutworker launch local``, recorded), its bridge streaming: SimpleSim in
    the bridge's streaming mode, or the ros2 bridge with a stand-in robot beside it on the same router."""

    def __init__(self, tmp_path, name: str, robot: str, speed: float):
        self.name, self.robot = name, robot
        self.path = os.path.join(SCENARIOS, f"{name}.yaml")
        self.out, self.bag = tmp_path / f"{name}-{robot}.json", tmp_path / f"{name}-{robot}.mcap"
        endpoint = free_tcp_endpoint()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        params = ["bridge.robot=ros2"] if robot == "ros2" else ["bridge.scan_mode=streaming",
                                                               "bridge.scan_rate_hz=10", f"bridge.speed_m_s={speed}"]
        self.launch = subprocess.Popen(
            [sys.executable, "-m", "scoutworker", "launch", "local", "--listen", endpoint, "--scenario", self.path,
             *[a for p in params for a in ("--param", p)], "--result", str(self.out), "--record", str(self.bag),
             "--quiet", "--timeout", "200", "--stall", "60"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        self.robot_proc = None
        if robot == "ros2":
            self.robot_proc = subprocess.Popen(
                [sys.executable, "-m", "scoutworker.ros2_robot", self.path, "--connect", endpoint, "--rate-hz", "10",
                 "--speed-m-s", str(speed), "--turn-rate", "20"],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)

    def wait(self) -> tuple[dict, str, str]:
        try:
            _, err = self.launch.communicate(timeout=240)
        finally:
            robot_err = ""
            if self.robot_proc is not None:
                self.robot_proc.terminate()
                try:
                    robot_err = self.robot_proc.communicate(timeout=15)[1]
                except subprocess.TimeoutExpired:
                    self.robot_proc.kill()
                    robot_err = self.robot_proc.communicate()[1]
        assert self.launch.returncode == 0, f"{self.name} {self.robot}: " + err[-3000:] + robot_err[-2000:]
        return json.loads(self.out.read_text()), err, robot_err

    def recorded(self):
        """The scans and patches of the recording."""
        from mcap.reader import make_reader

        from scoutworker.protocol.codec import decode
        from scoutworker.protocol.messages import MapPatch, ScoutScan
        scans, patches = [], []
        with open(self.bag, "rb") as f:
            for _, _, message in make_reader(f).iter_messages():
                msg = decode(message.data)
                if isinstance(msg, ScoutScan):
                    scans.append(msg)
                elif isinstance(msg, MapPatch):
                    patches.append(msg)
        return scans, patches


@pytest.mark.slow
def test_a_ros2_robot_as_the_scout_validates_what_the_sim_bridge_does(tmp_path, route_feasible):
    """Two missions at once, each over processes of its own, scans at 10 Hz of the wall clock: the ros2 bridge
    with the stand-in ROS 2 robot (SimpleSim behind /scan with its laser 0.1 m ahead of the base and 2 % NaN beams,
    /tf, following /plan), and the sim bridge's own streaming mode, on single_passage. Each validates a worker
    route round by the wide gap, as the sim bridge does in lock-step (test_mission.py); no scan is dropped between
    bridge and mapper (the recording holds every frame and a patch of it). indoor is not here: streamed, it does
    not validate every time (README, "A ROS 2 robot as the scout")."""
    from scoutworker.sim.generate import build

    from .test_mission import _crosses, _dense

    runs = [Streamed(tmp_path, "single_passage", "ros2", 6.0), Streamed(tmp_path, "single_passage", "sim", 8.0)]
    results = [run.wait() for run in runs]
    for run, (got, err, robot_err) in zip(runs, results):
        sc = load_scenario(run.path)
        label = f"{run.name} ({run.robot}): {got['status']}, {got['termination']}, {got['iterations']} iterations"
        assert got["status"] == "validated", label
        fp = sc.worker_footprint
        assert route_feasible(got["route"], sc.world, fp.length_m, fp.width_m), label
        assert got["iterations"] > 3 and got["scout_distance_m"] > 10, label
        assert "never arrived" not in err and "dropping a scan" not in err, label
        scans, patches = run.recorded()
        frames = [s.frame for s in scans]
        assert frames and set(frames) == set(range(max(frames) + 1)), label
        assert {p.frame for p in patches} >= set(frames), label
        assert len(scans) > 2 * sum(s.arrived for s in scans), label
        if run.robot == "ros2":
            assert "stand-in ROS 2 robot" in robot_err, label
            assert all(s.sensor_offset == pytest.approx((0.1, 0.0, 0.0)) for s in scans), label
        if run.name == "single_passage":
            route = _dense(got["route"])
            assert not any(_crosses(route, p) for p in build(run.name).features["narrow_passages"]), label
            assert any(_crosses(route, g) for g in build(run.name).features["wide_gaps"]), label


def test_a_bad_ros_flag_is_one_line_and_exit_2():
    proc = subprocess.run([sys.executable, "-m", "scoutworker", "run", "bridge", "--robot", "ros3"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "invalid choice: 'ros3'" in proc.stderr

