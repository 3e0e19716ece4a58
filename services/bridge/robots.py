"""The robots the bridge service can stand for, chosen with ``--robot``."""

import argparse

#: ``sim``: SimpleSim (lock-step or streaming); ``ros2``: a ROS 2 robot over ``zenoh-bridge-ros2dds``.
ROBOTS = ("sim", "ros2")


def add_robot_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", choices=ROBOTS, default="sim",
                        help="the scout: sim (SimpleSim, the default) or ros2 (a ROS 2 robot over Zenoh, CDR)")
