"""Tests of scoutworker.sim.scenario: parsing, validation messages and the to_dict round trip."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import pickle
from pathlib import Path

import msgpack
import numpy as np
import pytest
import yaml

from scoutworker.sim.errors import ScenarioError, SimError
from scoutworker.sim.maps import FREE, OCCUPIED, UNKNOWN, WorldMap
from scoutworker.sim.scenario import FootprintSpec, PlannerParams, SensorSpec, load_scenario, scenario_from_dict

# A 10 m x 8 m world at 0.5 m (16 rows x 20 cols): one occupied block at x in [4, 5), y in [2, 3)
# (rows 4-5, cols 8-9) and one unknown block at x in [9, 10), y in [7, 8) (rows 14-15, cols 18-19).
GRID = np.full((16, 20), FREE, dtype=np.int8)
GRID[4:6, 8:10] = OCCUPIED
GRID[14:16, 18:20] = UNKNOWN
PIXEL = {FREE: 254, OCCUPIED: 0, UNKNOWN: 205}

BASE = {
    "name": "tiny",
    "world": {"map": "world.yaml"},
    "map_resolution": 0.25,
    "scout": {
        "start": [1.0, 1.0, 0.0],
        "footprint": {"type": "disk", "radius": 0.3},
        "sensor": {"range": 5.0, "fov_deg": 360, "beams": 360},
    },
    "worker": {"start": [1.5, 1.0, 0.5], "footprint": {"type": "rectangle", "length": 3.0, "width": 2.0}},
    "goals": [[8.0, 6.0], [2.0, 6.5]],
    "planner": {"eta": 5.0, "beta": 1.0, "gamma": 0.7, "coverage_threshold": 0.98, "max_reconnect_attempts": 8},
}


@pytest.fixture
def world_dir(tmp_path, write_map):
    pixels = np.vectorize(PIXEL.get)(GRID)[::-1]  # image row 0 is the top
    write_map(pixels, name="world", resolution=0.5, free_thresh=0.196)
    (tmp_path / "room.map").write_text("type octile\nheight 2\nwidth 3\nmap\n...\n.@.\n")
    return tmp_path


@pytest.fixture
def scenario_file(world_dir):
    """Write BASE, changed by ``edit(dict)``, as ``s.yaml``; returns its path."""

    def write(edit=None, name="s.yaml"):
        doc = copy.deepcopy(BASE)
        if edit is not None:
            edit(doc)
        path = world_dir / name
        path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
        return path

    return write


def test_valid_scenario(scenario_file):
    path = scenario_file()
    scn = load_scenario(path)
    assert scn.name == "tiny" and scn.path == path.resolve()
    assert scn.world.shape == (16, 20) and scn.world.resolution_m == 0.5
    assert np.array_equal(scn.world.data, GRID)
    assert scn.map_resolution_m == 0.25
    assert scn.scout_starts == ((1.0, 1.0, 0.0),) and scn.scout_start() == (1.0, 1.0, 0.0)
    assert scn.scout_footprint == FootprintSpec("disk", radius_m=0.3)
    assert scn.sensor == SensorSpec(range_m=5.0, fov_rad=2 * math.pi, beams=360)
    assert scn.worker_start == (1.5, 1.0, 0.5)
    assert scn.worker_footprint == FootprintSpec("rectangle", length_m=3.0, width_m=2.0)
    assert scn.goals == ((8.0, 6.0), (2.0, 6.5))
    assert scn.planner == PlannerParams()  # the values given equal the defaults
    assert isinstance(scn.scout_starts[0][0], float) and isinstance(scn.sensor.beams, int)


def test_starts_defaults_and_start_index(scenario_file):
    def edit(d):
        d["scout"]["starts"] = [[1.0, 1.0, 0.0], [2, 1, math.pi]]
        del d["scout"]["start"], d["map_resolution"], d["planner"], d["scout"]["sensor"]["fov_deg"]
        d["planner"] = {"heading_bins": 36, "bridge_radius_m": 0.0, "eta": 0}

    scn = load_scenario(scenario_file(edit))
    assert scn.scout_starts == ((1.0, 1.0, 0.0), (2.0, 1.0, math.pi))
    assert scn.scout_start(1) == (2.0, 1.0, math.pi)
    assert scn.map_resolution_m == 0.5  # defaults to the world's
    assert scn.sensor.fov_rad == 2 * math.pi
    assert scn.planner == PlannerParams(heading_bins=36, eta=0.0)
    for index in (2, -1):
        with pytest.raises(ScenarioError) as info:
            scn.scout_start(index)
        assert str(info.value) == (
            f"{scn.path}: scout.starts: start index {index} is out of range: the scenario has 2 start(s)"
        )


def test_fov_degrees_become_radians(scenario_file):
    scn = load_scenario(scenario_file(lambda d: d["scout"]["sensor"].update(fov_deg=90)))
    assert scn.sensor.fov_rad == math.pi / 2


def test_movingai_world(scenario_file):
    def edit(d):
        d["world"] = {"map": "room.map", "resolution": 1.0}
        d["scout"]["start"], d["worker"]["start"], d["goals"] = [0.5, 0.5, 0.0], [2.5, 0.5, 0.0], [[1.5, 1.5]]

    scn = load_scenario(scenario_file(edit))
    assert scn.world.data.tolist() == [[FREE, OCCUPIED, FREE], [FREE, FREE, FREE]]
    assert scn.map_resolution_m == 0.25


def test_to_dict_round_trip(scenario_file, world_dir, tmp_path_factory):
    def edit(d):
        d["scout"]["starts"] = [[1.0, 1.0, 0.0], [2.0, 1.0, 0.3]]
        del d["scout"]["start"]
        d["scout"]["sensor"]["fov_deg"] = 270
        d["planner"] = {"candidate_spacing_m": 0.5, "planning_beams": 90}

    scn = load_scenario(scenario_file(edit))
    d = scn.to_dict()
    assert d["world"] == {"map": str((world_dir / "world.yaml").resolve())}
    assert d["scout"]["sensor"] == {"range": 5.0, "fov_rad": math.radians(270), "beams": 360}
    assert scenario_from_dict(d, scn.path.parent, scn.path.name) == scn
    # The dict is plain data: it survives JSON and msgpack, and a copy in another folder.
    assert scenario_from_dict(json.loads(json.dumps(d)), scn.path.parent, scn.path.name) == scn
    assert scenario_from_dict(msgpack.unpackb(msgpack.packb(d)), scn.path.parent, scn.path.name) == scn
    elsewhere = tmp_path_factory.mktemp("elsewhere") / "copy.yaml"
    elsewhere.write_text(yaml.safe_dump(d))
    moved = load_scenario(elsewhere)
    assert moved.world == scn.world and moved.sensor == scn.sensor and moved.path == elsewhere.resolve()


def test_to_dict_round_trip_movingai(scenario_file):
    def edit(d):
        d["world"] = {"map": "room.map", "resolution": 1.0}
        d["scout"]["start"], d["worker"]["start"], d["goals"] = [0.5, 0.5, 0.0], [2.5, 0.5, 0.0], [[1.5, 1.5]]

    scn = load_scenario(scenario_file(edit))
    assert scn.to_dict()["world"]["resolution"] == 1.0
    assert scenario_from_dict(scn.to_dict(), scn.path.parent, scn.path.name) == scn


def test_to_dict_needs_a_map_file(scenario_file):
    scn = load_scenario(scenario_file())
    in_memory = dataclasses.replace(scn, world=WorldMap(GRID, 0.5, (0.0, 0.0)))
    with pytest.raises(ScenarioError) as info:
        in_memory.to_dict()
    assert str(info.value) == f"{scn.path}: world.map: the world was built in memory: no map file to refer to"


def _set(*keys_and_value):
    """An edit that sets ``d[k1][k2]... = value`` (the last argument); value ``...`` deletes it."""
    *keys, value = keys_and_value

    def edit(d):
        for key in keys[:-1]:
            d = d[key]
        if value is ...:
            del d[keys[-1]]
        else:
            d[keys[-1]] = value

    return edit


_PLANNER_KNOWN = (
    "eta, beta, gamma, coverage_threshold, max_reconnect_attempts, max_iterations, heading_bins, "
    "candidate_spacing_m, candidates_per_update, bridge_radius_m, planning_beams, prove_infeasibility, "
    "strict_tiers, geodesic_homes, euclidean_way, geodesic_way, progress_attempts, refute_segments, "
    "phase1_ends_at_refutation, phase1_patience_diagonals, "
    "fine_bridge_headings, detour_bands, detour_walls_first, detour_block_joins, seen_corridor_attempts, "
    "turning_spots, thorough_before_giving_up, variant"
)

INVALID = [
    (_set("name", ...), "name", "required field is missing"),
    (_set("name", 3), "name", "must be a non-empty string, got 3"),
    (_set("seed", 3), "seed", "unknown key (known: name, world, map_resolution, scout, worker, goals, planner)"),
    (_set("world", ...), "world", "required field is missing"),
    (_set("world", "world.yaml"), "world", "must be a mapping, got str"),
    (_set("world", "map", ...), "world.map", "required field is missing"),
    (_set("world", "map", "room.map"), "world.resolution", "required field is missing"),
    (_set("world", "resolution", 0.1), "world.resolution",
     "only for MovingAI maps: a map_server YAML sets its own resolution"),
    (_set("world", {"map": "room.map", "resolution": -1}), "world.resolution", "must be positive, got -1"),
    (_set("map_resolution", 0), "map_resolution", "must be positive, got 0"),
    (_set("map_resolution", "fine"), "map_resolution", "must be a number, got 'fine'"),
    (_set("scout", ...), "scout", "required field is missing"),
    (_set("scout", "start", ...), "scout.start", "required field is missing"),
    (_set("scout", "starts", [[1.0, 1.0, 0.0]]), "scout", "give either start or starts, not both"),
    (_set("scout", "start", [1.0, 1.0]), "scout.start", "must be 3 numbers [x, y, yaw], got [1.0, 1.0]"),
    (_set("scout", "start", [1.0, "a", 0.0]), "scout.start", "must be 3 numbers [x, y, yaw], got [1.0, 'a', 0.0]"),
    (_set("scout", "start", [1.0, True, 0.0]), "scout.start", "must be 3 numbers [x, y, yaw], got [1.0, True, 0.0]"),
    (_set("scout", "start", [1.0, float("nan"), 0.0]), "scout.start", "must be finite numbers, got [1.0, nan, 0.0]"),
    (_set("scout", "footprint", ...), "scout.footprint", "required field is missing"),
    (_set("scout", "footprint", "type", "triangle"), "scout.footprint.type",
     "must be one of disk, rectangle, got 'triangle'"),
    (_set("scout", "footprint", "radius", -0.3), "scout.footprint.radius", "must be positive, got -0.3"),
    (_set("scout", "footprint", "radius", ...), "scout.footprint.radius", "required field is missing"),
    (_set("scout", "footprint", "length", 1.0), "scout.footprint.length", "unknown key (known: type, radius)"),
    (_set("scout", "footprint", {"type": "rectangle", "length": 1.0, "width": 0}), "scout.footprint.width",
     "must be positive, got 0"),
    (_set("scout", "sensor", ...), "scout.sensor", "required field is missing"),
    (_set("scout", "sensor", "range", -1), "scout.sensor.range", "must be positive, got -1"),
    (_set("scout", "sensor", "beams", 0), "scout.sensor.beams", "must be a positive integer, got 0"),
    (_set("scout", "sensor", "beams", 3.5), "scout.sensor.beams", "must be an integer, got 3.5"),
    (_set("scout", "sensor", "fov_deg", 0), "scout.sensor.fov_deg", "must be in (0, 360] degrees, got 0"),
    (_set("scout", "sensor", "fov_deg", 361), "scout.sensor.fov_deg", "must be in (0, 360] degrees, got 361"),
    (_set("scout", "sensor", {"range": 5.0, "beams": 8, "fov_rad": 7.0}), "scout.sensor.fov_rad",
     "must be in (0, 2 pi] radians, got 7.0"),
    (_set("scout", "sensor", "fov_rad", 1.0), "scout.sensor", "give either fov_deg or fov_rad, not both"),
    (_set("worker", ...), "worker", "required field is missing"),
    (_set("worker", "start", ...), "worker.start", "required field is missing"),
    (_set("worker", "footprint", {"type": "disk", "radius": 1.0}), "worker.footprint.type",
     "the worker footprint must be a rectangle, got 'disk'"),
    (_set("goals", ...), "goals", "required field is missing"),
    (_set("goals", []), "goals", "must be a non-empty list of [x, y], got []"),
    (_set("goals", 1, [1, 2, 3]), "goals[1]", "must be 2 numbers [x, y], got [1, 2, 3]"),
    (_set("goals", 1, [12.0, 1.0]), "goals[1]", "position (12.0, 1.0) m lies outside the map"),
    (_set("goals", 0, [4.5, 2.5]), "goals[0]", "position (4.5, 2.5) m is on an obstacle cell (row 5, col 9)"),
    (_set("goals", 1, [9.5, 7.5]), "goals[1]", "position (9.5, 7.5) m is on an obstacle cell (row 15, col 19)"),
    (_set("worker", "start", [-1.0, 1.0, 0.0]), "worker.start", "position (-1.0, 1.0) m lies outside the map"),
    (_set("planner", [1]), "planner", "must be a mapping, got list"),
    (_set("planner", "alpha", 1.0), "planner.alpha", f"unknown key (known: {_PLANNER_KNOWN})"),
    (_set("planner", "eta", -1), "planner.eta", "must be >= 0, got -1"),
    (_set("planner", "phase1_patience_diagonals", -2), "planner.phase1_patience_diagonals", "must be >= 0, got -2"),
    (_set("planner", "beta", 0), "planner.beta", "must be > 0, got 0"),
    (_set("planner", "gamma", "x"), "planner.gamma", "must be a number, got 'x'"),
    (_set("planner", "coverage_threshold", 1.5), "planner.coverage_threshold", "must be in (0, 1], got 1.5"),
    (_set("planner", "coverage_threshold", 0), "planner.coverage_threshold", "must be in (0, 1], got 0"),
    (_set("planner", "max_iterations", -1), "planner.max_iterations", "must be >= 0, got -1"),
    (_set("planner", "heading_bins", 7.0), "planner.heading_bins", "must be an integer, got 7.0"),
    (_set("planner", "max_reconnect_attempts", True), "planner.max_reconnect_attempts", "must be an integer, got True"),
    (_set("planner", "candidate_spacing_m", 0.0), "planner.candidate_spacing_m", "must be > 0, got 0.0"),
    (_set("planner", "bridge_radius_m", -2.0), "planner.bridge_radius_m", "must be >= 0, got -2.0"),
]  # fmt: skip


@pytest.mark.parametrize(("edit", "field", "reason"), INVALID, ids=[f"{i}-{case[1]}" for i, case in enumerate(INVALID)])
def test_invalid_scenarios(scenario_file, edit, field, reason):
    path = scenario_file(edit)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert (info.value.path, info.value.field, info.value.reason) == (str(path), field, reason)
    assert str(info.value) == f"{path}: {field}: {reason}"


def test_start_on_obstacle_names_the_index(scenario_file):
    def edit(d):
        d["scout"]["starts"] = [[1.0, 1.0, 0.0], [2.0, 1.0, 0.0], [4.2, 2.2, 0.0]]
        del d["scout"]["start"]

    path = scenario_file(edit)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: scout.starts[2]: position (4.2, 2.2) m is on an obstacle cell (row 4, col 8)"


def test_map_file_errors_are_wrapped(scenario_file, world_dir):
    path = scenario_file(_set("world", "map", "nope.yaml"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    missing = world_dir / "nope.yaml"
    assert str(info.value) == f"{path}: world.map: {missing}: cannot read map YAML: No such file or directory"
    (world_dir / "broken.yaml").write_text("image: world.pgm\nnegate: 0\n")
    path = scenario_file(_set("world", "map", "broken.yaml"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: world.map: {world_dir / 'broken.yaml'}: missing key 'resolution'"


@pytest.mark.parametrize(
    ("text", "field", "reason"),
    [
        ("name: [unclosed\n", "<file>",
         "not valid YAML: line 2, column 1: expected ',' or ']', but got '<stream end>'"),
        ("- 1\n- 2\n", "<root>", "must be a mapping, got list"),
        ("", "<root>", "must be a mapping, got nothing"),
    ],
)
def test_file_level_errors(tmp_path, text, field, reason):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: {field}: {reason}"


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "absent.yaml")
    assert str(info.value) == f"{tmp_path / 'absent.yaml'}: <file>: no such file"


def test_scenario_from_dict_labels_errors(world_dir):
    d = copy.deepcopy(BASE)
    d["scout"]["footprint"]["radius"] = -0.3
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(d, world_dir, "single_passage.yaml")
    assert str(info.value) == "single_passage.yaml: scout.footprint.radius: must be positive, got -0.3"
    assert scenario_from_dict(BASE, world_dir, "mission").path == world_dir / "mission"


def test_scenario_error_is_a_sim_error_and_pickles():
    error = ScenarioError("a.yaml", "goals[0]", "must be 2 numbers [x, y], got [1]")
    assert isinstance(error, SimError)
    copy_ = pickle.loads(pickle.dumps(error))
    assert (copy_.path, copy_.field, copy_.reason) == ("a.yaml", "goals[0]", "must be 2 numbers [x, y], got [1]")
    assert str(copy_) == "a.yaml: goals[0]: must be 2 numbers [x, y], got [1]"


def test_planner_switches_are_yaml_booleans(tmp_path):
    from pathlib import Path

    from scoutworker.sim.errors import ScenarioError
    from scoutworker.sim.scenario import scenario_from_dict
    shipped = Path(__file__).resolve().parents[2] / "sim" / "scenarios"
    base = yaml.safe_load((shipped / "single_passage.yaml").read_text())
    base["world"]["map"] = str(shipped / base["world"]["map"])
    base["planner"]["prove_infeasibility"] = False
    assert scenario_from_dict(base, tmp_path, "s").planner.prove_infeasibility is False
    base["planner"]["prove_infeasibility"] = "no"
    with pytest.raises(ScenarioError, match="planner.prove_infeasibility: must be true or false"):
        scenario_from_dict(base, tmp_path, "s")


def test_planner_variant_is_default_or_paper(tmp_path):
    from pathlib import Path

    from scoutworker.sim.errors import ScenarioError
    from scoutworker.sim.scenario import scenario_from_dict
    shipped = Path(__file__).resolve().parents[2] / "sim" / "scenarios"
    base = yaml.safe_load((shipped / "single_passage.yaml").read_text())
    base["world"]["map"] = str(shipped / base["world"]["map"])
    base["planner"]["variant"] = "paper"
    assert scenario_from_dict(base, tmp_path, "s").planner.variant == "paper"
    base["planner"]["variant"] = "literal"
    with pytest.raises(ScenarioError, match="planner.variant: must be one of default, paper, got 'literal'"):
        scenario_from_dict(base, tmp_path, "s")


def test_shipped_scenarios_load_by_name_from_any_folder(tmp_path, monkeypatch):
    from scoutworker.sim.scenario import scenario_path, shipped_scenarios
    monkeypatch.chdir(tmp_path)
    names = shipped_scenarios()
    assert {"single_passage", "indoor", "urban_large", "maze_1", "aces_0"} <= set(names)
    assert not any(name.endswith("_map") for name in names)              # map files are not scenarios
    assert load_scenario("indoor").name == "indoor" and load_scenario("maze_1").name == "maze_1"
    assert scenario_path("indoor") == names["indoor"]
    (tmp_path / "indoor").write_text("name: mine\n")                     # a file of that name wins
    assert scenario_path("indoor") == Path("indoor")
    with pytest.raises(ScenarioError, match=r"nosuch: <file>: no such file, and no shipped scenario of that name "
                                            r"\(shipped: .*single_passage"):
        load_scenario("nosuch")
    with pytest.raises(ScenarioError, match="no such file$"):
        load_scenario("nosuch.yaml")                                      # a file name is a file name


def test_overrides_set_dotted_fields_and_are_checked_as_the_file_is():
    from scoutworker.sim.scenario import SHIPPED_SCENARIOS, load_scenario, parse_override, with_overrides
    assert parse_override("planner.eta=4") == ("planner.eta", 4)
    assert parse_override(" scout.sensor.range = 10.5") == ("scout.sensor.range", 10.5)
    assert parse_override("planner.variant=paper") == ("planner.variant", "paper")
    for bad in ("planner.eta", "=4", "planner..eta=4", "planner.eta=[1"):
        with pytest.raises(ValueError):
            parse_override(bad)
    doc = {"name": "x", "scout": {"sensor": {"range": 5.0}}}
    got = with_overrides(doc, (("scout.sensor.range", 10), ("planner.eta", 2.0)), "x.yaml")
    assert got["scout"]["sensor"]["range"] == 10 and got["planner"] == {"eta": 2.0}
    assert doc["scout"]["sensor"]["range"] == 5.0 and "planner" not in doc           # the document is copied
    with pytest.raises(ScenarioError, match=r"x.yaml: name: must be a mapping to set name.first, got str"):
        with_overrides(doc, (("name.first", 1),), "x.yaml")
    path = SHIPPED_SCENARIOS / "single_passage.yaml"
    assert load_scenario(path, (("planner.turning_spots", True),)).planner.turning_spots is True
    with pytest.raises(ScenarioError, match="planner.turning_spots: must be"):
        load_scenario(path, (("planner.turning_spots", 3),))
