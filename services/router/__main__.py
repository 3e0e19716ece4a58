"""``python -m scoutworker.services.router``: the router as a process."""

import sys

from scoutworker.services.router import main

sys.exit(main())
