"""``python -m scoutworker.services.bridge``: the bridge service as a Zenoh process."""

import sys

from scoutworker.services.bridge.node import BridgeNode
from scoutworker.services.shell import run_node

if __name__ == "__main__":
    sys.exit(run_node(BridgeNode, "bridge"))
