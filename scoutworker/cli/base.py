"""What every ``scoutworker`` sub-command shares: the user error (one line, exit 2), the version, the scenario
named on the command line, the live progress line and the result's summary line. Imports nothing of the other
command modules, which import it."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from scoutworker.services.shell import release
from scoutworker.sim.scenario import SHIPPED_SCENARIOS

__all__ = ["DEFAULT_SCENARIO", "UserError", "progress", "report_result", "scenario_from_args", "summary_line",
           "version"]

DEFAULT_SCENARIO = SHIPPED_SCENARIOS / "single_passage.yaml"


class UserError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


def version() -> str:
    """The installed distribution's version (:func:`scoutworker.services.shell.release`)."""
    return release()


def progress(quiet: bool):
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
    from scoutworker.recon.baselines import METHODS, check_method
    from scoutworker.sim.errors import ScenarioError
    from scoutworker.sim.scenario import load_scenario

    if args.method not in METHODS:
        raise UserError(f"--method: unknown method {args.method!r} (one of {', '.join(METHODS)})")
    check_method(args.method)                          # an extra left out: one line, before anything starts
    try:
        scenario = load_scenario(args.scenario)
        scenario.scout_start(args.start_index)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None
    return scenario




def summary_line(result: dict) -> str:
    """The one-line summary of a result (DESIGN.md section 4), as every mission command prints it."""
    r = result
    route = f"route {r['route_length_m']:.1f} m" if r["route"] else f"unresolved pairs {r['unresolved']}"
    return (f"{r['scenario']} [{r['method']}, seed {r['seed']}]: {r['status']} ({r['termination']}), scout distance "
            f"{r['scout_distance_m']:.1f} m (phase 1 {r['phase1_distance_m']:.1f} m), {r['iterations']} iterations, "
            f"{route}, wall {r['timing_ms']['total_wall'] / 1e3:.1f} s")


def report_result(result: dict, path: str | None) -> None:
    """Write the result JSON (if asked) and print the summary line and the route's points."""
    if path:
        Path(path).write_text(json.dumps(result, indent=1) + "\n")
    print(summary_line(result))
    if result["route"]:
        print("route: " + " ".join(f"({x:.2f}, {y:.2f})" for x, y in result["route"]))
