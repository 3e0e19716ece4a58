"""``python -m scoutworker``: the ``scoutworker`` command."""

import sys

from scoutworker.cli import main

sys.exit(main())
