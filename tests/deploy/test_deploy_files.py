"""The shipped robot / base station manifests and Zenoh configs: edges, endpoints, and what the launcher runs."""

import json
from pathlib import Path

import pytest
import zenoh

from scoutworker.launch.launcher import Launcher, loopback_of, resolve_endpoints
from scoutworker.launch.manifest import ManifestError, check_edges, load_manifest, load_peers, parse_manifest

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def test_robot_and_base_edges_close_only_together():
    robot, base = load_manifest(DEPLOY / "robot.yaml"), load_manifest(DEPLOY / "base.yaml")
    check_edges([robot, base])
    assert list(robot.processes) == ["router", "bridge", "mapper", "planner"]
    assert list(base.processes) == ["router", "validator", "recorder", "foxglove"]
    assert robot.hosts() == {"robot"} and base.hosts() == {"base"}
    assert robot.peers == (DEPLOY / "base.yaml",) and base.peers == (DEPLOY / "robot.yaml",)
    assert [m.name for m in load_peers(robot)] == ["base"]
    with pytest.raises(ManifestError) as err:
        check_edges(robot)
    assert str(err.value) == "bridge subscribes to mission (sw.MissionSpec/2) but no process publishes it"
    with pytest.raises(ManifestError) as err:
        check_edges(base)
    assert str(err.value) == "validator subscribes to map/patch (sw.MapPatch/2) but no process publishes it"


def test_peers_must_be_a_list_of_paths():
    with pytest.raises(ManifestError) as err:
        parse_manifest("peers: base.yaml\nprocesses:\n  router: {host: base}\n")
    assert str(err.value) == "<manifest>: peers: must be a list of manifest paths"


def test_launch_with_a_missing_peer_exits_2(tmp_path, capsys):
    from scoutworker.cli import main
    path = tmp_path / "robot.yaml"
    path.write_text("peers: [base.yaml]\nprocesses:\n  router: {host: base}\n")
    assert main(["launch", str(path)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"scoutworker: cannot read manifest {tmp_path / 'base.yaml'}: No such file or directory"]


@pytest.mark.parametrize("name, mode, connect, listen", [
    ("local", "client", ["tcp/127.0.0.1:7447"], {"router": ["tcp/127.0.0.1:7447"], "peer": [], "client": []}),
    ("base", "router", {"router": [], "peer": ["tcp/127.0.0.1:7447"], "client": ["tcp/127.0.0.1:7447"]},
     {"router": ["tcp/0.0.0.0:7447"], "peer": [], "client": []}),
    ("robot", "client", ["tcp/192.168.1.10:7447"], {"router": [], "peer": [], "client": []}),
])
def test_zenoh_configs_parse(name, mode, connect, listen):
    conf = zenoh.Config.from_file(str(DEPLOY / f"zenoh-{name}.json5"))
    get = lambda key: json.loads(conf.get_json(key))               # noqa: E731
    assert get("mode") == mode
    assert get("connect/endpoints") == connect
    assert get("listen/endpoints") == listen
    assert get("scouting/multicast/enabled") is False
    # a link is compressed only where both of its ends ask: every config of the robot and of the base does
    assert get("transport/unicast/compression/enabled") is (name != "local")


def test_the_secure_robot_compresses_its_link_as_the_plain_one_does():
    conf = zenoh.Config.from_file(str(DEPLOY / "zenoh-secure-robot.json5"))
    assert json.loads(conf.get_json("transport/unicast/compression/enabled")) is True


def test_manifests_name_their_zenoh_configs():
    assert load_manifest(DEPLOY / "base.yaml").zenoh == {"listen": ["tcp/0.0.0.0:7447"],
                                                         "config": str(DEPLOY / "zenoh-base.json5")}
    assert load_manifest(DEPLOY / "robot.yaml").zenoh == {"listen": ["tcp/127.0.0.1:7448"],
                                                          "config": str(DEPLOY / "zenoh-robot.json5")}


@pytest.mark.parametrize("manifest, flags, expected", [
    ("base.yaml", {}, ("tcp/0.0.0.0:7447", "tcp/127.0.0.1:7447")),
    ("base.yaml", {"listen": "tcp/10.0.0.1:7000"}, ("tcp/10.0.0.1:7000", "tcp/10.0.0.1:7000")),
    # the robot's own router, on loopback; the base's endpoint is its uplink (zenoh-robot.json5, or --connect)
    ("robot.yaml", {}, ("tcp/127.0.0.1:7448", "tcp/127.0.0.1:7448")),
    ("local.yaml", {}, ("tcp/127.0.0.1:7447", "tcp/127.0.0.1:7447")),
    ("local.yaml", {"listen": "tcp/0.0.0.0:7500"}, ("tcp/0.0.0.0:7500", "tcp/127.0.0.1:7500")),
])
def test_endpoints_from_flags_and_manifest(manifest, flags, expected):
    assert resolve_endpoints(load_manifest(DEPLOY / manifest), **flags) == expected


def test_manifest_without_zenoh_block_uses_the_default_endpoint():
    m = parse_manifest("processes:\n  router: {host: base}\n")
    assert resolve_endpoints(m) == ("tcp/127.0.0.1:7447", "tcp/127.0.0.1:7447")


@pytest.mark.parametrize("listen, connect", [
    ("tcp/0.0.0.0:7447", "tcp/127.0.0.1:7447"), ("tcp/[::]:7447", "tcp/[::1]:7447"),
    ("tcp/10.1.2.3:7447", "tcp/10.1.2.3:7447"), ("udp/0.0.0.0:7447#iface=eth0", "udp/127.0.0.1:7447#iface=eth0"),
])
def test_loopback_of_a_listen_endpoint(listen, connect):
    assert loopback_of(listen) == connect


def test_launcher_command_lines_of_robot_and_base():
    base = load_manifest(DEPLOY / "base.yaml")
    config = str(DEPLOY / "zenoh-base.json5")
    launcher = Launcher(base, endpoint="tcp/127.0.0.1:7447", listen="tcp/0.0.0.0:7447", record="s.mcap")
    argv = {c.spec.name: c.argv[1:] for c in launcher.children}
    assert argv["router"] == ["-m", "scoutworker.services.router", "--log-level", "INFO",
                              "--listen", "tcp/0.0.0.0:7447",
                              "--config", config]
    assert argv["recorder"] == ["-m", "scoutworker.services.recorder", "--log-level", "INFO", "-o", "s.mcap",
                                "--overwrite",
                                "--mission", "default", "--mode", "client", "--connect", "tcp/127.0.0.1:7447",
                                "--config", config]
    robot_config = str(DEPLOY / "zenoh-robot.json5")
    robot = Launcher(load_manifest(DEPLOY / "robot.yaml"), endpoint="tcp/127.0.0.1:7448", listen="tcp/127.0.0.1:7448",
                     uplink="tcp/10.0.0.1:7447")
    argv = {c.spec.name: c.argv[1:] for c in robot.children}
    assert argv["router"] == ["-m", "scoutworker.services.router", "--log-level", "INFO",
                              "--listen", "tcp/127.0.0.1:7448", "--connect", "tcp/10.0.0.1:7447",
                              "--config", robot_config]
    assert argv["bridge"] == ["-m", "scoutworker.services.bridge", "--log-level", "INFO",
                              "--mission", "default", "--mode", "client", "--connect", "tcp/127.0.0.1:7448",
                              "--config", robot_config]
