"""Whole missions in one process: the shipped scenarios end as they must, routes are feasible, runs repeat."""

from __future__ import annotations

import json

import numpy as np
import pytest

from services.cli import main
from services.mission import run_mission
from sim.generate import build
from sim.scenario import load_scenario



def _crosses(route: np.ndarray, rect, margin_m: float = 0.0) -> bool:
    x0, y0, x1, y1 = rect
    pts = np.vstack([np.linspace(a, b, 200) for a, b in zip(route[:-1], route[1:])]) if len(route) > 1 else route
    return bool(((pts[:, 0] >= x0 - margin_m) & (pts[:, 0] <= x1 + margin_m) &
                 (pts[:, 1] >= y0 - margin_m) & (pts[:, 1] <= y1 + margin_m)).any())


def _dense(route):
    route = np.asarray(route, dtype=float)
    return np.vstack([np.column_stack([np.linspace(a[0], b[0], 100), np.linspace(a[1], b[1], 100)])
                      for a, b in zip(route[:-1], route[1:])])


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


def test_cli_unknown_method_exits_2(capsys):
    assert main(["mission", "--method", "nope", "--quiet"]) == 2
    assert "unknown method" in capsys.readouterr().err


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
