"""``python -m scoutworker.services.validator``: the validator service as a Zenoh process."""

import sys

from scoutworker.services.shell import run_node
from scoutworker.services.validator.node import ValidatorNode

if __name__ == "__main__":
    sys.exit(run_node(ValidatorNode, "validator"))
