"""scoutworker bench maps: missions on the real-map suite judged on the ground truth, and the pooled figures."""

from __future__ import annotations

import json

import pytest

from scoutworker.bench.maps import SUITE_DIR, MapTask, run_map_task, summarize_maps
from scoutworker.cli import main

pytestmark = pytest.mark.slow                  # benchmark missions


def _record(scenario, method, truth, status, distance, *, certified=True, refused=0):
    return {"scenario": scenario, "method": method, "seed": 0, "truth": truth, "status": status,
            "scout_distance_m": distance, "route": [[0, 0], [1, 1]] if status == "validated" else None,
            "certified": certified if status == "validated" else None, "refused_motions": refused}


def test_pooled_figures_count_completeness_soundness_and_ratios():
    records = [
        _record("a", "ours", "feasible", "validated", 50.0),
        _record("a", "worker-as-scout", "feasible", "validated", 100.0),
        _record("b", "ours", "feasible", "validated", 80.0, refused=2),
        _record("b", "worker-as-scout", "feasible", "validated", 40.0),
        _record("c", "ours", "feasible", "unresolved", 10.0),
        _record("c", "worker-as-scout", "feasible", "validated", 10.0, certified=False),
        _record("d", "ours", "infeasible", "unresolved", 30.0),
        _record("d", "worker-as-scout", "infeasible", "validated", 30.0),
    ]
    pooled = summarize_maps(records, ["ours", "worker-as-scout"])
    assert pooled["ours"] == {"runs": 4, "validated_on_feasible": 2, "feasible": 3, "route_on_infeasible": 0,
                              "infeasible": 1, "uncertified_routes": 0, "refused_motions": 2, "failed_runs": 0}
    w = pooled["worker-as-scout"]
    assert (w["validated_on_feasible"], w["route_on_infeasible"], w["uncertified_routes"]) == (3, 1, 1)
    assert w["ratio_cases"] == 2
    assert w["ours_over_this_gmean"] == pytest.approx((0.5 * 2.0) ** 0.5)     # runs a and b only


def test_an_infeasible_suite_case_ends_without_a_route_and_without_refusals():
    case = next(c for c in json.loads((SUITE_DIR / "suite.json").read_text())["cases"] if c["map"] == "room8")
    task = MapTask(0, case["scenario"], str(SUITE_DIR / case["file"]), case["map"], case["setting"], case["kind"],
                   case["truth"], "ours", 0)
    record = run_map_task(task)
    assert "error" not in record
    assert record["truth"] == "infeasible" and record["status"] == "unresolved" and record["route"] is None
    assert record["certified"] is None
    assert record["refused_motions"] == 0
    assert record["driven_distance_m"] == pytest.approx(record["scout_distance_m"], abs=1e-6)


def test_cli_runs_a_case_and_writes_the_tables(tmp_path, capsys):
    out = tmp_path / "bm"
    assert main(["bench", "maps", "--cases", "room8_0", "--methods", "ours", "--out", str(out), "--quiet",
                 "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "| room8_0 | room8 | sim | infeasible |" in text
    pooled = json.loads((out / "pooled.json").read_text())
    assert pooled["ours"]["infeasible"] == 1 and pooled["ours"]["route_on_infeasible"] == 0
    assert len((out / "runs.jsonl").read_text().splitlines()) == 1


def test_cli_rejects_an_unknown_case(tmp_path, capsys):
    assert main(["bench", "maps", "--cases", "nowhere", "--out", str(tmp_path), "--quiet"]) == 2
    assert "no case of the suite matches" in capsys.readouterr().err


def test_a_run_that_fails_is_reported_and_the_others_kept(tmp_path, capsys, caplog):
    """A case whose map is missing: its run is an error record, named in the log, and the bench still writes its
    tables for the rest (exit 1, an internal failure); the summary's command names the suite it ran."""
    cases = json.loads((SUITE_DIR / "suite.json").read_text())["cases"]
    good = next(c for c in cases if c["map"] == "room8")
    broken = {**good, "scenario": "broken_0", "file": "broken_0.yaml"}
    suite = tmp_path / "suite"
    suite.mkdir()
    worlds = str(SUITE_DIR.parent.parent / "worlds") + "/"
    text = (SUITE_DIR / good["file"]).read_text().replace("../../worlds/", worlds)
    (suite / good["file"]).write_text(text)
    (suite / "broken_0.yaml").write_text(text.replace("movingai_room-64-64-8.map", "missing.map")
                                         .replace(f"name: {good['scenario']}", "name: broken_0"))
    (suite / "suite.json").write_text(json.dumps({"cases": [good, broken]}))
    out = tmp_path / "bm"
    with caplog.at_level("ERROR"):
        assert main(["bench", "maps", "--suite", str(suite), "--methods", "ours", "--out", str(out), "--quiet",
                     "--no-figures", "--jobs", "1"]) == 1
    assert any("broken_0" in r.getMessage() and "failed" in r.getMessage() for r in caplog.records)
    records = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert {r["scenario"]: "error" in r for r in records} == {good["scenario"]: False, "broken_0": True}
    assert f"--suite {suite}" in (out / "summary.md").read_text()
    assert "1 run(s) failed" in capsys.readouterr().err
