"""``python -m scoutworker.services.planner``: the planner service as a Zenoh process."""

import sys

from scoutworker.services.planner.node import PlannerNode
from scoutworker.services.shell import run_node

if __name__ == "__main__":
    sys.exit(run_node(PlannerNode, "planner"))
