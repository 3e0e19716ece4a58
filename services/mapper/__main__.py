"""``python -m services.mapper``: the mapper service as a Zenoh process."""

import sys

from services.mapper.node import MapperNode
from services.shell import run_node

if __name__ == "__main__":
    sys.exit(run_node(MapperNode, "mapper"))
