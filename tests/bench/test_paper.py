"""``scoutworker bench paper``: task planning, the summary statistics, and a reduced benchmark through the CLI."""

from __future__ import annotations

import csv
import json

import pytest

from scoutworker.bench import paper as bench
from scoutworker.bench.report import PAPER, markdown_table, summarize
from scoutworker.cli import main

pytestmark = pytest.mark.slow                  # benchmark missions

CONTRACT_FIELDS = {"scenario", "method", "seed", "status", "scout_distance_m", "phase1_distance_m", "iterations",
                   "coverage", "route", "route_length_m", "goal_indices_on_route", "unresolved", "scout_path",
                   "timing_ms"}
REDUCED = ["bench", "paper", "--runs", "1", "--jobs", "2", "--scenarios", "single_passage",
           "--methods", "ours", "greedy", "--experiments", "end_to_end", "--quiet"]


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def _csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_reduced_benchmark_writes_every_contract_field_and_the_summaries(tmp_path, capsys):
    out = tmp_path / "bench"
    assert main([*REDUCED, "--out", str(out)]) == 0
    runs = _lines(out / "runs.jsonl")
    assert [(r["method"], r["seed"]) for r in runs] == [("ours", 0), ("greedy", 0)]
    for r in runs:
        assert CONTRACT_FIELDS <= r.keys() and "error" not in r
        assert r["experiment"] == "end_to_end" and r["scenario"] == "single_passage"
        assert "start_index" not in r                                   # multi-start experiments only
        assert set(r["timing_ms"]) == {"decision_p50", "decision_p95", "total_wall"}
    rows = _csv(out / "summary.csv")
    assert [(r["experiment"], r["scenario"], r["method"], r["runs"], r["errors"]) for r in rows] == [
        ("end_to_end", "single_passage", "ours", "1", "0"), ("end_to_end", "single_passage", "greedy", "1", "0")]
    ours, greedy = runs
    assert float(rows[0]["mean_m"]) == pytest.approx(ours["scout_distance_m"], abs=1e-3)
    assert float(rows[1]["ours_vs_this_pct"]) == pytest.approx(
        100 * (ours["scout_distance_m"] / greedy["scout_distance_m"] - 1), abs=1e-3)
    assert rows[0]["paper_mean_m"] == "169.800" and rows[1]["paper_mean_m"] == ""
    md = (out / "summary.md").read_text()
    assert "| end_to_end | single_passage | – | ours | 1 | 0 |" in md
    assert "| end_to_end | single_passage | – | greedy | 1 | 0 |" in md
    assert "--methods ours greedy" in md
    for name in ("distance_end_to_end", "mission_single_passage_ours", "mission_single_passage_greedy"):
        png = out / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"figures/{name}.png" in md
    printed = capsys.readouterr().out
    assert "| end_to_end | single_passage | – | greedy | 1 | 0 |" in printed and "2/2 runs completed" in printed


def test_a_failing_run_is_recorded_with_its_error_and_the_others_complete(tmp_path, monkeypatch):
    import scoutworker.mission

    real = scoutworker.mission.run_mission

    def flaky(scenario, *, method, **kw):
        if method == "greedy":
            raise RuntimeError("planner exploded")
        return real(scenario, method=method, **kw)

    # the bench imports it where a run starts, in worker processes forked after this
    monkeypatch.setattr(scoutworker.mission, "run_mission", flaky)
    out = tmp_path / "bench"
    assert main([*REDUCED, "--out", str(out)]) == 1
    ours, greedy = _lines(out / "runs.jsonl")
    assert ours["method"] == "ours" and ours["status"] == "validated" and "error" not in ours
    assert greedy["error"] == "RuntimeError: planner exploded"
    assert {k: greedy[k] for k in ("experiment", "scenario", "method", "seed")} == {
        "experiment": "end_to_end", "scenario": "single_passage", "method": "greedy", "seed": 0}
    rows = _csv(out / "summary.csv")
    assert [(r["method"], r["runs"], r["errors"], r["mean_m"]) for r in rows] == [
        ("ours", "1", "0", rows[0]["mean_m"]), ("greedy", "0", "1", "")]
    assert not (out / "figures" / "mission_single_passage_greedy.png").exists()


@pytest.mark.parametrize("argv, message", [
    (["--methods", "dijkstra"], "unknown method 'dijkstra'"),
    (["--scenarios", "atlantis"], "atlantis: <file>: no such file, and no shipped scenario of that name"),
    (["--scenarios", "missing.yaml"], "no such scenario file"),
    (["--runs", "0"], "--runs must be at least 1"),
    (["--jobs", "0"], "--jobs must be at least 1"),
    (["--set", "planner.eta"], "--set: expected FIELD=VALUE"),
    (["--set", "planner.alpha=1"], "planner.alpha: unknown key"),
    (["--set", "scout.sensor.range=-1"], "scout.sensor.range: must be positive, got -1"),
])
def test_bad_input_is_a_user_error(argv, message, tmp_path, capsys):
    assert main(["bench", "paper", "--quiet", "--out", str(tmp_path), *argv]) == 2
    assert message in capsys.readouterr().err


def test_phase1_plans_every_start_and_seed_with_one_picture_per_method(tmp_path):
    tasks = bench.plan_tasks(["phase1"], runs=2, figure_dir=tmp_path)
    assert len(tasks) == 3 * 5 * 2
    assert {(t.method, t.start_index, t.seed) for t in tasks} == {
        (m, k, s) for m in ("ours", "nsga2", "greedy") for k in range(5) for s in range(2)}
    assert [t.index for t in tasks] == list(range(30))
    pictures = [t for t in tasks if t.figure_path]
    assert [(t.method, t.start_index, t.seed) for t in pictures] == [("ours", 0, 0), ("nsga2", 0, 0), ("greedy", 0, 0)]
    assert pictures[0].figure_path == str(tmp_path / "mission_multi_start_ours.png")
    assert tasks[0].identity() == {"experiment": "phase1", "scenario": "multi_start", "method": "ours",
                                   "seed": 0, "start_index": 0}


def test_end_to_end_defaults_are_the_papers_scenarios_and_methods():
    tasks = bench.plan_tasks(["end_to_end"], runs=1)
    assert [(t.scenario, t.method) for t in tasks] == [
        (s, m) for s in ("single_passage", "double_passage", "infeasible", "urban_large")
        for m in ("ours", "worker-as-scout", "worker-as-scout-paper", "full")]
    assert all(t.figure_path is None and t.start_index == 0 for t in tasks)


def _rec(method, start, d_m, status="validated", p95=10.0):
    return {"experiment": "phase1", "scenario": "multi_start", "method": method, "start_index": start,
            "status": status, "phase1_distance_m": d_m, "scout_distance_m": 999.0,
            "timing_ms": {"decision_p95": p95}}


def test_summary_pools_phase1_over_starts_and_reports_reductions():
    records = [_rec("ours", 0, 10.0), _rec("ours", 1, 30.0, p95=30.0),
               _rec("greedy", 0, 40.0, "unresolved"), _rec("greedy", 1, 40.0),
               {"experiment": "phase1", "scenario": "multi_start", "method": "greedy", "seed": 1,
                "start_index": 1, "error": "RuntimeError: x"}]
    rows = {(r.start, r.method): r for r in summarize(records)}
    assert set(rows) == {("all", "ours"), ("0", "ours"), ("1", "ours"), ("all", "greedy"), ("0", "greedy"),
                         ("1", "greedy")}
    pooled_ours, pooled_greedy = rows["all", "ours"], rows["all", "greedy"]
    assert (pooled_ours.runs, pooled_ours.mean_m, pooled_ours.decision_p95_ms) == (2, 20.0, 20.0)
    assert pooled_ours.std_m == pytest.approx(14.142136, abs=1e-6)          # sample std, ddof=1
    assert pooled_ours.ours_vs_this_pct is None
    assert (pooled_greedy.runs, pooled_greedy.errors, pooled_greedy.std_m) == (2, 1, 0.0)
    assert (pooled_greedy.validated, pooled_greedy.unresolved) == (1, 1)
    assert pooled_greedy.ours_vs_this_pct == pytest.approx(-50.0)
    assert rows["0", "greedy"].ours_vs_this_pct == pytest.approx(-75.0)
    assert rows["1", "greedy"].ours_vs_this_pct == pytest.approx(-25.0)
    assert rows["1", "greedy"].errors == 1 and rows["0", "greedy"].errors == 0


def test_the_table_shows_the_papers_numbers_on_pooled_rows_only():
    table = markdown_table(summarize([_rec("greedy", 3, 100.0)]))
    pooled, per_start = table.splitlines()[2:]
    assert pooled.startswith("| phase1 | multi_start | all | greedy | 1 | 0 | 100.0 ± 0.0 | 999.0 ± 0.0 | – | 1 / 0 "
                             "| 10.0 |")
    assert "| 1157.8 ± 457.9 | -58% |" in pooled
    assert per_start.startswith("| phase1 | multi_start | 3 | greedy |") and per_start.endswith("| – | – |  |")
    assert PAPER["end_to_end", "infeasible", "ours"].note.startswith("unresolved")


def test_a_set_field_reaches_every_mission_and_the_summary_command(tmp_path):
    """``--set FIELD=VALUE`` measures a setting on the same runs without editing a scenario: each task loads its
    scenario with it, and the summary's command line gives it again."""
    from scoutworker.sim.scenario import load_scenario, parse_override
    tasks = bench.plan_tasks(["end_to_end"], runs=1, scenarios=["single_passage"], methods=["ours"],
                             overrides=(parse_override("scout.sensor.range=10"),
                                        parse_override("planner.turning_spots=true")))
    sc = load_scenario(tasks[0].scenario_path, tasks[0].overrides)
    assert sc.sensor.range_m == 10.0 and sc.planner.turning_spots is True
    assert load_scenario(tasks[0].scenario_path).sensor.range_m == 5.0           # the file is as it was
    record = bench.run_task(tasks[0])
    assert record["status"] == "validated"
    out = tmp_path / "b"
    assert main(["bench", "paper", "--quiet", "--runs", "1", "--jobs", "1", "--out", str(out), "--scenarios",
                 "single_passage", "--methods", "ours", "--experiments", "end_to_end", "--set",
                 "scout.sensor.range=10", "--set", "planner.turning_spots=true"]) == 0
    row = json.loads((out / "runs.jsonl").read_text())
    assert (row["scout_distance_m"], row["route"]) == (record["scout_distance_m"], record["route"])
    plain = bench.run_task(bench.plan_tasks(["end_to_end"], runs=1, scenarios=["single_passage"],
                                            methods=["ours"])[0])
    assert plain["scout_distance_m"] != row["scout_distance_m"]                    # the setting made a difference
    assert "--set scout.sensor.range=10 --set planner.turning_spots=true" in (out / "summary.md").read_text()


def test_a_resumed_sweep_reuses_only_rows_of_its_own_set(tmp_path):
    """Rows carry their --set: resuming a sweep with another setting (or none) into the same folder runs again."""
    from scoutworker.sim.scenario import parse_override
    plain = bench.plan_tasks(["end_to_end"], runs=1, scenarios=["single_passage"], methods=["ours"])
    tuned = bench.plan_tasks(["end_to_end"], runs=1, scenarios=["single_passage"], methods=["ours"],
                             overrides=(parse_override("planner.eta=4"),))
    assert "set" not in plain[0].identity() and tuned[0].identity()["set"] == "planner.eta=4"
    runs = tmp_path / "runs.jsonl"
    runs.write_text(json.dumps({**plain[0].identity(), "status": "validated"}) + "\n")
    assert set(bench._done_records(runs, plain)) == {0} and bench._done_records(runs, tuned) == {}
    runs.write_text(json.dumps({**tuned[0].identity(), "status": "validated"}) + "\n")
    assert set(bench._done_records(runs, tuned)) == {0} and bench._done_records(runs, plain) == {}
