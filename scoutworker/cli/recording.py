"""Recording sub-commands of ``scoutworker``: ``record``, ``replay``, ``info``, ``plot``, ``recover`` and ``export``
(MCAP).

Like ``ros2 bag record|play|info``; the work is done by :mod:`scoutworker.services.recorder`,
:mod:`scoutworker.figures.recording` and :mod:`scoutworker.export`; this module only parses flags and maps failures
to exit codes:
a missing, unreadable or non-MCAP file, a bad key expression or Zenoh flag is a user error
(one line on stderr, exit status 2); a Zenoh session that cannot be opened exits with 1.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from pathlib import Path

from scoutworker.protocol.errors import KeyExprError
from scoutworker.protocol.session import ConfigError

__all__ = ["register"]

#: Logger of the recorder tools; ``record`` and ``replay`` show its progress lines by default.
_RECORDER_LOGGER = "scoutworker.services.recorder"


def _user_error(message: str) -> int:
    """Print one ``scoutworker: ...`` line and return exit status 2.

    The line and the status that :class:`scoutworker.cli.base.UserError` gives elsewhere, returned by the
    handler itself.
    """
    from scoutworker.services.exit_codes import EXIT_USAGE
    print(f"scoutworker: {message}", file=sys.stderr)
    return EXIT_USAGE


def _run(function, args: argparse.Namespace, *, progress: bool = False) -> int:
    """Call ``function(args)``; recorder, key, config and file failures become exit status 2, one line.

    With ``progress`` the recorder's INFO lines (file opened, counts per key) are shown even
    without ``-v``, as ``ros2 bag record`` does.
    """
    import zenoh

    from scoutworker.services.recorder import RecorderError

    if progress and not args.verbose:
        logging.getLogger(_RECORDER_LOGGER).setLevel(logging.INFO)
    try:
        return function(args)
    except (RecorderError, ConfigError, KeyExprError) as exc:
        return _user_error(str(exc))
    except ValueError as exc:
        # a mission record that cannot be drawn; only plot imports the figure module (and matplotlib)
        figure = sys.modules.get("scoutworker.figures.mission")
        if figure is None or not isinstance(exc, figure.FigureRecordError):
            raise
        return _user_error(str(exc))
    except (IsADirectoryError, NotADirectoryError, PermissionError, FileNotFoundError) as exc:
        if exc.strerror is None:                       # raised without errno fields (foxglove's writer): its text
            return _user_error(f"{args.command}: {exc}")
        return _user_error(f"{exc.filename or args.command}: {exc.strerror}")
    except zenoh.ZError as exc:
        from scoutworker.protocol.session import connection_of, unreachable, zenoh_error_line
        from scoutworker.services.exit_codes import EXIT_INTERNAL, EXIT_UNREACHABLE, UNREACHABLE_HINT
        if not unreachable(exc):
            print(f"scoutworker: zenoh: {zenoh_error_line(exc)}", file=sys.stderr)
            return EXIT_INTERNAL
        print(f"scoutworker: cannot reach the Zenoh router ({connection_of(args)}): {zenoh_error_line(exc)}; "
              f"{UNREACHABLE_HINT}", file=sys.stderr)
        return EXIT_UNREACHABLE


# -- command functions --------------------------------------------------------------------------------------------

def cmd_record(args: argparse.Namespace) -> int:
    """``scoutworker record -o FILE``: record until SIGINT/SIGTERM (see ``python -m scoutworker.services.recorder``)."""
    from scoutworker.services.recorder.__main__ import run_record
    return _run(run_record, args, progress=True)


def cmd_replay(args: argparse.Namespace) -> int:
    """``scoutworker replay FILE``: republish a recording with its timing scaled by ``--rate``."""
    from scoutworker.services.recorder.__main__ import run_replay
    return _run(run_replay, args, progress=True)


def cmd_info(args: argparse.Namespace) -> int:
    """``scoutworker info FILE...``: channels, types, counts, duration (``--json`` for machines)."""
    from scoutworker.services.recorder.__main__ import run_info
    return _run(run_info, args)


def _plot(args: argparse.Namespace) -> int:
    from scoutworker.figures.recording import plot_recording
    out = Path(args.output)
    if not out.parent.is_dir():
        from scoutworker.services.recorder import RecorderError
        raise RecorderError(f"-o {out}: directory {out.parent} does not exist")
    plot_recording(args.path, out, mission=args.mission, title=args.title)
    print(f"wrote {out}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """``scoutworker plot FILE -o mission.png``: the mission picture from the recording alone."""
    return _run(_plot, args)


def _recover(args: argparse.Namespace) -> int:
    from scoutworker.services.recorder.__main__ import run_recover
    try:
        return run_recover(args)
    except ValueError as exc:                     # source and destination are the same file
        return _user_error(str(exc))


def cmd_recover(args: argparse.Namespace) -> int:
    """``scoutworker recover SRC DST``: rebuild a finished MCAP from one whose recorder was killed."""
    return _run(_recover, args)


def _export(args: argparse.Namespace) -> int:
    src, out = args.foxglove or args.rosbag2
    if Path(out).resolve() == Path(src).resolve():
        return _user_error(f"{out}: the output would overwrite the recording")
    if not Path(out).parent.is_dir():
        return _user_error(f"{out}: directory {Path(out).parent} does not exist")
    if not (math.isfinite(args.map_period) and args.map_period >= 0):
        return _user_error(f"--map-period: must be a finite number of seconds >= 0, got {args.map_period}")
    if args.foxglove:
        from scoutworker.export.foxglove_mcap import export_foxglove as export
    else:
        from scoutworker.export.rosbag2 import export_rosbag2 as export
    try:
        summary = export(src, out, mission=args.mission, map_period_s=args.map_period, overwrite=args.overwrite)
    except FileExistsError as exc:
        return _user_error(str(exc))
    counts = ", ".join(f"{topic} {n}" for topic, n in summary.written.items())
    print(f"wrote {out}: mission {summary.mission}: {counts}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """``scoutworker export --foxglove IN.mcap OUT.mcap`` (Foxglove's schemas) or ``--rosbag2 IN.mcap OUT_DIR`` (a
    ROS 2 bag)."""
    return _run(_export, args)


# -- argument parsers ---------------------------------------------------------------------------------------------

def register(sub, commands: dict) -> None:
    """Add ``record``, ``replay``, ``info``, ``plot``, ``recover`` and ``export`` to the ``scoutworker``
    sub-parsers."""
    from scoutworker.services.recorder.args import (
        add_info_arguments,
        add_record_arguments,
        add_recover_arguments,
        add_replay_arguments,
    )

    add_record_arguments(sub.add_parser("record",
                                        help="record key expressions over Zenoh to MCAP, like ros2 bag record"))
    commands["record"] = cmd_record
    add_replay_arguments(sub.add_parser("replay", help="republish a recording over Zenoh, like ros2 bag play"))
    commands["replay"] = cmd_replay
    add_info_arguments(sub.add_parser("info",
                                      help="channels, types, counts and duration of recordings, like ros2 bag info"))
    commands["info"] = cmd_info

    p = sub.add_parser("plot", help="draw the mission picture (PNG) from a recording alone")
    p.add_argument("path", metavar="FILE.mcap", help="recording file or split stem")
    p.add_argument("-o", "--output", required=True, metavar="FILE.png", help="where to write the PNG")
    p.add_argument("--mission", default=None, help="mission to draw (default: the first recorded)")
    p.add_argument("--title", default=None, help="replace the first title line")
    commands["plot"] = cmd_plot

    add_recover_arguments(sub.add_parser("recover", help="rebuild a recording whose recorder was killed"))
    commands["recover"] = cmd_recover

    p = sub.add_parser("export", help="write a recording in another tool's format (Foxglove's schemas, a ROS 2 bag)")
    form = p.add_mutually_exclusive_group(required=True)
    form.add_argument("--foxglove", nargs=2, metavar=("IN.mcap", "OUT.mcap"),
                      help="map, scans, tf, graphs, route, goals and status as foxglove.Grid, LaserScan, "
                           "FrameTransform, SceneUpdate and Log (needs the foxglove extra)")
    form.add_argument("--rosbag2", nargs=2, metavar=("IN.mcap", "OUT_DIR"),
                      help="a ROS 2 bag (MCAP storage): /map OccupancyGrid, /scan LaserScan, /tf, /scout/pose "
                           "PoseStamped, /scout/plan and /worker/route Path, /goals PoseArray (needs the ros extra)")
    p.add_argument("--mission", default=None, help="mission to export (default: the first recorded)")
    p.add_argument("--map-period", type=float, default=1.0, metavar="S",
                   help="at most one whole map per S seconds of log time, and the last (default 1.0)")
    p.add_argument("--overwrite", action="store_true", help="replace the output if it exists (a bag: only a bag)")
    commands["export"] = cmd_export
