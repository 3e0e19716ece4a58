"""``python -m services.validator``: the validator service as a Zenoh process."""

import sys

from services.validator.node import ValidatorNode
from services.shell import run_node

if __name__ == "__main__":
    sys.exit(run_node(ValidatorNode, "validator"))
