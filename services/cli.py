"""The ``scoutworker`` command line: missions, services, recordings. Exit 0 ran, 2 user error, 1 internal failure."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import zenoh

from services.common import METHODS
from services.exit_codes import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, EXIT_UNREACHABLE, EXIT_USAGE, UNREACHABLE_HINT

__all__ = ["EXIT_INTERNAL", "EXIT_OK", "EXIT_USAGE", "UserError", "build_parser", "main", "version"]

DEFAULT_SCENARIO = Path(__file__).resolve().parent.parent / "sim" / "scenarios" / "single_passage.yaml"


class UserError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


def version() -> str:
    """The installed distribution's version (``unknown`` from a checkout that was never installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version
    try:
        return dist_version("scoutworker")
    except PackageNotFoundError:
        return "unknown"


def _mission_parser(sub) -> None:
    p = sub.add_parser("mission", help="run a whole mission in one process (in-process bus)")
    p.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO), help="scenario YAML (default: single_passage)")
    p.add_argument("--method", default="ours", choices=METHODS, help="the planner (default: ours)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--start-index", type=int, default=0, help="which of scout.starts to use")
    p.add_argument("--result", help="write the result JSON here")
    p.add_argument("--figure", help="write the mission picture (PNG) here")
    p.add_argument("--quiet", action="store_true", help="no progress display")


def _progress(quiet: bool):
    """A one-line live progress display on stderr (rich), or nothing."""
    if quiet or not sys.stderr.isatty():
        def show(status):
            if not quiet and status.state != "running":
                print(f"mission {status.state}: {status.reason}", file=sys.stderr)
        return show, (lambda: None)
    from rich.console import Console
    from rich.live import Live
    from rich.text import Text
    live = Live(Text("starting"), console=Console(stderr=True), refresh_per_second=8, transient=False)
    live.start()

    def show(status):
        live.update(Text(f"phase {status.phase}  coverage {status.coverage:6.1%}  scout distance "
                         f"{status.scout_distance_m:7.1f} m  iteration {status.iterations:4d}  {status.state} "
                         f"{status.reason}"))
    return show, live.stop


def scenario_from_args(args):
    """The scenario of ``args.scenario`` checked against ``args.method`` and ``args.start_index``; UserError."""
    from sim.errors import ScenarioError
    from sim.scenario import load_scenario

    if args.method not in METHODS:
        raise UserError(f"--method: unknown method {args.method!r} (one of {', '.join(METHODS)})")
    from recon.baselines import check_method
    check_method(args.method)                          # an extra left out: one line, before anything starts
    try:
        scenario = load_scenario(args.scenario)
        scenario.scout_start(args.start_index)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None
    return scenario


def cmd_mission(args) -> int:
    from services.mission import MissionFailed, figure_record, run_mission

    scenario = scenario_from_args(args)
    show, stop = _progress(args.quiet)
    try:
        run = run_mission(scenario, method=args.method, seed=args.seed, start_index=args.start_index,
                          on_status=show)
    except MissionFailed as exc:
        stop()
        print(f"scoutworker: mission failed: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    stop()
    r = run.result
    if args.result:
        Path(args.result).write_text(json.dumps(r, indent=1) + "\n")
    if args.figure:
        from services.figure import draw_mission
        draw_mission(figure_record(run, scenario), args.figure)
    route = f"route {r['route_length_m']:.1f} m" if r["route"] else f"unresolved pairs {r['unresolved']}"
    print(f"{r['scenario']} [{r['method']}, seed {r['seed']}]: {r['status']} ({r['termination']}), scout distance "
          f"{r['scout_distance_m']:.1f} m (phase 1 {r['phase1_distance_m']:.1f} m), {r['iterations']} iterations, "
          f"{route}, wall {r['timing_ms']['total_wall'] / 1e3:.1f} s")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scoutworker", description=__doc__)
    parser.add_argument("--version", action="version", version=f"scoutworker {version()}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-v info, -vv debug)")
    sub = parser.add_subparsers(dest="command", required=True)
    _mission_parser(sub)
    for register in _extensions():
        register(sub, COMMANDS)
    return parser


COMMANDS = {"mission": cmd_mission}


def _extensions():
    """Sub-command groups that live in their own modules: each has ``register(subparsers, commands)``."""
    import importlib
    for name in ("services.cli_services", "services.bench", "services.cli_recording"):
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue
        yield module.register


#: Modules of the optional extras (pyproject.toml) -> the extra that installs them: a robot runs without them.
OPTIONAL = {"matplotlib": "plot", "deap": "bench"}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    # `scoutworker mission start S.yaml` publishes to running services; `scoutworker mission S.yaml` runs in-process
    i = next((k for k, a in enumerate(argv) if not a.startswith("-")), len(argv))
    if argv[i:i + 2] == ["mission", "start"]:
        argv[i:i + 2] = ["start"]
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        return COMMANDS[args.command](args)
    except UserError as exc:
        print(f"scoutworker: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except ModuleNotFoundError as exc:                  # an optional part this installation left out
        if exc.name not in OPTIONAL:
            raise
        print(f"scoutworker: {args.command} needs {exc.name}: pip install 'scoutworker[{OPTIONAL[exc.name]}]'",
              file=sys.stderr)
        return EXIT_USAGE
    except zenoh.ZError as exc:
        from protocol.session import connection_of, unreachable, zenoh_error_line
        if not unreachable(exc):
            print(f"scoutworker: zenoh: {zenoh_error_line(exc)}", file=sys.stderr)
            return EXIT_INTERNAL
        where = f"client of {args.endpoint}" if getattr(args, "endpoint", None) else connection_of(args)
        print(f"scoutworker: cannot reach the Zenoh router ({where}): {zenoh_error_line(exc)}; {UNREACHABLE_HINT}",
              file=sys.stderr)
        return EXIT_UNREACHABLE
    except Exception:                                   # an internal failure: keep the traceback for the report
        logging.getLogger("scoutworker").exception("internal failure")
        return EXIT_INTERNAL


if __name__ == "__main__":
    # run as `python -m services.cli`: use the importable module, so exception classes are the ones others import
    from services.cli import main as _main
    sys.exit(_main())
