"""A robot and a base station on one Linux machine: two network namespaces joined by a veth pair.

Used by the deployment tests and by ``python -m services.faults`` to run ``scoutworker launch`` on each side and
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
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

__all__ = ["NetnsError", "NetnsPair", "ip", "modules_in", "netns_pair", "skip_reason"]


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
    """The ``python -m services.X`` modules of the processes in ``ns``."""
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
