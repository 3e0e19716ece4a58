"""The ``scoutworker`` command line: missions, services, recordings. Exit 0 ran, 2 user error, 1 internal failure."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import zenoh

from scoutworker.bench import maps as bench_maps
from scoutworker.bench import paper as bench
from scoutworker.cli import launch as cli_launch
from scoutworker.cli import recording as cli_recording
from scoutworker.cli import services as cli_services
from scoutworker.cli.base import DEFAULT_SCENARIO, UserError, progress, scenario_from_args, summary_line, version
from scoutworker.recon.methods import METHODS
from scoutworker.services.exit_codes import (
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_UNREACHABLE,
    EXIT_USAGE,
    UNREACHABLE_HINT,
)

__all__ = ["EXIT_INTERNAL", "EXIT_OK", "EXIT_USAGE", "UserError", "build_parser", "main", "version"]


def _mission_parser(sub) -> None:
    p = sub.add_parser("mission", help="run a whole mission in one process (in-process bus)")
    p.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                   help="scenario YAML, or a shipped scenario by name (default: single_passage)")
    p.add_argument("--method", default="ours", choices=METHODS, help="the planner (default: ours)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--start-index", type=int, default=0, help="which of scout.starts to use")
    p.add_argument("--result", help="write the result JSON here")
    p.add_argument("--figure", help="write the mission picture (PNG) here")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--streaming", nargs=2, type=float, metavar=("HZ", "M_S"),
                   help="the bridge's streaming mode on a virtual clock: scans at HZ while the scout drives at M_S "
                        "m/s (default: lock-step, one scan per goal)")


def cmd_mission(args) -> int:
    from scoutworker.mission import MissionFailed, figure_record, run_mission

    scenario = scenario_from_args(args)
    if args.streaming is not None and not all(0 < v < float("inf") for v in args.streaming):
        raise UserError(f"--streaming: the scan rate and the speed must be finite and > 0, got "
                        f"{' '.join(map(str, args.streaming))}")
    if args.figure:
        import matplotlib  # noqa: F401  (the plot extra: said before the mission runs, not after)
    show, stop = progress(args.quiet)
    try:
        run = run_mission(scenario, method=args.method, seed=args.seed, start_index=args.start_index,
                          on_status=show, streaming=args.streaming)
    except MissionFailed as exc:
        stop()
        print(f"scoutworker: mission failed: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    stop()
    r = run.result
    if args.result:
        Path(args.result).write_text(json.dumps(r, indent=1) + "\n")
    if args.figure:
        from scoutworker.figures.mission import draw_mission
        draw_mission(figure_record(run, scenario), args.figure)
    print(summary_line(r))
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scoutworker", description=__doc__)
    parser.add_argument("--version", action="version", version=f"scoutworker {version()}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-v info, -vv debug)")
    sub = parser.add_subparsers(dest="command", required=True)
    _mission_parser(sub)
    # the sub-command groups of their own modules, each ``register(subparsers, commands)``
    cli_services.register(sub, COMMANDS)
    cli_launch.register(sub, COMMANDS)
    bench_maps.add_parser(bench.register(sub, COMMANDS))
    cli_recording.register(sub, COMMANDS)
    return parser


COMMANDS = {"mission": cmd_mission}


#: Modules of the optional extras (pyproject.toml) -> the extra that installs them: a robot runs without them.
OPTIONAL = {"matplotlib": "plot", "deap": "bench", "foxglove": "foxglove", "rosbags": "ros", "distributed": "cluster"}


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
            logging.getLogger("scoutworker").exception("internal failure")
            return EXIT_INTERNAL
        print(f"scoutworker: {args.command} needs {exc.name}: pip install 'scoutworker[{OPTIONAL[exc.name]}]'",
              file=sys.stderr)
        return EXIT_USAGE
    except zenoh.ZError as exc:
        from scoutworker.protocol.session import connection_of, unreachable, zenoh_error_line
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

