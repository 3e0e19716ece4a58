"""The benches' executors and resume: the same missions on a local two-worker Dask cluster give the same
runs.jsonl rows as on local worker processes, and an interrupted sweep goes on from what its runs.jsonl holds."""

from __future__ import annotations

import json

import pytest

from scoutworker.bench import paper as bench
from scoutworker.cli import main

pytestmark = pytest.mark.slow                  # whole missions, and a Dask cluster

REDUCED = ["bench", "paper", "--jobs", "2", "--scenarios", "single_passage", "--methods", "ours",
           "worker-as-scout", "--experiments", "end_to_end", "--quiet"]


def _rows(path) -> list[dict]:
    """runs.jsonl without the timings (wall clock: the one field a run on another machine may change)."""
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    for r in rows:
        r.pop("timing_ms", None)
    return rows


def test_a_local_dask_cluster_gives_the_same_rows_as_local_processes(tmp_path):
    local, dask = tmp_path / "local", tmp_path / "dask"
    assert main([*REDUCED, "--runs", "1", "--out", str(local)]) == 0
    assert main([*REDUCED, "--runs", "1", "--out", str(dask), "--executor", "dask-local"]) == 0
    got = _rows(dask / "runs.jsonl")
    assert [(r["method"], r["seed"]) for r in got] == [("ours", 0), ("worker-as-scout", 0)]
    assert got == _rows(local / "runs.jsonl")


def _tasks(tmp_path) -> list:
    return bench.plan_tasks(["end_to_end"], runs=3, scenarios=["single_passage"], methods=["ours"],
                            figure_dir=tmp_path)


def marked_run(task):
    """A run that says it ran now (module level, so worker processes can unpickle it)."""
    return {**task.identity(), "status": "validated", "ran_now": True}


def test_an_interrupted_sweep_resumes_from_its_runs_file(tmp_path):
    """Seed 1's record is kept; seed 0 ended with an error and the line of seed 2 was cut by the interruption, so
    both run again; the file ends whole, in task order."""
    tasks = _tasks(tmp_path)
    assert [t.seed for t in tasks] == [0, 1, 2]
    runs = tmp_path / "runs.jsonl"
    kept = {**tasks[1].identity(), "status": "validated", "scout_distance_m": 51.0}
    failed = {**tasks[0].identity(), "error": "RuntimeError: killed"}
    runs.write_text(json.dumps(failed) + "\n" + json.dumps(kept) + "\n" + json.dumps(tasks[2].identity())[:20])
    records = bench.execute(tasks, jobs=2, runs_path=runs, progress=False, run=marked_run, resume=True)
    assert [r["seed"] for r in records] == [0, 1, 2]
    assert [r.get("ran_now", False) for r in records] == [True, False, True]
    assert records[1] == kept
    assert [json.loads(line) for line in runs.read_text().splitlines()] == records
    # without --resume every run is run again
    again = bench.execute(tasks, jobs=2, runs_path=runs, progress=False, run=marked_run)
    assert all(r["ran_now"] for r in again)


def test_the_command_resumes_and_says_an_unreachable_scheduler_in_one_line(tmp_path, capsys, monkeypatch):
    out = tmp_path / "bench"
    assert main([*REDUCED, "--runs", "1", "--out", str(out)]) == 0
    first = _rows(out / "runs.jsonl")
    stamp = (out / "runs.jsonl").read_text()
    capsys.readouterr()
    assert main([*REDUCED, "--runs", "1", "--out", str(out), "--resume"]) == 0
    assert (out / "runs.jsonl").read_text() == stamp                  # nothing ran again: the same bytes
    assert _rows(out / "runs.jsonl") == first
    monkeypatch.setattr(bench, "SCHEDULER_TIMEOUT_S", 2.0)
    code = main([*REDUCED, "--runs", "1", "--out", str(tmp_path / "x"), "--executor", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("scoutworker: --executor tcp://127.0.0.1:9: ")
