"""The benchmark's report: per-group statistics of D_term [m], the paper's figures beside them, CSV, Markdown and
charts."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

OURS = "ours"
POOLED = "all"                      # the ``start`` of a phase-1 row pooled over every scout start

# Which result field is D_term in each experiment. The phase-1 runs are whole missions; only the
# Phase 1 part of their scout distance (``phase1_distance_m``) is the figure (stated in summary.md).
METRIC_FIELD = {"phase1": "phase1_distance_m", "end_to_end": "scout_distance_m"}


@dataclass(frozen=True)
class PaperFigure:
    """One number of the paper: D_term mean and std [m] (None where the paper gives none), the
    reduction of ours against this method [%] (negative = ours shorter) and a note."""

    mean_m: float | None = None
    std_m: float | None = None
    ours_vs_this_pct: float | None = None
    note: str = ""


# The paper's results (issue 3), keyed by (experiment, scenario, method); urban_large stands in for
# the paper's CARLA-scale experiment. Phase 1 figures are pooled over the five starts.
PAPER: dict[tuple[str, str, str], PaperFigure] = {
    ("phase1", "multi_start", "ours"): PaperFigure(489.8, 120.8),
    ("phase1", "multi_start", "nsga2"): PaperFigure(795.8, 256.9, -38.0),
    ("phase1", "multi_start", "greedy"): PaperFigure(1157.8, 457.9, -58.0),
    ("end_to_end", "single_passage", "ours"): PaperFigure(169.8, 59.1),
    ("end_to_end", "single_passage", "worker-as-scout"): PaperFigure(None, None, -37.0),
    ("end_to_end", "single_passage", "full"): PaperFigure(None, None, -71.0),
    ("end_to_end", "double_passage", "ours"): PaperFigure(286.7, 53.9),
    ("end_to_end", "double_passage", "worker-as-scout"): PaperFigure(None, None, -24.0),
    ("end_to_end", "double_passage", "full"): PaperFigure(None, None, -52.0),
    ("end_to_end", "infeasible", "ours"): PaperFigure(145.1, None, note="unresolved after 8 failed reconnections"),
    ("end_to_end", "infeasible", "worker-as-scout"): PaperFigure(56.3, None, note="cannot enter"),
    ("end_to_end", "urban_large", "ours"): PaperFigure(729.2, 131.8),
    ("end_to_end", "urban_large", "worker-as-scout"): PaperFigure(1236.1, 261.3, -41.0),
    ("end_to_end", "urban_large", "full"): PaperFigure(7747.8, 1142.8, -91.0),
}

CSV_FIELDS = ("experiment", "scenario", "start", "method", "runs", "errors", "metric", "mean_m", "std_m",
              "mission_mean_m", "mission_std_m", "ours_vs_this_pct", "validated", "unresolved", "decision_p95_ms",
              "paper_mean_m", "paper_std_m", "paper_ours_vs_this_pct", "paper_note")


@dataclass(frozen=True)
class SummaryRow:
    """The statistics of one (experiment, scenario, start, method) group. ``std_m`` is the sample
    standard deviation (ddof=1; 0 for a single run); ``decision_p95_ms`` the mean of the runs' p95."""

    experiment: str
    scenario: str
    start: str                      # "" for end_to_end, POOLED or the start index for phase1
    method: str
    runs: int
    errors: int
    mean_m: float | None
    std_m: float | None
    ours_vs_this_pct: float | None
    validated: int
    unresolved: int
    decision_p95_ms: float | None
    mission_mean_m: float | None = None     # the whole-mission scout distance, beside a Phase 1 figure
    mission_std_m: float | None = None

    @property
    def paper(self) -> PaperFigure | None:
        return PAPER.get((self.experiment, self.scenario, self.method)) if self.start in ("", POOLED) else None

    def as_csv(self) -> dict:
        p = self.paper or PaperFigure()
        return {"experiment": self.experiment, "scenario": self.scenario, "start": self.start,
                "method": self.method, "runs": self.runs, "errors": self.errors,
                "metric": METRIC_FIELD.get(self.experiment, "scout_distance_m"),
                "mean_m": _num(self.mean_m), "std_m": _num(self.std_m),
                "mission_mean_m": _num(self.mission_mean_m), "mission_std_m": _num(self.mission_std_m),
                "ours_vs_this_pct": _num(self.ours_vs_this_pct), "validated": self.validated,
                "unresolved": self.unresolved, "decision_p95_ms": _num(self.decision_p95_ms),
                "paper_mean_m": _num(p.mean_m), "paper_std_m": _num(p.std_m),
                "paper_ours_vs_this_pct": _num(p.ours_vs_this_pct), "paper_note": p.note}


def _num(value: float | None, digits: int = 3) -> str:
    return "" if value is None else f"{value:.{digits}f}"


def _group_keys(record: dict) -> list[tuple[str, str, str, str]]:
    exp, sc, m = record["experiment"], record["scenario"], record["method"]
    if exp == "phase1":
        return [(exp, sc, POOLED, m), (exp, sc, str(record.get("start_index", 0)), m)]
    return [(exp, sc, "", m)]


def summarize(records: Iterable[dict]) -> list[SummaryRow]:
    """Group run records (lines of runs.jsonl) and compute D_term statistics, in first-seen group order.

    A record with ``error`` counts in ``errors`` only. ``ours_vs_this_pct`` of a baseline row is
    ``100 · (mean_ours / mean_this − 1)`` against the ours row of the same group (negative = ours
    travels less); it is None for ours itself or when either mean is missing.
    """
    groups: dict[tuple[str, str, str, str], list[dict]] = {}
    for rec in records:
        for key in _group_keys(rec):
            groups.setdefault(key, []).append(rec)
    stats: dict[tuple, tuple] = {}
    for key, recs in groups.items():
        ok = [r for r in recs if "error" not in r]
        d = np.array([r[METRIC_FIELD.get(key[0], "scout_distance_m")] for r in ok], dtype=float)
        mean = float(d.mean()) if d.size else None
        std = float(d.std(ddof=1)) if d.size > 1 else (0.0 if d.size else None)
        p95 = float(np.mean([r["timing_ms"]["decision_p95"] for r in ok])) if ok else None
        whole = np.array([r["scout_distance_m"] for r in ok], dtype=float)
        mission = (float(whole.mean()), float(whole.std(ddof=1)) if whole.size > 1 else 0.0) if whole.size else \
            (None, None)
        stats[key] = (len(ok), len(recs) - len(ok), mean, std, p95,
                      sum(r["status"] == "validated" for r in ok), sum(r["status"] == "unresolved" for r in ok),
                      mission)
    rows = []
    for key, (n, errors, mean, std, p95, validated, unresolved, mission) in stats.items():
        exp, sc, start, method = key
        ours = stats.get((exp, sc, start, OURS))
        reduction = None
        if method != OURS and ours is not None and ours[2] is not None and mean:
            reduction = 100.0 * (ours[2] / mean - 1.0)
        rows.append(SummaryRow(exp, sc, start, method, n, errors, mean, std, reduction, validated, unresolved, p95,
                               *mission))
    return rows


def write_csv(rows: list[SummaryRow], path: Path) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        writer.writeheader()
        writer.writerows(row.as_csv() for row in rows)


def _pm(mean: float | None, std: float | None) -> str:
    if mean is None:
        return "–"
    return f"{mean:.1f}" if std is None else f"{mean:.1f} ± {std:.1f}"


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{value:+.0f}%"


def markdown_table(rows: list[SummaryRow]) -> str:
    """The summary table in GitHub Markdown; the last three columns are the paper's numbers."""
    head = ("| experiment | scenario | start | method | runs | errors | D_term [m] | whole mission [m] | ours vs this "
            "| validated / unresolved | decision p95 [ms] | paper D_term [m] | paper ours vs this | paper note |")
    lines = [head, "|" + "---|" * head.count(" | ") + "---|"]
    for r in rows:
        p = r.paper
        lines.append(
            f"| {r.experiment} | {r.scenario} | {r.start or '–'} | {r.method} | {r.runs} | {r.errors} "
            f"| {_pm(r.mean_m, r.std_m)} | {_pm(r.mission_mean_m, r.mission_std_m)} | {_pct(r.ours_vs_this_pct)} "
            f"| {r.validated} / {r.unresolved} "
            f"| {_num(r.decision_p95_ms, 1) or '–'} "
            f"| {_pm(p.mean_m, p.std_m) if p else '–'} | {_pct(p.ours_vs_this_pct) if p else '–'} "
            f"| {p.note if p and p.note else ''} |")
    return "\n".join(lines) + "\n"


def write_markdown(rows: list[SummaryRow], path: Path, *, command: str, wall_s: float, figures: list[Path]) -> str:
    """Write summary.md (command, wall time, the table, notes, figure links) and return the table."""
    table = markdown_table(rows)
    notes = [
        "D_term is the scout distance at termination [m], mean ± sample std over runs.",
        "phase1: every run is a whole mission; its figure is the Phase 1 part `phase1_distance_m`, "
        f"pooled over starts (start `{POOLED}`) and per start.",
        "end_to_end: the whole-mission scout distance `scout_distance_m`.",
        "whole mission: `scout_distance_m` of the same runs (for phase1, the Phase 1 figure plus what Phase 2 drove).",
        "ours vs this = 100 · (mean ours / mean this − 1): negative means ours travels less.",
        "decision p95 is the mean over runs of each run's 95th-percentile decision time.",
        "urban_large stands in for the paper's CARLA-scale experiment.",
    ]
    text = ["# `scoutworker bench paper`\n", f"Command: `{command}`  \nWall time: {wall_s:.1f} s\n", table]
    text += ["", *[f"- {n}" for n in notes], ""]
    text += [f"![{p.stem}]({p.as_posix()})" for p in figures]
    path.write_text("\n".join(text) + "\n")
    return table


def draw_distance_chart(rows: list[SummaryRow], experiment: str, path: Path) -> Path | None:
    """Bars of D_term mean ± std per method, one panel per scenario (phase1: pooled, then per start)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = [r for r in rows if r.experiment == experiment and r.mean_m is not None]
    panels: dict[tuple[str, str], list[SummaryRow]] = {}
    for r in rows:
        panels.setdefault((r.scenario, r.start), []).append(r)
    if not panels:
        return None
    methods = list(dict.fromkeys(r.method for r in rows))
    colours = {m: f"C{i}" for i, m in enumerate(methods)}
    fig = Figure(figsize=(max(4.0, 2.6 * len(panels)), 3.6), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, ((scenario, start), panel) in zip(axes, panels.items()):
        x = np.arange(len(panel))
        ax.bar(x, [r.mean_m for r in panel], yerr=[r.std_m or 0.0 for r in panel], capsize=4,
               color=[colours[r.method] for r in panel])
        ax.set_xticks(x, [r.method for r in panel], rotation=30, ha="right")
        label = scenario if not start else (f"{scenario}, pooled" if start == POOLED else f"{scenario}, start {start}")
        ax.set_title(label, fontsize=9)
    axes[0].set_ylabel("scout distance D_term [m]")
    fig.suptitle(f"{experiment}: D_term mean ± std")
    fig.savefig(path)
    return path
