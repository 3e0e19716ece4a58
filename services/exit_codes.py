"""Exit statuses of every ``scoutworker`` command and service process (documented in the README)."""

#: The command did what it was asked (a mission ran to its end, whatever the verdict).
EXIT_OK = 0
#: An internal failure: a bug; the traceback is logged.
EXIT_INTERNAL = 1
#: Bad flags, a bad scenario, manifest or config file: one line names what.
EXIT_USAGE = 2
#: A mission over Zenoh made no progress for ``--stall`` seconds.
EXIT_STALLED = 3
#: The Zenoh router (or endpoint) could not be reached.
EXIT_UNREACHABLE = 4
#: The mission's services were not all alive within ``--wait`` seconds.
EXIT_SERVICES_MISSING = 5
#: A service reported the mission failed, or it did not end within ``--timeout``.
EXIT_MISSION_FAILED = 6
#: The mission's services speak another protocol version than this build (robot and base on different releases).
EXIT_PROTOCOL_MISMATCH = 7
#: Interrupted (SIGINT) before the end: 128 + 2, as shells report it.
EXIT_INTERRUPTED = 130

UNREACHABLE_HINT = "is a router running? (`scoutworker run router`, or `scoutworker launch deploy/local.yaml`)"
