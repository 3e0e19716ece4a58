"""Every method of the benchmark on single_passage: it completes, and what it returns is feasible."""

from __future__ import annotations

import numpy as np
import pytest

from scoutworker.mission import run_mission
from scoutworker.recon.baselines import METHODS
from scoutworker.recon.traversability import T_FREE, classify_segments
from scoutworker.sim.generate import build
from scoutworker.sim.scenario import load_scenario

pytestmark = pytest.mark.slow                  # whole missions of every method


@pytest.fixture(scope="module")
def single_passage(scenario_path):
    return load_scenario(scenario_path("single_passage"))


@pytest.fixture(scope="module")
def scenario_path():
    from pathlib import Path
    root = Path(__file__).resolve().parents[2] / "sim" / "scenarios"
    return lambda name: root / f"{name}.yaml"


@pytest.mark.parametrize("method", METHODS)
def test_method_completes_single_passage_with_a_feasible_route(method, single_passage, route_feasible):
    r = run_mission(single_passage, method=method, seed=0).result
    assert r["method"] == method and r["iterations"] > 0 and r["scout_distance_m"] > 0
    assert r["status"] == "validated"
    fp = single_passage.worker_footprint
    assert route_feasible(r["route"], single_passage.world, fp.length_m, fp.width_m)


def _crosses(a: np.ndarray, b: np.ndarray, rect) -> bool:
    t = np.linspace(0.0, 1.0, 200)[:, None]
    pts = a[None, :] + t * (b - a)[None, :]
    x0, y0, x1, y1 = rect
    return bool(((pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)).any())


def test_worker_as_scout_cannot_enter_the_narrow_passage(single_passage):
    run = run_mission(single_passage, method="worker-as-scout", seed=0)
    graph = run.nodes["planner"].planner.graph
    (passage,) = build("single_passage").features["narrow_passages"]
    edges = graph.edges_array()
    crossing = [e for e in edges if _crosses(graph.poses[e[0], :2], graph.poses[e[1], :2], passage)]
    assert crossing == []
    # while the paper's scout can drive through it, and does on some seeds (on others it sees the detour first)
    def ours_crosses(seed: int) -> bool:
        ours = run_mission(single_passage, method="ours", seed=seed).nodes["planner"].planner.graph
        return any(_crosses(ours.poses[u, :2], ours.poses[v, :2], passage) for u, v in ours.edges_array())
    assert any(ours_crosses(seed) for seed in range(6))


def test_full_exploration_ends_with_no_reachable_frontier(single_passage):
    run = run_mission(single_passage, method="full", seed=0)
    planner = run.nodes["planner"].planner
    assert run.result["termination"] in ("no_positive_gain_viewpoint", "validated")
    graph = planner.graph
    reachable = np.isfinite(graph.distances_from(planner.current)[0])
    unknown = (planner.grid.reshape(-1) == -1).astype(float)
    sees_unknown = (graph.vis_matrix() @ unknown) > 0
    assert not (reachable & ~graph.visited & sees_unknown).any()
    # and its straight edges are scout-safe on the final map
    e = graph.edges_array()
    states = classify_segments(planner.grid, planner.spec, planner.masks, graph.poses[e[:, 0], :2],
                               graph.poses[e[:, 1], :2], planner.clearance)
    assert (states == T_FREE).all()


def test_the_paper_variant_and_its_worker_as_scout_baseline_set_the_papers_choices(scenario_path):
    import dataclasses

    from scoutworker.recon.config import PAPER_VARIANT
    from scoutworker.services.nodes import planner_config, robot_models
    from scoutworker.sim.scenario import load_scenario
    sc = load_scenario(scenario_path("single_passage"))
    ours = planner_config(sc, "ours")
    assert all(getattr(ours, k) != v for k, v in PAPER_VARIANT.items())        # our defaults differ from the paper
    literal = planner_config(sc, "worker-as-scout-paper")
    assert all(getattr(literal, k) == v for k, v in PAPER_VARIANT.items())
    assert robot_models(sc, "worker-as-scout-paper").scout == robot_models(sc, "worker-as-scout").scout
    paper_sc = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, variant="paper"))
    assert planner_config(paper_sc, "ours") == literal
