"""``python -m scoutworker.services.bridge`` (``scoutworker run bridge``): the bridge service as a Zenoh process,
its robot chosen by ``--robot``: ``sim`` (SimpleSim, lock-step or streaming) or ``ros2`` (a ROS 2 robot over
``zenoh-bridge-ros2dds``)."""

import argparse
import sys

from scoutworker.services.bridge.robots import add_robot_argument
from scoutworker.services.shell import run_node


def main(argv=None, prog=None) -> int:
    pre = argparse.ArgumentParser(prog=prog, add_help=False)
    add_robot_argument(pre)
    known, _ = pre.parse_known_args(argv)
    if known.robot == "ros2":
        from scoutworker.services.bridge.ros2 import Ros2BridgeNode as node_cls
    else:
        from scoutworker.services.bridge.node import BridgeNode as node_cls
    return run_node(node_cls, "bridge", argv, prog=prog)


if __name__ == "__main__":
    sys.exit(main())
