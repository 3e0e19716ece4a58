"""Recorder command line: ``record`` (the default), ``info``, ``replay`` and ``recover``.

Examples
--------
``python -m scoutworker.services.recorder -o run.mcap --mission demo --connect tcp/127.0.0.1:7447``
``python -m scoutworker.services.recorder info run.mcap``
``python -m scoutworker.services.recorder replay run.mcap --rate 2 --connect tcp/127.0.0.1:7447``
``python -m scoutworker.services.recorder recover killed.mcap fixed.mcap``

Exit status: 0 success, 1 runtime failure (I/O, unreadable recording), 2 bad usage or Zenoh
configuration.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import threading
import time
from typing import Sequence

import zenoh

from scoutworker.protocol.errors import KeyExprError
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.session import ConfigError, config_from_args, connection_of, unreachable, zenoh_error_line
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.services.exit_codes import EXIT_UNREACHABLE, UNREACHABLE_HINT
from scoutworker.services.recorder.args import (
    add_info_arguments,
    add_record_arguments,
    add_recover_arguments,
    add_replay_arguments,
)
from scoutworker.services.recorder.info import format_info, info
from scoutworker.services.recorder.record import Recorder, RecorderError, recording_files
from scoutworker.services.recorder.recover import recover
from scoutworker.services.recorder.replay import replay

logger = logging.getLogger("scoutworker.services.recorder")

SUBCOMMANDS = ("record", "info", "replay", "recover")
#: Receive timeout of one spin of the record loop, seconds (bounds the reaction to signals).
SPIN_PERIOD_S = 0.1
#: How often a recorder that has received nothing says so [s].
QUIET_WARNING_S = 10.0


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    """The argument parser with its four subcommands (``prog``: the command the user typed)."""
    parser = argparse.ArgumentParser(
        prog=prog or "python -m scoutworker.services.recorder",
        description="Record scoutworker traffic to MCAP, and inspect, replay or repair files.")
    parser.add_argument("--log-level", default="INFO",
                        choices=("DEBUG", "INFO", "WARNING", "ERROR"), help="Logging level.")
    sub = parser.add_subparsers(dest="command", metavar="{record,info,replay,recover}")
    add_record_arguments(sub.add_parser("record", help="record key expressions to MCAP (default command)"))
    add_info_arguments(sub.add_parser("info", help="describe recordings"))
    add_replay_arguments(sub.add_parser("replay", help="republish a recording over Zenoh"))
    add_recover_arguments(sub.add_parser("recover", help="rebuild a file whose recorder was killed"))
    return parser


def _stop_on_signals() -> threading.Event:
    """The services' stop handling (signals taken off the spinning thread; see scoutworker.services.shell)."""
    from scoutworker.services.shell import install_stop_handlers
    return install_stop_handlers()


def run_record(args: argparse.Namespace) -> int:
    """Record until SIGINT/SIGTERM; the liveliness token is declared once subscribed."""
    conf = config_from_args(args)
    mission = MissionKeys(args.mission)
    keys = args.keys or [mission.all]
    stop = _stop_on_signals()
    with zenoh.open(conf) as session:
        recorder = Recorder(session, args.output, keys=keys, max_size_mb=args.max_size,
                            max_duration_s=args.max_duration, overwrite=args.overwrite, resume=args.resume)
        try:
            recorder.bus.declare_token(mission.protocol("recorder"))    # the version it records, then alive
            recorder.bus.declare_token(mission.alive("recorder"))
            logger.info("recording %s (%s)", " ".join(keys), connection_of(args))
            quiet_since = time.monotonic()
            while not stop.is_set():
                recorder.spin_once(SPIN_PERIOD_S)
                if recorder.summary.messages == 0 and time.monotonic() - quiet_since > QUIET_WARNING_S:
                    quiet_since = time.monotonic()
                    logger.warning("nothing received on %s yet (a mission running under another --mission? "
                                   "`scoutworker echo 'sw/**'` shows what is there)", " ".join(keys))
        finally:
            summary = recorder.close()
    for key, count in sorted(summary.per_key.items()):
        logger.info("  %s: %d messages", key, count)
    return 0


def run_info(args: argparse.Namespace) -> int:
    """Print :func:`format_info` (or JSON) for every file of every recording given."""
    reports = [info(file) for path in args.paths for file in recording_files(path)]
    if args.json:
        print(json.dumps(reports, indent=2))
    else:
        print("\n\n".join(format_info(report) for report in reports))
    return 0


def run_replay(args: argparse.Namespace) -> int:
    """Replay a recording on a Zenoh session; SIGINT/SIGTERM end it early."""
    from scoutworker.services.recorder.rosbag2_play import (
        ROBOT_TOPICS,
        BagPlayError,
        check_bag,
        is_rosbag2,
        play_rosbag2,
    )

    conf = config_from_args(args)
    bag = is_rosbag2(args.path)
    if bag:
        if args.keys or args.loop:
            raise BagPlayError("--keys and --loop are for MCAP recordings; a ROS 2 bag takes --topics")
        check_bag(args.path, args.topics or ROBOT_TOPICS, args.ros_namespace)   # before connecting
    elif args.topics or args.ros_namespace:
        raise BagPlayError("--topics and --ros-namespace are for ROS 2 bags (a directory with a metadata.yaml)")
    else:
        recording_files(args.path)  # fail before connecting if there is nothing to replay
    stop = _stop_on_signals()
    with zenoh.open(conf) as session:
        bus = ZenohBus(session)
        try:
            if args.delay > 0:
                stop.wait(args.delay)
            started = time.monotonic()
            if bag:
                count = play_rosbag2(args.path, bus, rate=args.rate, topics=args.topics or ROBOT_TOPICS,
                                     namespace=args.ros_namespace, start_offset_s=args.start_offset, stop=stop)
            else:
                count = replay(args.path, bus, rate=args.rate, keys=args.keys, loop=args.loop,
                               start_offset_s=args.start_offset, stop=stop)
            logger.info("replayed %d messages in %.3f s", count, time.monotonic() - started)
        finally:
            bus.close()
    return 0


def run_recover(args: argparse.Namespace) -> int:
    """Rebuild ``dst`` from ``src`` and say what was recovered (``--json``: the counts as JSON)."""
    counts = recover(args.src, args.dst, overwrite=args.overwrite)
    if args.json:
        print(json.dumps(dataclasses.asdict(counts)))
        return 0
    how = f"source truncated: {counts.reason}" if counts.truncated else "source was complete"
    print(f"recovered {counts.messages} messages on {counts.channels} channels into {args.dst} ({how})")
    if counts.orphans:
        print(f"skipped {counts.orphans} messages of channels never defined", file=sys.stderr)
    return 0


_RUNNERS = {"record": run_record, "info": run_info, "replay": run_replay,
            "recover": run_recover}


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """Entry point; returns the exit status (scoutworker.services.exit_codes)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # ``record`` is the default: ``-o FILE ...`` without a subcommand records.
    first = _first_non_global(argv)
    if first == len(argv) or argv[first] not in (*SUBCOMMANDS, "-h", "--help"):
        argv.insert(first, "record")
    parser = build_parser(prog)
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level,
                        format="[%(asctime)s] [%(levelname)s] [%(name)s]: %(message)s")
    try:
        return _RUNNERS[args.command](args)
    except (ConfigError, KeyExprError) as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    except (RecorderError, OSError) as exc:
        logger.error("%s", exc)
        return 1
    except zenoh.ZError as exc:
        if not unreachable(exc):
            logger.error("zenoh: %s", zenoh_error_line(exc))
            return 1
        logger.error("cannot reach the Zenoh router (%s): %s; %s", connection_of(args), zenoh_error_line(exc),
                     UNREACHABLE_HINT)
        return EXIT_UNREACHABLE
    return 0


def _first_non_global(argv: list[str]) -> int:
    """Index after the global options (``--log-level X``) at the front of ``argv``."""
    i = 0
    while i < len(argv) and argv[i].startswith("--log-level"):
        i += 1 if "=" in argv[i] else 2
    return min(i, len(argv))


if __name__ == "__main__":
    sys.exit(main())
