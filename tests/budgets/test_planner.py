"""scoutworker.budgets.planner: one scenario measured in its own process, with the planner's decision parts timed."""

from __future__ import annotations

import pytest

from scoutworker.budgets.planner import PARTS, main

pytestmark = pytest.mark.slow                  # budget scripts in subprocesses


def test_budget_prints_the_scenario_row_and_the_decision_parts(capsys):
    assert main(["--scenarios", "single_passage", "--parts"]) == 0
    out = capsys.readouterr().out.splitlines()
    row = next(line for line in out if line.startswith("single_passage |"))
    status, iterations = row.split(" | ")[1:3]
    assert status == "validated" and int(iterations) > 0            # the default mission, seed 0
    parts = {line.split(" | ")[0]: line.split(" | ")[1:] for line in out[out.index(row) + 1:] if " | " in line
             and not line.startswith("single_passage")}
    assert set(parts) == {label for label, _, _ in PARTS}
    for label in ("clearance", "sampling", "edges", "Vis refresh", "gains", "shortest paths"):
        calls, mean, p95, per = parts[label]
        assert int(calls) >= int(iterations) and float(mean) > 0 and float(p95) > 0   # once per decision at least
    assert int(parts["detour corridor"][0]) > 0                      # Phase 2 ran and looked for its detour
