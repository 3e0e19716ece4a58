"""The flags of the recorder commands, declared once for ``python -m scoutworker.services.recorder`` and
``scoutworker``."""

from __future__ import annotations

import argparse

from scoutworker.protocol.keys import DEFAULT_MISSION
from scoutworker.protocol.session import add_zenoh_arguments

__all__ = ["add_info_arguments", "add_record_arguments", "add_recover_arguments", "add_replay_arguments"]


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


def add_record_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", required=True, metavar="FILE.mcap", help="output file (stem when split)")
    p.add_argument("--keys", nargs="+", metavar="EXPR", help="key expressions (default: sw/<mission>/**)")
    p.add_argument("--mission", default=DEFAULT_MISSION, help="mission name (key prefix sw/<mission>)")
    p.add_argument("--max-size", type=_positive, metavar="MB",
                   help="split into FILE_0.mcap, FILE_1.mcap, ... at this size (10^6 bytes)")
    p.add_argument("--max-duration", type=_positive, metavar="S", help="split when a file spans S seconds")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")
    p.add_argument("--resume", action="store_true",
                   help="go on with a recording whose recorder was killed (its complete messages are kept)")
    add_zenoh_arguments(p, identity="recorder")


def add_replay_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", metavar="FILE.mcap|BAG_DIR",
                   help="recording file or split stem; or a ROS 2 bag directory, played as a ROS 2 robot sends it "
                        "(zenoh-bridge-ros2dds keys, CDR) for the ros2 bridge")
    p.add_argument("--rate", type=_non_negative, default=1.0, help="time scale (0: as fast as possible)")
    p.add_argument("--keys", nargs="+", metavar="EXPR", help="only replay keys matching these expressions")
    p.add_argument("--loop", action="store_true", help="start over at the end (until Ctrl-C)")
    p.add_argument("--start-offset", type=_non_negative, default=0.0, metavar="S",
                   help="skip the first S seconds of the recording")
    p.add_argument("--delay", type=_non_negative, default=0.5, metavar="S",
                   help="wait S seconds after connecting so subscribers are discovered")
    bag = p.add_argument_group("ROS 2 bag (BAG_DIR)")
    bag.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                     help="the bag's topics to play (default: /scan /tf /tf_static /odom, what the ros2 bridge reads)")
    bag.add_argument("--ros-namespace", default="", help="zenoh-bridge-ros2dds's namespace (its keys' prefix)")
    add_zenoh_arguments(p)


def add_info_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("paths", nargs="+", metavar="FILE.mcap", help="recording files or split stems")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")


def add_recover_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("src", metavar="BROKEN.mcap", help="damaged recording")
    p.add_argument("dst", metavar="FIXED.mcap", help="new, complete recording")
    p.add_argument("--overwrite", action="store_true", help="replace FIXED.mcap if it exists")
    p.add_argument("--json", action="store_true", help="print the counts as JSON")
