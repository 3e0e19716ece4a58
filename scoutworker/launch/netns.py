"""A robot and a base station on one Linux machine: two network namespaces joined by a veth pair.

Used by the deployment tests and by ``python -m scoutworker.faults`` to run ``scoutworker launch`` on each side and
cut the link between them (``ip link set DEV down``). Needs root and iproute2; :func:`skip_reason` says why
not when it cannot run. The namespaces ``sw<tag>-base-<pid>`` and ``sw<tag>-robot-<pid>`` and their addresses
(10.213.<x>.1/30 base, .2/30 robot) are made by :func:`netns_pair` and always removed, with every process left
in them.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

from scoutworker.protocol.keys import MissionKeys

_ENV = dict(os.environ, PYTHONUNBUFFERED="1")

# Run inside a namespace (argv: endpoint, mission, then the iteration): exit 0 once the planner reported it.
_ITERATION_SCRIPT = """
import sys, time, zenoh
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.session import make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
with zenoh.open(make_config(mode="client", connect=[sys.argv[1]])) as session:
    bus = ZenohBus(session)
    seen = []
    bus.subscribe(MissionKeys(sys.argv[2]).status, lambda key, msg: seen.append(msg.seq))
    deadline = time.monotonic() + float(sys.argv[4])
    while not any(seq >= int(sys.argv[3]) for seq in seen) and time.monotonic() < deadline:
        bus.spin_once(0.05)
    bus.close()
    sys.exit(0 if any(seq >= int(sys.argv[3]) for seq in seen) else 1)
"""
# Run inside a namespace (argv: endpoint, mission): print the mission's liveliness tokens, one per line.
_ALIVE_SCRIPT = """
import sys, zenoh
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.session import make_config
from scoutworker.protocol.zenoh_bus import ZenohBus
with zenoh.open(make_config(mode="client", connect=[sys.argv[1]])) as session:
    bus = ZenohBus(session)
    print("\\n".join(bus.alive(MissionKeys(sys.argv[2]).alive_all, timeout_s=2.0)))
    bus.close()
"""

__all__ = ["NetnsError", "NetnsPair", "alive_in", "ip", "modules_in", "netns_pair", "skip_reason", "wait_alive",
           "wait_for_iteration"]


class NetnsError(RuntimeError):
    """An ``ip`` command failed (the message is its error line)."""


@dataclass(frozen=True)
class NetnsPair:
    """Two namespaces joined by a veth pair; addresses are dotted quads without prefix length."""

    base: str
    robot: str
    base_ip: str
    robot_ip: str
    robot_dev: str = ""                 # the robot's end of the veth pair (set it down to cut the link)

    def exec(self, ns: str, *argv: str) -> list[str]:
        """``argv`` run inside namespace ``ns``."""
        return ["ip", "netns", "exec", ns, *argv]

    def link(self, up: bool) -> None:
        """Bring the robot's end of the link up or down (a radio in and out of range)."""
        ip("-n", self.robot, "link", "set", self.robot_dev, "up" if up else "down")


def alive_in(pair: NetnsPair, ns: str, endpoint: str, mission: str = "default") -> list[str]:
    """The liveliness tokens of ``mission`` seen from namespace ``ns`` through ``endpoint``."""
    proc = subprocess.run(pair.exec(ns, sys.executable, "-c", _ALIVE_SCRIPT, endpoint, mission),
                          env=_ENV, capture_output=True, text=True, timeout=30)
    return proc.stdout.split()


def wait_alive(pair: NetnsPair, ns: str, endpoint: str, services: Iterable[str], timeout_s: float,
               mission: str = "default") -> bool:
    """Whether every one of ``services`` had its liveliness token seen from ``ns`` within ``timeout_s``."""
    want = {MissionKeys(mission).alive(s) for s in services}
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if want <= set(alive_in(pair, ns, endpoint, mission)):
            return True
        time.sleep(0.5)
    return False


def wait_for_iteration(pair: NetnsPair, ns: str, endpoint: str, seq: int, timeout_s: float,
                       mission: str = "default") -> bool:
    """Whether the planner reported iteration ``seq`` (seen from ``ns``) within ``timeout_s``."""
    try:
        return subprocess.run(pair.exec(ns, sys.executable, "-c", _ITERATION_SCRIPT, endpoint, mission, str(seq),
                                        str(timeout_s)), env=_ENV, capture_output=True,
                              timeout=timeout_s + 30).returncode == 0
    except subprocess.TimeoutExpired:
        return False


def skip_reason() -> str | None:
    """Why namespaces cannot be made here, or None."""
    if sys.platform != "linux":
        return "network namespaces need Linux"
    if os.geteuid() != 0:
        return "creating network namespaces needs root (ip netns add)"
    if shutil.which("ip") is None:
        return "iproute2 ('ip') is not installed"
    return None


def ip(*argv: str) -> None:
    proc = subprocess.run(["ip", *argv], capture_output=True, text=True, timeout=10)
    if proc.returncode != 0:
        raise NetnsError(f"ip {' '.join(argv)}: {proc.stderr.strip()}")


def _pids_in(ns: str) -> list[int]:
    proc = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True, timeout=10)
    return [int(p) for p in proc.stdout.split()] if proc.returncode == 0 else []


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def modules_in(ns: str) -> set[str]:
    """The ``python -m scoutworker.services.X`` modules of the processes in ``ns``."""
    found = set()
    for pid in _pids_in(ns):
        argv = _cmdline(pid).split()
        if "-m" in argv[:-1]:
            found.add(argv[argv.index("-m") + 1])
    return found


def _teardown(pair: NetnsPair, veth: str) -> None:
    for ns in (pair.base, pair.robot):
        for pid in _pids_in(ns):                   # only our own processes live in our namespaces
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
    subprocess.run(["ip", "link", "del", veth], capture_output=True, timeout=10)  # if never moved


@contextlib.contextmanager
def netns_pair(tag: str = "test") -> Iterator[NetnsPair]:
    """Make the pair, yield it, remove it (NetnsError when the namespaces cannot be made)."""
    pid = os.getpid()
    x = pid % 250 + 1
    veth_base, veth_robot = f"swb{pid}", f"swr{pid}"         # interface names: at most 15 characters
    pair = NetnsPair(f"sw{tag}-base-{pid}", f"sw{tag}-robot-{pid}", f"10.213.{x}.1", f"10.213.{x}.2", veth_robot)
    try:
        ip("netns", "add", pair.base)
        ip("netns", "add", pair.robot)
        ip("link", "add", veth_base, "type", "veth", "peer", "name", veth_robot)
        for ns, dev, addr in ((pair.base, veth_base, pair.base_ip), (pair.robot, veth_robot, pair.robot_ip)):
            ip("link", "set", dev, "netns", ns)
            ip("-n", ns, "addr", "add", f"{addr}/30", "dev", dev)
            ip("-n", ns, "link", "set", dev, "up")
            ip("-n", ns, "link", "set", "lo", "up")
        yield pair
    finally:
        _teardown(pair, veth_base)
