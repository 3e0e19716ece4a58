"""scoutworker.sim.suite: the committed real-map suite is what the seeded sampler gives, and every case's truth
holds."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import yaml

from scoutworker.sim.collision import CellGrid
from scoutworker.sim.oracle import certify_route
from scoutworker.sim.scenario import load_scenario
from scoutworker.sim.suite import OUT_DIR, SUITE_FILE, build, main, write


@pytest.mark.slow                                  # samples every map of the suite again
def test_committed_suite_equals_a_fresh_sampling():
    cases, _ = build(jobs=2)                       # a map per worker: the same cases (each map has its own seed)
    committed = json.loads((OUT_DIR / "suite.json").read_text())["cases"]
    assert [(c.name, c.map_name, c.kind, c.truth) for c in cases] == \
        [(c["scenario"], c["map"], c["kind"], c["truth"]) for c in committed]
    for case in cases:
        scenario = load_scenario(OUT_DIR / f"{case.name}.yaml")
        assert tuple(scenario.worker_start) == case.start
        assert [tuple(g) for g in scenario.goals] == case.goals


def test_suite_has_feasible_and_infeasible_cases_whose_straight_routes_need_the_scout():
    committed = json.loads((OUT_DIR / "suite.json").read_text())["cases"]
    truths = [c["truth"] for c in committed]
    assert truths.count("feasible") >= 8 and truths.count("infeasible") >= 2
    assert sum(c["kind"] == "scout_only_opening" for c in committed) >= len(committed) // 3
    for c in committed:
        scenario = load_scenario(OUT_DIR / c["file"])
        world = scenario.world
        grid = CellGrid(world.obstacles, world.resolution_m, tuple(world.origin_xy_m))
        straight = [scenario.worker_start[:2], *scenario.goals]
        blocked = certify_route(grid, scenario.worker_footprint, straight) is not None
        assert blocked == (c["kind"] in ("scout_only_opening", "blocked_straight")) or c["truth"] == "infeasible"


def test_a_held_out_draw_writes_loadable_cases_anywhere(tmp_path):
    """``python -m scoutworker.sim.suite --seed N --out DIR``: the scenario files name their map relative to where they
    are written, so a draw outside sim/scenarios/maps/ loads; another seed draws other cases; a file that is not a
    drawn case is left alone."""
    doc = yaml.safe_load(SUITE_FILE.read_text())
    entry = next(e for e in doc["maps"] if e["name"] == "room8")
    world_file = (SUITE_FILE.parent / entry["map"]).resolve()
    entry = {**entry, "map": os.path.relpath(world_file, tmp_path), "cases": 2, "infeasible": 1}
    suite = tmp_path / "suite.yaml"
    suite.write_text(yaml.safe_dump({"seed": 0, "maps": [entry]}))
    drawn = {}
    for seed in (0, 7):
        out = tmp_path / "deep" / f"draw{seed}"
        out.mkdir(parents=True)
        (out / "notes.yaml").write_text("mine: true\n")
        written = write(out, suite, seed)
        assert written and json.loads((out / "suite.json").read_text())["cases"]
        assert (out / "notes.yaml").read_text() == "mine: true\n"
        for path in written:
            ref = yaml.safe_load(path.read_text())["world"]["map"]
            assert not os.path.isabs(ref) and (path.parent / ref).resolve() == world_file
            assert load_scenario(path).world.obstacles.any()
        drawn[seed] = [tuple(map(tuple, load_scenario(p).goals)) for p in written]
    assert drawn[0] != drawn[7]


def test_the_shipped_cases_name_their_maps_as_a_fresh_draw_would():
    doc = yaml.safe_load(SUITE_FILE.read_text())
    for c in json.loads((OUT_DIR / "suite.json").read_text())["cases"]:
        entry = next(e for e in doc["maps"] if e["name"] == c["map"])
        ref = yaml.safe_load((OUT_DIR / c["file"]).read_text())["world"]["map"]
        assert ref == "../../worlds/" + Path(entry["map"]).name


@pytest.mark.parametrize("argv", [["--seed", "3"], ["--seed", "3", "--out", "sim/scenarios/maps/"],
                                  ["--out", "sim/suites"], ["--seed", "-1", "--out", "elsewhere"]])
def test_a_draw_that_would_overwrite_the_suite_is_refused(argv, monkeypatch, capsys):
    import scoutworker.sim.suite

    monkeypatch.chdir(SUITE_FILE.parents[2])                     # the checkout, for the relative --out
    monkeypatch.setattr(scoutworker.sim.suite, "write", lambda *a: pytest.fail("refused before writing"))
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert ("--seed must be 0 or more" in err) if "-1" in argv else ("needs its own --out" in err or
                                                                      "the suite file's folder" in err)
