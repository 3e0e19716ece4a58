"""Recording sub-commands of ``scoutworker``: ``record``, ``replay``, ``info``, ``plot`` and ``recover`` (MCAP).

Like ``ros2 bag record|play|info``; the work is done by :mod:`services.recorder` and
:mod:`services.recording_plot`, this module only parses flags and maps failures to exit codes:
a missing, unreadable or non-MCAP file, a bad key expression or Zenoh flag is a user error
(one line on stderr, exit status 2); a Zenoh session that cannot be opened exits with 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
from pathlib import Path

from protocol.errors import KeyExprError
from protocol.keys import DEFAULT_MISSION
from protocol.session import ConfigError, add_zenoh_arguments

__all__ = ["register"]

#: Logger of the recorder tools; ``record`` and ``replay`` show its progress lines by default.
_RECORDER_LOGGER = "services.recorder"


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _positive(text: str) -> float:
    value = _non_negative(text)
    if value == 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _user_error(message: str) -> int:
    """Print one ``scoutworker: ...`` line and return exit status 2.

    Printed here rather than raised as ``services.cli.UserError``: under ``python -m services.cli``
    that module runs as ``__main__``, whose ``UserError`` is another class than the imported one.
    """
    from services.cli import EXIT_USAGE
    print(f"scoutworker: {message}", file=sys.stderr)
    return EXIT_USAGE


def _run(function, args: argparse.Namespace, *, progress: bool = False) -> int:
    """Call ``function(args)``; recorder, key, config and file failures become exit status 2, one line.

    With ``progress`` the recorder's INFO lines (file opened, counts per key) are shown even
    without ``-v``, as ``ros2 bag record`` does.
    """
    import zenoh

    from services.cli import EXIT_INTERNAL
    from services.figure import FigureRecordError
    from services.recorder import RecorderError

    if progress and not args.verbose:
        logging.getLogger(_RECORDER_LOGGER).setLevel(logging.INFO)
    try:
        return function(args)
    except (RecorderError, ConfigError, KeyExprError, FigureRecordError) as exc:
        return _user_error(str(exc))
    except (IsADirectoryError, NotADirectoryError, PermissionError, FileNotFoundError) as exc:
        return _user_error(f"{exc.filename or args.command}: {exc.strerror}")
    except zenoh.ZError as exc:
        print(f"scoutworker: zenoh session failed: {exc}", file=sys.stderr)
        return EXIT_INTERNAL


# -- command functions --------------------------------------------------------------------------------------------

def cmd_record(args: argparse.Namespace) -> int:
    """``scoutworker record -o FILE``: record until SIGINT/SIGTERM (see ``python -m services.recorder``)."""
    from services.recorder.__main__ import run_record
    return _run(run_record, args, progress=True)


def cmd_replay(args: argparse.Namespace) -> int:
    """``scoutworker replay FILE``: republish a recording with its timing scaled by ``--rate``."""
    from services.recorder.__main__ import run_replay
    return _run(run_replay, args, progress=True)


def cmd_info(args: argparse.Namespace) -> int:
    """``scoutworker info FILE...``: channels, types, counts, duration (``--json`` for machines)."""
    from services.recorder.__main__ import run_info
    return _run(run_info, args)


def _plot(args: argparse.Namespace) -> int:
    from services.recording_plot import plot_recording
    out = Path(args.output)
    if not out.parent.is_dir():
        from services.recorder import RecorderError
        raise RecorderError(f"-o {out}: directory {out.parent} does not exist")
    plot_recording(args.path, out, mission=args.mission, title=args.title)
    print(f"wrote {out}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """``scoutworker plot FILE -o mission.png``: the mission picture from the recording alone."""
    return _run(_plot, args)


def _recover(args: argparse.Namespace) -> int:
    from services.recorder import recover
    try:
        counts = recover(args.src, args.dst, overwrite=args.overwrite)
    except ValueError as exc:                     # source and destination are the same file
        return _user_error(str(exc))
    if args.json:
        print(json.dumps(dataclasses.asdict(counts)))
        return 0
    how = f"source truncated: {counts.reason}" if counts.truncated else "source was complete"
    print(f"recovered {counts.messages} messages on {counts.channels} channels into {args.dst} ({how})")
    if counts.orphans:
        print(f"skipped {counts.orphans} messages of channels never defined", file=sys.stderr)
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    """``scoutworker recover SRC DST``: rebuild a finished MCAP from one whose recorder was killed."""
    return _run(_recover, args)


# -- argument parsers ---------------------------------------------------------------------------------------------

def register(sub, commands: dict) -> None:
    """Add ``record``, ``replay``, ``info``, ``plot`` and ``recover`` to the ``scoutworker`` sub-parsers."""
    p = sub.add_parser("record", help="record key expressions over Zenoh to MCAP, like ros2 bag record")
    p.add_argument("-o", "--output", required=True, metavar="FILE.mcap", help="output file (stem when split)")
    p.add_argument("--keys", nargs="+", metavar="EXPR", help="key expressions (default: sw/<mission>/**)")
    p.add_argument("--mission", default=DEFAULT_MISSION, help="mission name (key prefix sw/<mission>)")
    p.add_argument("--max-size", type=_positive, metavar="MB",
                   help="split into FILE_0.mcap, FILE_1.mcap, ... at this size (10^6 bytes)")
    p.add_argument("--max-duration", type=_positive, metavar="S", help="split when a file spans S seconds")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")
    add_zenoh_arguments(p)
    commands["record"] = cmd_record

    p = sub.add_parser("replay", help="republish a recording over Zenoh, like ros2 bag play")
    p.add_argument("path", metavar="FILE.mcap", help="recording file or split stem")
    p.add_argument("--rate", type=_non_negative, default=1.0, help="time scale (0: as fast as possible)")
    p.add_argument("--keys", nargs="+", metavar="EXPR", help="only replay keys matching these expressions")
    p.add_argument("--loop", action="store_true", help="start over at the end (until Ctrl-C)")
    p.add_argument("--start-offset", type=_non_negative, default=0.0, metavar="S",
                   help="skip the first S seconds of the recording")
    p.add_argument("--delay", type=_non_negative, default=0.5, metavar="S",
                   help="wait S seconds after connecting so subscribers are discovered")
    add_zenoh_arguments(p)
    commands["replay"] = cmd_replay

    p = sub.add_parser("info", help="channels, types, counts and duration of recordings, like ros2 bag info")
    p.add_argument("paths", nargs="+", metavar="FILE.mcap", help="recording files or split stems")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    commands["info"] = cmd_info

    p = sub.add_parser("plot", help="draw the mission picture (PNG) from a recording alone")
    p.add_argument("path", metavar="FILE.mcap", help="recording file or split stem")
    p.add_argument("-o", "--output", required=True, metavar="FILE.png", help="where to write the PNG")
    p.add_argument("--mission", default=None, help="mission to draw (default: the first recorded)")
    p.add_argument("--title", default=None, help="replace the first title line")
    commands["plot"] = cmd_plot

    p = sub.add_parser("recover", help="rebuild a recording whose recorder was killed")
    p.add_argument("src", metavar="BROKEN.mcap", help="damaged recording")
    p.add_argument("dst", metavar="FIXED.mcap", help="new, complete recording")
    p.add_argument("--overwrite", action="store_true", help="replace FIXED.mcap if it exists")
    p.add_argument("--json", action="store_true", help="print the counts as JSON")
    commands["recover"] = cmd_recover
