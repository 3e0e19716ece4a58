"""``python -m scoutworker.services.mapper``: the mapper service as a Zenoh process."""

import sys

from scoutworker.services.mapper.node import MapperNode
from scoutworker.services.shell import run_node

if __name__ == "__main__":
    sys.exit(run_node(MapperNode, "mapper"))
