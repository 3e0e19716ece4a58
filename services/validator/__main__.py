"""``python -m services.validator``: the validator service as a Zenoh process."""

import sys

from services.shell import run_node
from services.validator.node import ValidatorNode

if __name__ == "__main__":
    sys.exit(run_node(ValidatorNode, "validator"))
