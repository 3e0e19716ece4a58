"""Launch manifests: the shipped ones validate, broken ones fail with one exact line."""

from pathlib import Path

import pytest

from scoutworker.cli import main
from scoutworker.launch.manifest import ManifestError, check_edges, load_manifest, parse_manifest

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"

MINIMAL = """
processes:
  bridge:
    host: robot
    parameters: {log_level: DEBUG, connect: [tcp/a:1, tcp/b:2], verbose: true, quiet: false}
    publishes: {scout/scan: sw.ScoutScan/2}
  mapper:
    host: robot
    subscribes: {scout/scan: sw.ScoutScan/2, mission: sw.MissionSpec/2}
"""


def test_shipped_local_manifest_validates():
    m = load_manifest(DEPLOY / "local.yaml")
    check_edges(m)
    assert list(m.processes) == ["router", "bridge", "mapper", "planner", "validator", "recorder", "foxglove"]
    assert m.hosts() == {"robot", "base"}
    assert m.processes["recorder"].optional and m.processes["foxglove"].optional
    assert m.zenoh == {"connect": ["tcp/127.0.0.1:7447"]}


def test_parameters_become_flags():
    m = parse_manifest(MINIMAL)
    assert m.processes["bridge"].arguments() == ["--log-level", "DEBUG", "--connect", "tcp/a:1",
                                                 "--connect", "tcp/b:2", "--verbose"]
    assert m.processes["bridge"].module == "scoutworker.services.bridge"


def test_subscription_without_publisher_fails():
    with pytest.raises(ManifestError) as err:
        check_edges(parse_manifest(MINIMAL))
    assert str(err.value) == "mapper subscribes to mission (sw.MissionSpec/2) but no process publishes it"


def test_operator_block_publishes_the_mission():
    text = MINIMAL + "operator:\n  publishes: {mission: sw.MissionSpec/2}\n"
    check_edges(parse_manifest(text))


def test_subscriber_and_publisher_of_different_types_fail():
    text = MINIMAL.replace("subscribes: {scout/scan: sw.ScoutScan/2, mission: sw.MissionSpec/2}",
                           "subscribes: {scout/scan: sw.MapPatch/2}")
    with pytest.raises(ManifestError) as err:
        check_edges(parse_manifest(text))
    assert str(err.value) == "mapper subscribes to scout/scan as sw.MapPatch/2 but bridge publishes sw.ScoutScan/2"


def test_publisher_of_the_wrong_type_fails():
    text = MINIMAL.replace("publishes: {scout/scan: sw.ScoutScan/2}", "publishes: {scout/scan: sw.MapPatch/2}")
    with pytest.raises(ManifestError) as err:
        check_edges(parse_manifest(text))
    assert str(err.value) == "bridge publishes scout/scan as sw.MapPatch/2 but that key carries sw.ScoutScan/2"


def test_edges_checked_across_manifests():
    robot = parse_manifest(MINIMAL)
    base = parse_manifest("processes:\n  router: {host: base}\n"
                          "operator: {publishes: {mission: sw.MissionSpec/2}}\n")
    check_edges([robot, base])


@pytest.mark.parametrize("text, message", [
    ("processes: {navigator: {host: robot}}",
     "<manifest>: unknown service 'navigator' (one of router, bridge, mapper, planner, validator, recorder, foxglove)"),
    ("processes: {bridge: {host: moon}}",
     "<manifest>: processes.bridge.host: must be one of robot, base, got 'moon'"),
    ("processes: {bridge: {host: robot, publishes: {scout/teleport: sw.ScoutScan/2}}}",
     "<manifest>: processes.bridge.publishes: unknown key suffix 'scout/teleport'"),
    ("processes: {bridge: {host: robot, publishes: {scout/scan: sw.Scan/9}}}",
     "<manifest>: processes.bridge.publishes.scout/scan: unknown message type 'sw.Scan/9'"),
    ("processes: {bridge: {host: robot, respawn_limit: -1}}",
     "<manifest>: processes.bridge.respawn_limit: must be an integer >= 0, got -1"),
    ("processes: {bridge: {host: robot, colour: red}}",
     "<manifest>: processes.bridge: unknown field 'colour' (allowed: host, optional, parameters, publishes, "
     "respawn, respawn_limit, subscribes)"),
    ("processes: {}", "<manifest>: 'processes' must be a non-empty mapping of service name -> block"),
    ("- a\n- b\n", "<manifest>: a manifest is a mapping with a 'processes' block"),
    ("processes: {bridge: [\n", "<manifest>: not valid YAML at line 2, column 1: "
                                "expected the node content, but found '<stream end>'"),
])
def test_bad_manifests(text, message):
    with pytest.raises(ManifestError) as err:
        parse_manifest(text)
    assert str(err.value) == message


def test_launch_of_a_bad_manifest_exits_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("processes: {navigator: {host: robot}}\n")
    assert main(["launch", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"scoutworker: {bad}: unknown service 'navigator' "
                   "(one of router, bridge, mapper, planner, validator, recorder, foxglove)"]


def test_missing_manifest_file(tmp_path):
    with pytest.raises(ManifestError) as err:
        load_manifest(tmp_path / "nope.yaml")
    assert str(err.value) == f"cannot read manifest {tmp_path / 'nope.yaml'}: No such file or directory"


def test_shipped_manifests_load_by_name_from_any_folder(tmp_path, monkeypatch):
    from scoutworker.launch.manifest import shipped_manifests
    monkeypatch.chdir(tmp_path)
    assert {"local", "robot", "base", "secure-local"} <= set(shipped_manifests())
    local = load_manifest("local")
    assert set(local.processes) >= {"router", "bridge", "mapper", "planner", "validator"}
    with pytest.raises(ManifestError, match=r"cannot read manifest nosuch: no such file, and no shipped manifest "
                                            r"of that name \(shipped: .*local"):
        load_manifest("nosuch")
