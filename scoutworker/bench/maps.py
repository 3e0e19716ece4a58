"""``scoutworker bench maps``: every method on the real-map suite, judged by the ground-truth oracle."""

from __future__ import annotations

import json
import logging
import math
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scoutworker.bench.paper import (
    add_executor_arguments,
    add_set_argument,
    draw_picture,
    error_record,
    execute,
    overrides_of,
    set_text,
    set_words,
)
from scoutworker.recon.methods import METHODS as ALL
from scoutworker.sim.scenario import SHIPPED_SCENARIOS, load_scenario

log = logging.getLogger(__name__)

SUITE_DIR = SHIPPED_SCENARIOS / "maps"
METHODS = ("ours", "worker-as-scout", "worker-as-scout-paper", "full", "clairvoyant")
#: Not a mission: the reference tour of a scout that knew the map (scoutworker.sim.clairvoyant).
REFERENCE = "clairvoyant"


@dataclass(frozen=True)
class MapTask:
    """One mission of the suite; picklable."""

    index: int
    scenario: str
    scenario_path: str
    map: str
    setting: str
    kind: str
    truth: str
    method: str
    seed: int
    figure_path: str | None = None
    overrides: tuple = ()           # ``--set``: (dotted field, value) pairs set on the scenario file

    def identity(self) -> dict:
        out = {"scenario": self.scenario, "map": self.map, "setting": self.setting, "kind": self.kind,
               "truth": self.truth, "method": self.method, "seed": self.seed}
        if self.overrides:                    # a sweep with --set: its rows are not those of another setting
            out["set"] = set_text(self.overrides)
        return out


def run_map_task(task: MapTask) -> dict:
    """Run one mission and judge it on the ground truth; never raises.

    The record is the result JSON plus the case's identity, ``refused_motions`` (motions the simulator refused),
    ``driven_distance_m`` and ``certified``: for a returned route, whether the ground-truth sweep of the
    worker footprint along it is free (:func:`scoutworker.sim.oracle.certify_route`), else None.
    """
    from scoutworker.mission import run_mission
    from scoutworker.sim.collision import CellGrid
    from scoutworker.sim.oracle import certify_route

    if task.method == REFERENCE:
        return _reference_record(task)
    try:
        scenario = load_scenario(task.scenario_path, task.overrides)
        run = run_mission(scenario, method=task.method, seed=task.seed)
    except Exception as exc:
        return error_record(task, exc)
    record = {**run.result, **task.identity()}
    sim = run.nodes["bridge"].sim
    record["refused_motions"] = int(run.nodes["bridge"].refused)
    record["driven_distance_m"] = round(float(sim.distance_m), 6)
    if record["route"] is not None:
        world = scenario.world
        grid = CellGrid(world.obstacles, world.resolution_m, tuple(world.origin_xy_m))
        problem = certify_route(grid, scenario.worker_footprint, record["route"])
        record["certified"] = problem is None
        if problem is not None:
            record["certify_error"] = problem
    else:
        record["certified"] = None
    draw_picture(record, run, scenario, task.figure_path)
    return record


def _reference_record(task: MapTask) -> dict:
    """The clairvoyant reference of a case, as a record: D_term is its tour, the route its shortest one."""
    from scoutworker.sim.clairvoyant import clairvoyant
    from scoutworker.sim.collision import CellGrid
    from scoutworker.sim.oracle import certify_route
    from scoutworker.sim.suite import lattice_factor

    t0 = time.perf_counter()
    try:
        scenario = load_scenario(task.scenario_path, task.overrides)
        world = scenario.world
        grid = CellGrid(world.obstacles, world.resolution_m, tuple(world.origin_xy_m))
        points = np.array([scenario.worker_start[:2], *scenario.goals])
        ref = clairvoyant(grid, scenario.worker_footprint, scenario.scout_footprint, scenario.scout_start(0)[:2],
                          points, scenario.sensor.range_m,
                          worker_factor=lattice_factor(world.resolution_m, scenario.worker_footprint),
                          scout_factor=2 * lattice_factor(world.resolution_m, scenario.scout_footprint))
    except Exception as exc:
        return error_record(task, exc)
    ok = ref.tour_m is not None
    route = ref.route_xy.round(6).tolist() if ref.route_xy is not None else None
    certified = None if route is None else certify_route(grid, scenario.worker_footprint, route) is None
    return {**task.identity(), "status": "validated" if ok else "unresolved",
            "scout_distance_m": round(float(ref.tour_m), 6) if ok else 0.0, "iterations": len(ref.viewpoints_xy),
            "termination": "reference", "route": route, "certified": certified, "refused_motions": 0,
            "timing_ms": {"total_wall": round((time.perf_counter() - t0) * 1e3, 1)}}


def load_suite(suite_dir: Path) -> list[dict]:
    from scoutworker.cli.base import UserError
    index = Path(suite_dir) / "suite.json"
    try:
        cases = json.loads(index.read_text())["cases"]
    except (OSError, ValueError, KeyError) as exc:
        raise UserError(f"--suite: cannot read {index}: {exc}") from None
    return cases


def plan_map_tasks(cases: list[dict], suite_dir: Path, *, methods, runs: int, only=None,
                   figure_dir: Path | None = None, overrides=()) -> list[MapTask]:
    """Every mission of the suite's cases (``only``: these cases or maps); ``overrides`` (``--set``) are set on
    every case's scenario, each checked here (ScenarioError)."""
    tasks = []
    for case in cases:
        if only and case["scenario"] not in only and case["map"] not in only:
            continue
        if overrides:
            load_scenario(str(Path(suite_dir) / case["file"]), overrides)
        for method in methods:
            for seed in range(1 if method == REFERENCE else runs):
                draw = figure_dir is not None and seed == 0 and method != REFERENCE
                figure = str(figure_dir / f"{case['scenario']}_{method}.png") if draw else None
                tasks.append(MapTask(len(tasks), case["scenario"], str(Path(suite_dir) / case["file"]), case["map"],
                                     case["setting"], case["kind"], case["truth"], method, seed, figure,
                                     tuple(overrides)))
    return tasks


def _gmean(values) -> float | None:
    values = [v for v in values if v is not None and v > 0 and math.isfinite(v)]
    return float(np.exp(np.mean(np.log(values)))) if values else None


def summarize_maps(records: list[dict], methods) -> dict:
    """Pooled figures per method: completeness, soundness, refused motions, and D_term ratios against ours."""
    out = {}
    ok = [r for r in records if "error" not in r]
    for m in methods:
        mine = [r for r in ok if r["method"] == m]
        feasible = [r for r in mine if r["truth"] == "feasible"]
        infeasible = [r for r in mine if r["truth"] == "infeasible"]
        out[m] = {
            "runs": len(mine),
            "validated_on_feasible": sum(r["status"] == "validated" for r in feasible),
            "feasible": len(feasible),
            "route_on_infeasible": sum(r["route"] is not None for r in infeasible),
            "infeasible": len(infeasible),
            "uncertified_routes": sum(r["certified"] is False for r in mine),
            "refused_motions": sum(r["refused_motions"] for r in mine),
            "failed_runs": sum(1 for r in records if r["method"] == m and "error" in r),
        }
    by_key = {(r["scenario"], r["seed"], r["method"]): r for r in ok}
    for m in methods:
        if m == "ours":
            continue
        ratios = []
        for (sc, seed, meth), r in by_key.items():
            if meth != "ours":
                continue
            other = by_key.get((sc, seed, m))
            both = other and r["status"] == "validated" and other["status"] == "validated"
            if both and other["scout_distance_m"] > 0:
                ratios.append(r["scout_distance_m"] / other["scout_distance_m"])
        out[m]["ours_over_this_gmean"] = _gmean(ratios)
        out[m]["ratio_cases"] = len(ratios)
    return out


def write_maps_markdown(records: list[dict], pooled: dict, methods, path: Path, *, command: str, wall_s: float,
                        figures: list[Path]) -> str:
    refs = sum(r.get("method") == REFERENCE for r in records)
    runs = f"{len(records) - refs} missions" + (f" and {refs} references" if refs else "")
    lines = [f"# Real-map suite: `{command}`", "",
             f"{runs} in {wall_s:.0f} s. D_term [m] / decisions / termination per case and method; "
             "✓ validated (certified on the ground truth), ✗ unresolved.", ""]
    head = "| case | map | setting | truth | " + " | ".join(methods) + " |"
    lines += [head, "|" + "---|" * (4 + len(methods))]
    by_case: dict[str, dict[str, dict]] = {}
    for r in records:
        if r.get("seed", 0) == 0:
            by_case.setdefault(r["scenario"], {})[r["method"]] = r
    for case, runs in by_case.items():
        first = next(iter(runs.values()))
        cells = []
        for m in methods:
            r = runs.get(m)
            if r is None:
                cells.append("")
            elif "error" in r:
                cells.append("error")
            else:
                mark = "✓" if r["status"] == "validated" else "✗"
                if r["route"] is not None and r.get("certified") is False:
                    mark = "✓ UNCERTIFIED"
                cells.append(f"{mark} {r['scout_distance_m']:.0f} m / {r['iterations']} / {r['termination']}")
        lines.append(f"| {case} | {first['map']} | {first['setting']} | {first['truth']} | " + " | ".join(cells) + " |")
    lines += ["", "Pooled:", "",
              "| method | validated / feasible | route on infeasible | uncertified | refused motions "
              "| D_term ours / method (gmean, both validated) |", "|---|---|---|---|---|---|"]
    for m in methods:
        p = pooled[m]
        ratio = p.get("ours_over_this_gmean")
        ratio_txt = "" if m == "ours" else (f"{ratio:.2f} over {p['ratio_cases']} runs" if ratio else "none")
        lines.append(f"| {m} | {p['validated_on_feasible']} / {p['feasible']} | {p['route_on_infeasible']} / "
                     f"{p['infeasible']} | {p['uncertified_routes']} | {p['refused_motions']} | {ratio_txt} |")
    if figures:
        lines += ["", "Pictures:", ""] + [f"- [{f.name}]({f.as_posix()})" for f in figures]
    text = "\n".join(lines) + "\n"
    path.write_text(text)
    return text


def add_parser(sub) -> None:
    p = sub.add_parser("maps", help="every method on the real-map suite, judged by the ground-truth oracle")
    p.add_argument("--runs", type=int, default=1, help="seeds per case and method (default 1)")
    p.add_argument("--jobs", type=int, default=2, help="parallel worker processes (default 2)")
    p.add_argument("--out", default="bench_maps_out", help="output directory (default ./bench_maps_out)")
    p.add_argument("--suite", default=str(SUITE_DIR), help="folder of the suite's scenarios and suite.json")
    p.add_argument("--cases", nargs="+", help="only these cases or maps (names from suite.json)")
    p.add_argument("--methods", nargs="+", default=list(METHODS), help=f"methods (default {' '.join(METHODS)})")
    p.add_argument("--no-figures", action="store_true", help="skip the mission pictures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_set_argument(p)
    add_executor_arguments(p)
    p.set_defaults(bench_run=cmd_bench_maps)


def cmd_bench_maps(args) -> int:
    from scoutworker.cli.base import UserError
    from scoutworker.services.exit_codes import EXIT_INTERNAL, EXIT_OK
    from scoutworker.sim.errors import ScenarioError

    if args.runs < 1 or args.jobs < 1:
        raise UserError("--runs and --jobs must be at least 1")
    for m in args.methods:
        if m not in ALL and m != REFERENCE:
            raise UserError(f"--methods: unknown method {m!r} (one of {', '.join(ALL)}, {REFERENCE})")
    suite = Path(args.suite)
    cases = load_suite(suite)
    out = Path(args.out)
    figures = None if args.no_figures else out / "figures"
    (figures or out).mkdir(parents=True, exist_ok=True)
    try:
        tasks = plan_map_tasks(cases, suite, methods=args.methods, runs=args.runs, only=args.cases,
                               figure_dir=figures, overrides=overrides_of(args))
    except ScenarioError as exc:
        raise UserError(str(exc)) from None
    if not tasks:
        raise UserError("--cases: no case of the suite matches")
    t0 = time.perf_counter()
    records = execute(tasks, jobs=args.jobs, runs_path=out / "runs.jsonl", progress=not args.quiet, run=run_map_task,
                      executor=args.executor, resume=args.resume)
    wall_s = time.perf_counter() - t0
    pooled = summarize_maps(records, args.methods)
    (out / "pooled.json").write_text(json.dumps(pooled, indent=1) + "\n")
    words = ["scoutworker", "bench", "maps", "--runs", str(args.runs), "--jobs", str(args.jobs), "--out", args.out]
    if suite.resolve() != SUITE_DIR.resolve():
        words += ["--suite", str(suite)]
    if args.cases:
        words += ["--cases", *args.cases]
    if list(args.methods) != list(METHODS):
        words += ["--methods", *args.methods]
    words += set_words(args)
    pictures = sorted(Path(t.figure_path).relative_to(out) for t in tasks
                      if t.figure_path and Path(t.figure_path).is_file())
    print(write_maps_markdown(records, pooled, args.methods, out / "summary.md",
                              command=" ".join(shlex.quote(w) for w in words), wall_s=wall_s, figures=pictures), end="")
    failed = sum("error" in r for r in records)
    if failed:
        print(f"scoutworker: {failed} run(s) failed; see 'error' in {out / 'runs.jsonl'}", file=sys.stderr)
        return EXIT_INTERNAL
    return EXIT_OK
