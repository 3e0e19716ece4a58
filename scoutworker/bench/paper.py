"""``scoutworker bench paper``: the paper's two experiments as parallel in-process missions, with tables and figures."""

from __future__ import annotations

import contextlib
import json
import logging
import shlex
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from scoutworker.sim.scenario import SHIPPED_SCENARIOS, load_scenario

log = logging.getLogger(__name__)

SCENARIO_DIR = SHIPPED_SCENARIOS


@dataclass(frozen=True)
class Experiment:
    """One experiment of the paper: its default scenarios and methods, and whether every scout start is run."""

    name: str
    scenarios: tuple[str, ...]
    methods: tuple[str, ...]
    all_starts: bool


EXPERIMENTS = {
    "phase1": Experiment("phase1", ("multi_start",), ("ours", "nsga2", "greedy"), all_starts=True),
    "end_to_end": Experiment("end_to_end", ("single_passage", "double_passage", "infeasible", "urban_large"),
                             ("ours", "worker-as-scout", "worker-as-scout-paper", "full"), all_starts=False),
}


@dataclass(frozen=True)
class BenchTask:
    """One mission of the benchmark; picklable, sent to a worker process. ``figure_path`` asks the
    worker to draw the mission picture as well."""

    index: int
    experiment: str
    scenario: str                   # the scenario's name
    scenario_path: str
    method: str
    seed: int
    start_index: int
    figure_path: str | None = None
    overrides: tuple = ()           # ``--set``: (dotted field, value) pairs set on the scenario file

    def identity(self) -> dict:
        out = {"experiment": self.experiment, "scenario": self.scenario, "method": self.method, "seed": self.seed}
        if EXPERIMENTS.get(self.experiment, EXPERIMENTS["end_to_end"]).all_starts:
            out["start_index"] = self.start_index
        if self.overrides:                    # a sweep with --set: its rows are not those of another setting
            out["set"] = set_text(self.overrides)
        return out


def run_task(task: BenchTask) -> dict:
    """Run one mission in this (worker) process and return its runs.jsonl record; never raises.

    The record is the result JSON plus ``experiment`` (and ``start_index`` for all-start
    experiments); a mission that raises gives the task's identity plus ``error``. The mission
    picture is drawn here because a MissionRun does not pickle; a picture that fails to draw adds
    ``figure_error`` and keeps the result.
    """
    try:
        from scoutworker.mission import run_mission

        scenario = load_scenario(task.scenario_path, task.overrides)
        run = run_mission(scenario, method=task.method, seed=task.seed, start_index=task.start_index)
    except Exception as exc:                                        # reported per run, never stops the others
        return error_record(task, exc)
    record = {**run.result, **task.identity()}
    draw_picture(record, run, scenario, task.figure_path)
    return record


def error_record(task, exc: Exception) -> dict:
    """The runs.jsonl record of a task whose mission raised (call it inside the ``except``)."""
    return {**task.identity(), "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=8)}


def draw_picture(record: dict, run, scenario, path: str | None) -> None:
    """Draw the mission picture to ``path`` (when given); a picture that fails adds ``figure_error`` to the
    record and keeps the result."""
    if path is None:
        return
    try:
        from scoutworker.figures.mission import draw_mission
        from scoutworker.mission import figure_record
        draw_mission(figure_record(run, scenario), path)
    except Exception as exc:
        record["figure_error"] = f"{type(exc).__name__}: {exc}"


def _scenario_path(name: str) -> Path:
    """A shipped scenario by name (``single_passage``) or a scenario YAML path of the user's own."""
    from scoutworker.cli.base import UserError
    from scoutworker.sim.errors import ScenarioError
    from scoutworker.sim.scenario import scenario_path
    try:
        path = scenario_path(name)
    except ScenarioError as exc:
        raise UserError(f"--scenarios: {exc}") from None
    if not path.is_file():
        raise UserError(f"--scenarios: no such scenario file {name!r}")
    return path.resolve()


def plan_tasks(experiments, *, runs: int, scenarios=None, methods=None,
               figure_dir: Path | None = None, overrides=()) -> list[BenchTask]:
    """Every mission of the selected experiments: scenarios × methods × (starts) × seeds 0..runs-1.

    ``scenarios`` / ``methods`` replace each experiment's defaults when given; ``overrides`` (``--set``) are set on
    every scenario, each checked here. One mission picture per (scenario, method) is asked of its first run (seed
    0, start 0).
    """
    from scoutworker.cli.base import UserError
    from scoutworker.sim.errors import ScenarioError

    tasks: list[BenchTask] = []
    loaded: dict[str, tuple[str, int]] = {}
    drawn: set[tuple[str, str]] = set()
    for exp_name in experiments:
        exp = EXPERIMENTS[exp_name]
        for sc_arg in scenarios or exp.scenarios:
            path = str(_scenario_path(sc_arg))
            if path not in loaded:
                try:
                    sc = load_scenario(path, overrides)
                except ScenarioError as exc:
                    raise UserError(str(exc)) from None
                loaded[path] = (sc.name, len(sc.scout_starts))
            name, n_starts = loaded[path]
            for method in methods or exp.methods:
                for start in range(n_starts if exp.all_starts else 1):
                    for seed in range(runs):
                        figure = None
                        if figure_dir is not None and (name, method) not in drawn:
                            drawn.add((name, method))
                            figure = str(figure_dir / f"mission_{name}_{method}.png")
                        tasks.append(BenchTask(len(tasks), exp_name, name, path, method, seed, start, figure,
                                               tuple(overrides)))
    return tasks


#: ``--executor`` values besides a scheduler address: worker processes here, or a Dask cluster started here.
LOCAL, DASK_LOCAL = "local", "dask-local"
#: How long to try to reach a Dask scheduler [s].
SCHEDULER_TIMEOUT_S = 30.0


@contextlib.contextmanager
def open_executor(executor: str | None, jobs: int):
    """A ``concurrent.futures`` executor for the missions: ``local`` (default) ``jobs`` worker processes here;
    ``dask-local`` a Dask distributed cluster of ``jobs`` single-threaded worker processes started here; any other
    value the address of a running Dask scheduler (``tcp://host:8786``), whose workers need scoutworker installed.
    The same task gives the same record on any of them (the missions are deterministic)."""
    if executor in (None, LOCAL):
        pool = ProcessPoolExecutor(max_workers=jobs)
        try:
            yield pool
        except BaseException:                   # Ctrl-C or a write error: drop the queued runs, do not wait
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()
        return
    try:
        from distributed import Client, LocalCluster
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(f"--executor {executor} needs dask distributed: pip install 'scoutworker[cluster]'",
                                  name="distributed") from exc
    with contextlib.ExitStack() as stack:
        if executor == DASK_LOCAL:
            cluster = stack.enter_context(LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                                       dashboard_address=":0", silence_logs=logging.WARNING))
            client = stack.enter_context(Client(cluster))
        else:
            from scoutworker.cli.base import UserError
            try:
                client = stack.enter_context(Client(executor, timeout=SCHEDULER_TIMEOUT_S))
            except (OSError, TimeoutError, ValueError) as exc:
                raise UserError(f"--executor {executor}: cannot reach the Dask scheduler: {exc}") from None
        log.info("bench on the Dask cluster of %s (dashboard %s)", client.scheduler.address, client.dashboard_link)
        pool = client.get_executor()
        try:
            yield pool
        except BaseException:
            pool.shutdown(wait=False)
            raise
        pool.shutdown()


def _done_records(runs_path: Path, tasks: list) -> dict[int, dict]:
    """The records of ``runs_path`` (an interrupted sweep's) that answer tasks, by task index: runs that ended
    with an error, and a last line cut short by the interruption, are run again."""
    wanted: dict[tuple, int] = {}
    by_index = {t.index: t for t in tasks}
    for t in tasks:
        wanted[tuple(sorted(t.identity().items()))] = t.index
    keysets = {tuple(sorted(t.identity())) for t in tasks}
    done: dict[int, dict] = {}
    for line in runs_path.read_text().splitlines():
        try:
            record = json.loads(line)
        except ValueError:
            continue                            # the line the interruption cut
        if not isinstance(record, dict) or "error" in record:
            continue
        for keys in keysets:
            if all(k in record for k in keys):
                index = wanted.get(tuple((k, record[k]) for k in keys))
                if index is not None and record.get("set") == by_index[index].identity().get("set"):
                    done[index] = record                # (a row of another --set is not this run)
    return done


def execute(tasks: list[BenchTask], *, jobs: int, runs_path: Path, progress: bool = True, run=None,
            executor: str | None = None, resume: bool = False) -> list[dict]:
    """Run ``tasks`` on ``jobs`` workers of ``executor`` (:func:`open_executor`), appending each record to
    ``runs_path`` as it finishes, then rewrite the file in task order. Returns the records in task order. ``run``
    (default :func:`run_task`) turns one task into its record in the worker process. With ``resume``, the tasks
    whose records ``runs_path`` already holds are not run again (an interrupted sweep goes on)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    records: dict[int, dict] = _done_records(runs_path, tasks) if resume and runs_path.is_file() else {}
    todo = [t for t in tasks if t.index not in records]
    if records:
        log.info("resuming: %d of %d runs already in %s", len(records), len(tasks), runs_path)
    bar = Progress(TextColumn("bench"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                   TextColumn("{task.description}"), console=Console(stderr=True), disable=not progress)
    if resume and records:                      # the file holds them already, maybe with a cut line: rewrite it
        runs_path.write_text("".join(json.dumps(records[t.index]) + "\n" for t in tasks if t.index in records))
    with open_executor(executor, jobs) as pool, bar, open(runs_path, "a" if resume else "w") as out:
        _collect(pool, todo, records, out, bar, run or run_task)
    ordered = [records[t.index] for t in tasks]
    runs_path.write_text("".join(json.dumps(r) + "\n" for r in ordered))
    return ordered


def _collect(pool, tasks, records: dict, out, bar, run) -> None:
    """Submit every task, then record each result as it completes (line to ``out``, bar advanced)."""
    bar_id = bar.add_task("", total=len(tasks))
    futures = {pool.submit(run, t): t for t in tasks}
    for future in as_completed(futures):
        task = futures[future]
        try:
            record = future.result()
        except Exception as exc:                                # the worker process itself died
            record = {**task.identity(), "error": f"{type(exc).__name__}: {exc}"}
        if "error" in record:
            log.error("run %s failed: %s", " ".join(f"{k}={v}" for k, v in task.identity().items()), record["error"])
        records[task.index] = record
        out.write(json.dumps(record) + "\n")
        out.flush()
        bar.update(bar_id, advance=1, description=f"{task.scenario} {task.method} seed {task.seed}")


def _command_line(args) -> str:
    """The command that reproduces this benchmark, rebuilt from the parsed arguments."""
    words = ["scoutworker", "bench", "paper", "--runs", str(args.runs), "--jobs", str(args.jobs), "--out", args.out]
    for flag, values in (("--scenarios", args.scenarios), ("--methods", args.methods),
                         ("--experiments", args.experiments)):
        if values:
            words += [flag, *values]
    return " ".join(shlex.quote(w) for w in words + set_words(args))


def set_text(overrides) -> str:
    """``--set`` pairs as one text for a runs.jsonl row (``scout.sensor.range=10 planner.turning_spots=true``)."""
    return " ".join(f"{field}={json.dumps(value)}" for field, value in overrides)


def set_words(args) -> list[str]:
    """``--set FIELD=VALUE`` words of the parsed arguments, for the command line a summary gives."""
    return [w for text in getattr(args, "set_texts", None) or () for w in ("--set", text)]


def cmd_bench(args) -> int:
    """``scoutworker bench paper``: run, write runs.jsonl / summary.csv / summary.md / figures, print the table."""
    from scoutworker.bench.report import draw_distance_chart, summarize, write_csv, write_markdown
    from scoutworker.cli.base import UserError
    from scoutworker.recon.methods import METHODS
    from scoutworker.services.exit_codes import EXIT_INTERNAL, EXIT_OK

    if args.bench_command != "paper":
        return args.bench_run(args)                     # another bench's own command (bench maps)
    if args.runs < 1:
        raise UserError(f"--runs must be at least 1, got {args.runs}")
    if args.jobs < 1:
        raise UserError(f"--jobs must be at least 1, got {args.jobs}")
    for method in args.methods or ():
        if method not in METHODS:
            raise UserError(f"--methods: unknown method {method!r} (one of {', '.join(METHODS)})")
    from scoutworker.recon.baselines import check_method
    planned = set(args.methods) if args.methods else {m for e in args.experiments for m in EXPERIMENTS[e].methods}
    for method in sorted(planned):
        check_method(method)                             # an extra left out: one line, before any mission
    out = Path(args.out)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    experiments = list(dict.fromkeys(args.experiments))
    tasks = plan_tasks(experiments, runs=args.runs, scenarios=args.scenarios, methods=args.methods,
                       figure_dir=figures, overrides=overrides_of(args))
    log.info("bench paper: %d missions on %d processes into %s", len(tasks), args.jobs, out)
    t0 = time.perf_counter()
    records = execute(tasks, jobs=args.jobs, runs_path=out / "runs.jsonl", progress=not args.quiet,
                      executor=args.executor, resume=args.resume)
    wall_s = time.perf_counter() - t0
    rows = summarize(records)
    write_csv(rows, out / "summary.csv")
    charts = [p for exp in experiments
              if (p := draw_distance_chart(rows, exp, figures / f"distance_{exp}.png")) is not None]
    pictures = sorted(p for t in tasks if t.figure_path and (p := Path(t.figure_path)).is_file())
    command = _command_line(args)
    table = write_markdown(rows, out / "summary.md", command=command, wall_s=wall_s,
                           figures=[p.relative_to(out) for p in charts + pictures])
    print(table, end="")
    failed = sum("error" in r for r in records)
    print(f"{len(records) - failed}/{len(records)} runs completed in {wall_s:.1f} s; phase1 figures are the "
          f"Phase 1 part of whole missions; results in {out}")
    if failed:
        print(f"scoutworker: {failed} run(s) failed; see 'error' in {out / 'runs.jsonl'}", file=sys.stderr)
        return EXIT_INTERNAL
    return EXIT_OK


def add_set_argument(p) -> None:
    """``--set FIELD=VALUE``, shared by the benches: a scenario field set on every scenario of the sweep."""
    p.add_argument("--set", action="append", dest="set_texts", default=[], metavar="FIELD=VALUE",
                   help="set a field of every scenario, as its file would (repeatable; planner.turning_spots=true, "
                        "scout.sensor.range=10): a setting measured on the same runs without editing a file")


def overrides_of(args) -> tuple:
    """The parsed ``--set`` pairs; UserError (one line) for text that is no FIELD=VALUE."""
    from scoutworker.cli.base import UserError
    from scoutworker.sim.scenario import parse_override
    try:
        return tuple(parse_override(text) for text in args.set_texts)
    except ValueError as exc:
        raise UserError(f"--set: {exc}") from None


def add_executor_arguments(p) -> None:
    """``--executor`` and ``--resume``, shared by the benches."""
    p.add_argument("--executor", default=LOCAL, metavar="local|dask-local|ADDRESS",
                   help="where the missions run: local worker processes (default), a Dask distributed cluster "
                        "started here with --jobs workers (dask-local), or the Dask scheduler at ADDRESS "
                        "(tcp://host:8786; its workers need scoutworker installed); the cluster extra")
    p.add_argument("--resume", action="store_true",
                   help="keep the runs OUT/runs.jsonl already holds (an interrupted sweep) and run the rest")


def register(subparsers, commands: dict):
    """Add ``bench`` (with its sub-command ``paper``) to the scoutworker CLI; returns its sub-parsers, where the
    other benches add theirs (each sets ``bench_run``)."""
    bench = subparsers.add_parser("bench", help="benchmarks")
    sub = bench.add_subparsers(dest="bench_command", required=True)
    p = sub.add_parser("paper", help="the paper's experiments (phase1, end_to_end) against the baselines")
    p.add_argument("--runs", type=int, default=10, help="seeds per scenario, method and start (default 10)")
    p.add_argument("--jobs", type=int, default=2, help="parallel worker processes (default 2)")
    p.add_argument("--out", default="bench_out", help="output directory (default ./bench_out)")
    p.add_argument("--scenarios", nargs="+", help="scenario names or YAML paths (replaces each experiment's list)")
    p.add_argument("--methods", nargs="+", help="methods (replaces each experiment's list)")
    p.add_argument("--experiments", nargs="+", choices=tuple(EXPERIMENTS), default=list(EXPERIMENTS))
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_set_argument(p)
    add_executor_arguments(p)
    commands["bench"] = cmd_bench
    return sub
