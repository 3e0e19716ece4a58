"""``python -m services.bridge``: the bridge service as a Zenoh process."""

import sys

from services.bridge.node import BridgeNode
from services.shell import run_node

if __name__ == "__main__":
    sys.exit(run_node(BridgeNode, "bridge"))
