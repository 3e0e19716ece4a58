"""Whole missions in one process: the shipped scenarios end as they must, routes are feasible, runs repeat."""

from __future__ import annotations

import json

import numpy as np
import pytest

from scoutworker.cli import main
from scoutworker.mission import run_mission
from scoutworker.sim.generate import build
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # whole missions and CLI runs



def _crosses(route: np.ndarray, rect, margin_m: float = 0.0) -> bool:
    x0, y0, x1, y1 = rect
    pts = np.vstack([np.linspace(a, b, 200) for a, b in zip(route[:-1], route[1:])]) if len(route) > 1 else route
    return bool(((pts[:, 0] >= x0 - margin_m) & (pts[:, 0] <= x1 + margin_m) &
                 (pts[:, 1] >= y0 - margin_m) & (pts[:, 1] <= y1 + margin_m)).any())


def _dense(route):
    route = np.asarray(route, dtype=float)
    return np.vstack([np.column_stack([np.linspace(a[0], b[0], 100), np.linspace(a[1], b[1], 100)])
                      for a, b in zip(route[:-1], route[1:])])


def test_the_validators_final_check_gives_the_verdict_the_mission_lattice_missed(route_feasible, monkeypatch):
    """maze_1 of the real-map suite: during the mission the 8-direction bridging lattice cannot turn the 3 x 2 m
    worker round a 2.8 m corridor corner, so the scout spends its attempt budget. With
    ``thorough_before_giving_up`` off, the mission ends there and the final check's 16 headings validate the route
    on the map it built; without the final check the same mission ends unresolved. (With it on, the default, the
    same build comes when the budget is spent and the mission ends validated then, at the same distance: the
    real-map suite's data, docs/maps.md; the step itself is tested on a held-out case below.)"""
    import dataclasses

    from scoutworker.recon.validator import WorkerValidator
    from scoutworker.sim.scenario import SHIPPED_SCENARIOS

    sc = load_scenario(SHIPPED_SCENARIOS / "maps" / "maze_1.yaml")
    fp = sc.worker_footprint
    sc = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, thorough_before_giving_up=False))
    r = run_mission(sc, seed=0).result
    assert (r["status"], r["termination"]) == ("validated", "reconnection_attempts_exhausted")
    assert route_feasible(r["route"], sc.world, fp.length_m, fp.width_m)
    monkeypatch.setattr(WorkerValidator, "final_check", lambda self, *a, **k: None)
    without = run_mission(sc, seed=0).result
    assert without["status"] == "unresolved" and without["scout_distance_m"] == r["scout_distance_m"]


def _held_out_case(tmp_path, map_name: str, setting: str, name: str, start, goals):
    """A case of the real-map suite drawn with another seed than the shipped one, written as the suite writes its
    cases (``scoutworker.sim.suite.scenario_doc``: the map's entry, the setting's robots and planner)."""
    import yaml

    from scoutworker.sim.suite import SUITE_FILE, Case, scenario_doc

    entry = next(e for e in yaml.safe_load(SUITE_FILE.read_text())["maps"] if e["name"] == map_name)
    case = Case(name=name, map_name=map_name, setting=setting, kind="blocked_straight", truth="feasible",
                start=start, goals=list(goals))
    path = tmp_path / f"{name}.yaml"
    world = (SUITE_FILE.parent / entry["map"]).resolve()
    path.write_text(yaml.safe_dump(scenario_doc(case, entry, str(world)), sort_keys=False))
    return load_scenario(path)


def test_a_phase_1_that_sees_no_more_of_the_route_hands_over_to_phase_2(route_feasible, tmp_path):
    """A case of the real-map suite drawn with another seed (``python -m scoutworker.sim.suite --seed 7``, maze_1),
    held out of the shipped suite: goal 2 lies in a part of the maze entered from goal 1's room, and the Euclidean
    tier's straight line leads the scout through the rest of the maze instead. With ``phase1_patience_diagonals``
    off, Phase 1 runs to the decision cap (820) at 1356 m, its coverage the same from about its 5th decision on. With
    the default (two map diagonals, 181 m without the coverage rising), Phase 2's detour corridor takes the scout
    to goal 1's room, and the route is validated and certified."""
    sc = _held_out_case(tmp_path, "maze", "sim", "maze_1", (25.25, 10.75, 3.1146), [(6.75, 11.25), (3.75, 27.25)])
    run = run_mission(sc, seed=0)
    r = run.result
    assert r["status"] == "validated", r["termination"]
    assert run.nodes["planner"].planner.phase1_stalled
    assert r["phase1_distance_m"] < 400 and r["scout_distance_m"] < 1000
    fp = sc.worker_footprint
    assert route_feasible(r["route"], sc.world, fp.length_m, fp.width_m)


def test_a_spent_attempt_budget_hands_the_search_the_validators_final_build(route_feasible, tmp_path):
    """random_1 of the real-map suite drawn with seed 7 (``python -m scoutworker.sim.suite --seed 7``), held out of
    the shipped suite: 10 % clutter at 0.5 m cells and the 1.5 x 0.95 m worker. The detour corridor between the
    start's component and goal 1's is seen whole and the cheap build cannot join them, so the attempt budget is
    spent with goal 3's connection never searched: with ``thorough_before_giving_up`` off the mission ends
    unresolved. With it on (the default), the validator's final build joins those two, the search goes on to goal
    3, and the route is validated and certified."""
    import dataclasses

    sc = _held_out_case(tmp_path, "random", "real", "random_1", (1.75, 3.25, 0.4229),
                        [(11.75, 7.75), (1.75, 3.25), (18.25, 5.75)])
    r = run_mission(sc, seed=0).result
    assert r["status"] == "validated", r["termination"]
    fp = sc.worker_footprint
    assert route_feasible(r["route"], sc.world, fp.length_m, fp.width_m)
    off = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, thorough_before_giving_up=False))
    before = run_mission(off, seed=0).result
    assert (before["status"], before["termination"]) == ("unresolved", "reconnection_attempts_exhausted")
    assert before["scout_distance_m"] < r["scout_distance_m"]          # it ended where the search went on


@pytest.mark.parametrize("name", ["single_passage", "double_passage"])
def test_passage_scenarios_validate_a_detour(name, scenario_path, route_feasible):
    sc = load_scenario(scenario_path(name))
    r = run_mission(sc, seed=0).result
    assert r["status"] == "validated"
    route = np.array(r["route"])
    assert np.allclose(route[0], sc.worker_start[:2]) and np.allclose(route[-1], sc.goals[-1])
    assert r["goal_indices_on_route"][0] == 0 and r["goal_indices_on_route"][-1] == len(route) - 1
    for passage in build(name).features["narrow_passages"]:
        assert not _crosses(_dense(route), passage), f"route goes through the narrow passage {passage}"
    assert any(_crosses(_dense(route), gap) for gap in build(name).features["wide_gaps"])
    fp = sc.worker_footprint
    assert route_feasible(route, sc.world, fp.length_m, fp.width_m)
    assert r["unresolved"] == []
    assert r["scout_distance_m"] > 0 and r["phase1_distance_m"] <= r["scout_distance_m"]


def test_infeasible_ends_unresolved_without_route(scenario_path):
    sc = load_scenario(scenario_path("infeasible"))
    r = run_mission(sc, seed=0).result
    assert r["status"] == "unresolved"
    assert r["route"] is None and r["route_length_m"] is None
    assert r["unresolved"] == [[0, 1]]
    # the far room's openings are all too narrow for the worker, and the scout observes that they are
    assert r["termination"] == "infeasible_proven"
    assert r["scout_distance_m"] < 200.0


def test_a_start_closed_in_by_doors_only_the_scout_fits_is_proven_at_the_first_scan():
    """The real-map suite's room8_0: the worker starts in a room of the MovingAI room map whose doors are narrower
    than its inscribed disk. Phase 1 asks for the proof too, so the first scan ends the mission, where Phase 1
    would cover the straight route through those doors until its patience ran out (182 m before)."""
    from scoutworker.sim.suite import OUT_DIR
    sc = load_scenario(OUT_DIR / "room8_0.yaml")
    r = run_mission(sc, seed=0).result
    assert (r["status"], r["termination"], r["route"]) == ("unresolved", "infeasible_proven", None)
    assert r["iterations"] == 0 and r["scout_distance_m"] == 0.0 and r["phase1_distance_m"] == 0.0
    assert [0, 1] in r["unresolved"]                    # the start's room is closed: no leg from it is possible


def test_the_proof_relabelling_only_at_splits_gives_the_mission_it_gives_relabelling_at_every_change(monkeypatch):
    """room16_0 of the real-map suite, proven after tens of scans: the same result when every change counts as a
    split (the whole map labelled again at each, as before the economy)."""
    from scoutworker.recon.infeasibility import PossibleRegions
    from scoutworker.sim.suite import OUT_DIR
    sc = load_scenario(OUT_DIR / "room16_0.yaml")
    kept = run_mission(sc, seed=0).result
    monkeypatch.setattr(PossibleRegions, "_may_split", lambda self, *args: True)
    every = run_mission(sc, seed=0).result
    assert kept["termination"] == "infeasible_proven" and kept["iterations"] > 10
    kept.pop("timing_ms")
    every.pop("timing_ms")
    assert kept == every


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_every_returned_route_is_feasible_on_ground_truth(seed, scenario_path, route_feasible):
    sc = load_scenario(scenario_path("single_passage"))
    r = run_mission(sc, seed=seed).result
    if r["route"] is not None:
        fp = sc.worker_footprint
        assert route_feasible(r["route"], sc.world, fp.length_m, fp.width_m)
    assert r["status"] == "validated"


def test_same_seed_same_result(scenario_path):
    sc = load_scenario(scenario_path("multi_start"))
    a = run_mission(sc, seed=5, start_index=1).result
    b = run_mission(sc, seed=5, start_index=1).result
    a.pop("timing_ms"), b.pop("timing_ms")
    assert json.dumps(a) == json.dumps(b)


def test_scout_path_is_safe_and_starts_at_the_start(scenario_path):
    sc = load_scenario(scenario_path("multi_start"))
    r = run_mission(sc, seed=0, start_index=2).result
    path = np.array(r["scout_path"])
    assert np.allclose(path[0], sc.scout_start(2)[:2])
    steps = np.hypot(*np.diff(path, axis=0).T).sum()
    assert steps <= r["scout_distance_m"] + 1e-6      # straight lines between viewpoints never exceed the driven path


def test_cli_mission_writes_result_and_figure(tmp_path, scenario_path):
    out, fig = tmp_path / "r.json", tmp_path / "m.png"
    rc = main(["mission", str(scenario_path("single_passage")), "--seed", "0", "--result", str(out),
               "--figure", str(fig), "--quiet"])
    assert rc == 0
    r = json.loads(out.read_text())
    for field in ("scenario", "method", "seed", "status", "scout_distance_m", "phase1_distance_m", "iterations",
                  "coverage", "route", "route_length_m", "goal_indices_on_route", "unresolved", "scout_path",
                  "timing_ms"):
        assert field in r
    assert set(r["timing_ms"]) == {"decision_p50", "decision_p95", "total_wall"}
    assert fig.stat().st_size > 10_000


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("goals"), "goals"),
    (lambda d: d["scout"]["footprint"].update(radius=-0.3), "scout.footprint.radius"),
    (lambda d: d.update(goals=[[1000.0, 5.0]]), "goals[0]"),
    (lambda d: d["world"].update(map="missing.yaml"), "world.map"),
    # bounds of scoutworker.sim.limits, each of which once ran out of memory or hung (issue: limits before allocation)
    (lambda d: d.update(map_resolution=0.0001), "map_resolution: 0.0001 m cells"),
    (lambda d: d["scout"]["sensor"].update(beams=100_000_000), "scout.sensor.beams: must be <= 65536"),
    (lambda d: d["scout"]["sensor"].update(range=1e6), "scout.sensor: 360 beams of 1e+06 m"),
    (lambda d: d["scout"]["footprint"].update(radius=1e6), "scout.footprint: a circumscribed radius of 1e+06 m"),
    (lambda d: d["worker"]["footprint"].update(length=400.0), "worker.footprint: a circumscribed radius"),
    (lambda d: d["planner"].update(heading_bins=100_000_000), "planner.heading_bins: must be <= 720"),
    (lambda d: d.update(goals=[[46.0, 18.2]] * 200_000),
     "goals: at most 1000 goals (scoutworker.sim.limits), got 200000"),
    (lambda d: d["planner"].update(candidate_spacing_m=1e-6), "planner.candidate_spacing_m: must be at least the"),
])
def test_cli_bad_scenario_exits_2_naming_the_field(edit, message, tmp_path, scenario_path, capsys):
    import shutil

    import yaml
    src = scenario_path("single_passage")
    for f in src.parent.glob("single_passage_map.*"):
        shutil.copy(f, tmp_path / f.name)
    doc = yaml.safe_load(src.read_text())
    edit(doc)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    assert main(["mission", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.yaml" in err[0] and message in err[0] and "Traceback" not in err[0]


def test_cli_scenario_nested_too_deep_exits_2(tmp_path, capsys):
    bad = tmp_path / "deep.yaml"
    bad.write_text("[" * 100_000)
    assert main(["mission", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "<file>: not valid YAML" in err[0] and "nested deeper than 32" in err[0]


def test_cli_map_image_claiming_a_huge_size_exits_2_before_decoding(tmp_path, scenario_path, capsys):
    """A PGM header of 2 000 000 x 2 000 000 pixels over 1 kB of data: refused from the header."""
    import yaml
    (tmp_path / "bomb.pgm").write_bytes(b"P5\n2000000 2000000\n255\n" + bytes(1000))
    (tmp_path / "bomb.yaml").write_text("image: bomb.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                                        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    doc = yaml.safe_load(scenario_path("single_passage").read_text())
    doc["world"]["map"] = "bomb.yaml"
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(doc))
    assert main(["mission", str(tmp_path / "s.yaml"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "world.map" in err[0] and "bomb.pgm" in err[0] and "Traceback" not in err[0]


def test_cli_unknown_method_exits_2(capsys):
    import pytest
    with pytest.raises(SystemExit) as exc:
        main(["mission", "--method", "nope", "--quiet"])
    assert exc.value.code == 2
    assert "invalid choice: 'nope'" in capsys.readouterr().err


def test_published_worker_components_are_sorted_and_consistent(scenario_path):
    """The validator's WorkerComponents: worker vertices by ascending G_S id, edges (u < v) in row order, and the
    two ends of every edge in one component."""
    c = run_mission(load_scenario(scenario_path("single_passage")), seed=0).collector.components
    assert c.node_ids.size > 10 and (c.node_ids >= 0).all() and (np.diff(c.node_ids) > 0).all()
    e = c.edges
    assert e.shape[0] > 10 and (e[:, 0] < e[:, 1]).all()
    np.testing.assert_array_equal(e, np.unique(e, axis=0))          # sorted rows, none twice
    assert (e < 0).any()                                           # goal vertices (negative ids) are attached
    label_of = dict(zip(c.node_ids.tolist(), c.labels.tolist()))
    inner = e[(e >= 0).all(axis=1)]
    assert inner.size and all(label_of[u] == label_of[v] for u, v in inner.tolist())


@pytest.mark.parametrize("edit, reason", [
    (lambda d: d.update(goals=[[1000.0, 5.0]]), "goals[0]: position (1000.0, 5.0) m lies outside the map"),
    (lambda d: d.update(map_resolution=1e-4), "map_resolution: 0.0001 m cells"),
    (lambda d: d["planner"].update(heading_bins=100_000_000), "planner.heading_bins: must be <= 720"),
    ("nope", "method: unknown method 'nope'"),                  # once refused by the planner alone
    (7, "start index 7 is out of range"),                       # once refused by the bridge and planner only
])
def test_a_refused_mission_is_reported_and_the_services_stay_ready_for_the_next(edit, reason, scenario_path):
    """A MissionSpec that cannot run is reported on mission/status (failed, with the reason); every service
    stays ready, and the next valid MissionSpec runs as if the refused one had never come (a goal outside the
    map once left the planner done for good and the next mission hung)."""
    from scoutworker.mission import MissionCollector, mission_spec
    from scoutworker.protocol.bus import InProcessBus
    from scoutworker.protocol.keys import MissionKeys
    from scoutworker.protocol.messages import MissionSpec
    from scoutworker.services.bridge.node import BridgeNode
    from scoutworker.services.mapper.node import MapperNode
    from scoutworker.services.planner.node import PlannerNode
    from scoutworker.services.validator.node import ValidatorNode

    scenario = load_scenario(scenario_path("single_passage"))
    expected = run_mission(scenario, method="ours", seed=0).result
    keys = MissionKeys("default")
    bus = InProcessBus()
    for node in (BridgeNode, MapperNode, PlannerNode, ValidatorNode):
        node(bus, keys)                                  # each lives on through its subscriptions
    doc, method, start = scenario.to_dict(), "ours", 0
    if isinstance(edit, str):
        method = edit
    elif isinstance(edit, int):
        start = edit
    else:
        edit(doc)
    refused = MissionCollector(bus, keys)
    bus.publish(keys.mission, MissionSpec(mission=keys.name, stamp_ns=1, seed=0, method=method,
                                          scout_start_index=start, scenario=doc))
    bus.spin(10_000)
    assert refused.failed and reason in refused.failed
    assert refused.status.state == "failed" and refused.status.reason == "planner_failed"
    collector = MissionCollector(bus, keys)
    bus.publish(keys.mission, mission_spec(scenario, keys, method="ours", seed=0, start_index=0))
    bus.spin(2_000_000)
    assert collector.done and not collector.failed
    got = collector.result(scenario, "ours", 0, 0.0)
    for field in ("status", "scout_distance_m", "iterations", "route", "termination", "scout_path"):
        assert got[field] == expected[field], field


def test_cli_scenario_with_a_yaml_alias_bomb_exits_2_at_once(tmp_path, scenario_path, capsys):
    """goals[0] holds anchors a0..a9, each repeating the one before nine times: 9^9 pairs if anything expanded
    it (the error message once did, and ran out of memory). The one-line error shows a bounded repr."""
    import time

    import yaml
    doc = yaml.safe_load(scenario_path("single_passage").read_text())
    doc["world"]["map"] = str(scenario_path("single_passage").with_name("single_passage_map.yaml"))
    doc.pop("goals")
    anchors = ["&a0 [1.0, 2.0]"] + [f"&a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 10)]
    bad = tmp_path / "bomb.yaml"
    bad.write_text(yaml.safe_dump(doc) + f"goals: [[{', '.join(anchors)}]]\n")
    t0 = time.monotonic()
    assert main(["mission", str(bad), "--quiet"]) == 2
    assert time.monotonic() - t0 < 10.0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "goals[0]: must be 2 numbers [x, y]" in err[0] and len(err[0]) < 400, err


def test_the_mission_picture_starts_the_scout_where_the_mission_did():
    from scoutworker.mission import figure_record
    from scoutworker.sim.scenario import scenario_path

    scenario = load_scenario(scenario_path("multi_start"))
    run = run_mission(scenario, seed=0, start_index=3)
    record = figure_record(run, scenario)
    assert tuple(record["scout_start"]) == tuple(scenario.scout_start(3)) != tuple(scenario.scout_start(0))
    np.testing.assert_allclose(record["scout_path"][0], scenario.scout_start(3)[:2])
