"""``scoutworker launch``: start a manifest's processes, prefix their logs, respawn the dead, stop all on Ctrl-C."""

from __future__ import annotations

import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Sequence

from scoutworker.launch.manifest import Manifest, ProcessSpec, load_peers
from scoutworker.launch.security import identity, write_access_control
from scoutworker.protocol.session import LOCAL_ROUTER

__all__ = ["DEFAULT_ENDPOINT", "Launcher", "LaunchError", "loopback_of",
           "port_taken", "resolve_endpoints", "wait_for_port", "with_free_port"]

log = logging.getLogger(__name__)

#: Router endpoint when neither ``--listen`` nor the manifest names one.
DEFAULT_ENDPOINT = LOCAL_ROUTER
#: Grace period between SIGINT to the children and SIGKILL [s].
STOP_GRACE_S = 5.0
#: How long the router may take to accept connections [s].
ROUTER_READY_S = 10.0
#: The services that journal what they are handed and resume from it when respawned (services/shell.py).
JOURNALED = ("bridge", "mapper", "planner", "validator")


class LaunchError(RuntimeError):
    """A process of the manifest could not be started (e.g. the router never listened)."""


#: Transports over a TCP port (TLS is TCP underneath): what the port checks below look at.
_TCP_PROTOCOLS = ("tcp", "tls")


def wait_for_port(endpoint: str, timeout_s: float) -> bool:
    """Poll until a ``tcp/HOST:PORT`` (or ``tls/``) endpoint accepts connections; True if it did (other
    transports: True)."""
    proto, _, addr = endpoint.partition("/")
    if proto not in _TCP_PROTOCOLS:
        return True
    host, _, port = addr.split("#")[0].split("?")[0].rpartition(":")
    host = host.strip("[]")
    if host in ("0.0.0.0", "::"):
        host = "127.0.0.1"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection((host, int(port)), timeout=0.2):
                return True
        except OSError:
            time.sleep(0.05)
    return False


def _tcp_host_port(endpoint: str) -> tuple[str, int] | None:
    proto, _, addr = endpoint.partition("/")
    if proto not in _TCP_PROTOCOLS:
        return None
    host, _, port = addr.split("#")[0].split("?")[0].rpartition(":")
    return host.strip("[]"), int(port)


def port_taken(endpoint: str) -> bool:
    """Whether something already listens on (or holds) a ``tcp/HOST:PORT`` listen endpoint (False otherwise)."""
    hp = _tcp_host_port(endpoint)
    if hp is None or hp[1] == 0:
        return False
    family = socket.AF_INET6 if ":" in hp[0] else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # a closed router's TIME_WAIT is not "taken"
        try:
            s.bind(hp)
        except OSError:
            return True
    return False


def with_free_port(endpoint: str) -> str:
    """A ``tcp/HOST:0`` listen endpoint with port 0 replaced by one the OS reports free now; others unchanged."""
    hp = _tcp_host_port(endpoint)
    if hp is None or hp[1] != 0:
        return endpoint
    family = socket.AF_INET6 if ":" in hp[0] else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.bind((hp[0], 0))
        port = s.getsockname()[1]
    host = f"[{hp[0]}]" if family == socket.AF_INET6 else hp[0]
    proto, _, rest = endpoint.partition("/")
    tail = rest[min((i for i in (rest.find("?"), rest.find("#")) if i >= 0), default=len(rest)):]
    return f"{proto}/{host}:{port}{tail}"             # metadata (?...) and config (#...) kept


def loopback_of(endpoint: str) -> str:
    """The endpoint a process on the same host connects to for a listen ``endpoint`` (0.0.0.0 -> 127.0.0.1)."""
    proto, _, addr = endpoint.partition("/")
    host, sep, port = addr.rpartition(":")
    wildcard = {"0.0.0.0": "127.0.0.1", "[::]": "[::1]"}
    return f"{proto}/{wildcard[host]}{sep}{port}" if host in wildcard else endpoint


def resolve_endpoints(manifest: Manifest, *, listen: str | None = None,
                      connect: str | None = None) -> tuple[str | None, str | None]:
    """``(listen, connect)`` endpoints of a launch from the flags and the manifest's ``zenoh`` block.

    ``connect`` (what every non-router process connects to): the flag, else the loopback of the ``--listen``
    flag, else the manifest's ``connect``, else the loopback of its ``listen``, else None when its Zenoh
    config file names the endpoints (the robot: the base's address), else :data:`DEFAULT_ENDPOINT`.
    ``listen`` (where our router listens; None when the manifest runs no router): the flag, else the
    manifest's, else ``connect``, else :data:`DEFAULT_ENDPOINT`.
    """
    zconf = manifest.zenoh
    m_listen = (zconf.get("listen") or [None])[0]
    m_connect = (zconf.get("connect") or [None])[0]
    if connect is None:
        if listen is not None:
            connect = loopback_of(listen)
        elif m_connect is not None:
            connect = m_connect
        elif m_listen is not None:
            connect = loopback_of(m_listen)
        elif not zconf.get("config"):
            connect = DEFAULT_ENDPOINT
    if "router" not in manifest.processes:
        return None, connect
    return listen or m_listen or connect or DEFAULT_ENDPOINT, connect


@dataclass
class _Child:
    spec: ProcessSpec
    argv: list[str]
    proc: subprocess.Popen | None = None
    respawns: int = 0
    finished: bool = False                   # exited for good (no respawn left)
    reader: threading.Thread | None = field(default=None, repr=False)


class Launcher:
    """Runs the processes of a manifest as subprocesses of this one.

    Parameters
    ----------
    manifest
        The validated manifest.
    endpoint
        Router endpoint every non-router process connects to; None leaves it to the manifest's Zenoh
        config file.
    listen
        Where the router process listens (default: ``endpoint``).
    mission
        Mission name passed as ``--mission`` to the services.
    uplink
        Another router our router links to (the robot's router to the base station's); None leaves it to the
        manifest's Zenoh config file.
    record
        MCAP output of the recorder; None leaves the recorder out (it is marked ``optional``).
    foxglove
        ``(host, port)`` the live Foxglove server binds; None leaves it out (it is marked ``optional``).
    hosts
        Host groups to start (default: all of the manifest).
    state_dir
        Where the mission services journal what they are handed (``--state-dir``), so one that is respawned
        resumes where it died; None: no journals (a respawned service starts over).
    certs
        Certificates of the secure profile (``--certs``, scoutworker/launch/security.py; default: the manifest's
        ``zenoh.certs``): every process presents its role's, and the router enforces the access control made
        from the manifest and its peers (written under ``state_dir``). None: the open profile.
    output
        Stream the prefixed child log lines go to (default: ``sys.stderr``).
    """

    def __init__(self, manifest: Manifest, *, endpoint: str | None, listen: str | None = None,
                 mission: str = "default", record: str | None = None, hosts: Sequence[str] | None = None,
                 output: IO[str] | None = None, uplink: str | None = None,
                 state_dir: str | Path | None = None, certs: str | Path | None = None,
                 foxglove: tuple[str, int] | None = None) -> None:
        self.manifest = manifest
        self.state_dir = state_dir
        self.certs = certs if certs is not None else manifest.zenoh.get("certs")
        self.acl: Path | None = None
        self._own_dir: Path | None = None
        if self.certs is not None and "router" in manifest.processes:
            if state_dir is None:
                self._own_dir = Path(tempfile.mkdtemp(prefix="scoutworker-"))     # removed by stop()
            where = Path(state_dir) if state_dir is not None else self._own_dir
            where.mkdir(parents=True, exist_ok=True)
            self.acl = write_access_control(where / f"access_control-{manifest.name}.json", manifest,
                                            load_peers(manifest))
        self.endpoint = endpoint
        self.listen = listen or endpoint
        self.uplink = uplink
        self.output = output if output is not None else sys.stderr
        self._lock = threading.Lock()
        self.children: list[_Child] = []
        for spec in manifest.processes.values():
            if hosts is not None and spec.host not in hosts:
                continue
            wanted = {"recorder": record is not None, "foxglove": foxglove is not None}
            if spec.optional and not wanted.get(spec.name, False):
                continue
            self.children.append(_Child(spec, self._argv(spec, mission, record, foxglove)))
        self._stopping = False

    def _argv(self, spec: ProcessSpec, mission: str, record: str | None,
              foxglove: tuple[str, int] | None = None) -> list[str]:
        argv = [sys.executable, "-m", spec.module, *spec.arguments()]
        if self.certs is not None:
            argv += ["--certs", str(self.certs), "--identity", identity(spec.name, spec.host)]
            if spec.name == "router" and self.acl is not None:
                argv += ["--acl", str(self.acl)]
        if spec.name == "router":
            if self.listen is None:
                raise LaunchError("the router needs a listen endpoint (--listen or the manifest's zenoh.listen)")
            argv += ["--listen", self.listen]
            if self.uplink is not None:
                argv += ["--connect", self.uplink]
        else:
            if spec.name == "recorder":
                argv += ["-o", str(record), "--overwrite"]
            elif spec.name == "foxglove" and foxglove is not None:
                argv += ["--host", foxglove[0], "--port", str(foxglove[1])]
            elif self.state_dir is not None and spec.name in JOURNALED:
                argv += ["--state-dir", str(self.state_dir)]
            argv += ["--mission", mission, "--mode", "client"]
            if self.endpoint is not None:
                argv += ["--connect", self.endpoint]
        if self.manifest.zenoh.get("config"):
            argv += ["--config", self.manifest.zenoh["config"]]
        return argv

    @property
    def names(self) -> list[str]:
        """Service names of the processes this launcher runs, in start order."""
        return [c.spec.name for c in self.children]

    def start(self) -> None:
        """Start the router (and wait until it listens), then every other process. A router endpoint that is
        already taken fails at once: the processes would otherwise join whatever listens there."""
        if any(c.spec.name == "router" for c in self.children) and port_taken(self.listen):
            raise LaunchError(f"cannot start the router: {self.listen} is already taken (another launch or "
                              "router?); stop it, or pass --listen with another port (port 0: a free one)")
        for child in self.children:
            self._spawn(child)
            if child.spec.name == "router" and not wait_for_port(self.listen, ROUTER_READY_S):
                self.stop()
                raise LaunchError(f"the router did not listen on {self.listen} within {ROUTER_READY_S:.0f} s")

    def _spawn(self, child: _Child) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        # Own session: Ctrl-C reaches the launcher only, which stops the children in order.
        child.proc = subprocess.Popen(child.argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                      env=env, start_new_session=True)
        log.info("started %s (pid %d): %s", child.spec.name, child.proc.pid, " ".join(child.argv[1:]))
        child.reader = threading.Thread(target=self._pump, args=(child.spec.name, child.proc.stdout),
                                        name=f"log-{child.spec.name}", daemon=True)
        child.reader.start()

    def _pump(self, name: str, stream: IO[str]) -> None:
        """Copy a child's output to ``self.output``, each line prefixed with ``[name]``."""
        for line in stream:
            with self._lock:
                self.output.write(f"[{name}] {line}" if line.endswith("\n") else f"[{name}] {line}\n")
                self.output.flush()
        stream.close()

    def poll(self) -> list[str]:
        """Respawn processes that died (within their limit); return the names of those gone for good."""
        gone = []
        for child in self.children:
            if child.finished or child.proc is None or self._stopping:
                continue
            code = child.proc.poll()
            if code is None:
                continue
            if child.spec.respawn and child.respawns < child.spec.respawn_limit:
                child.respawns += 1
                log.warning("%s exited with status %d; respawning (%d of %d)", child.spec.name, code,
                            child.respawns, child.spec.respawn_limit)
                if child.reader is not None:
                    child.reader.join(timeout=1.0)
                if child.spec.name == "recorder":          # go on with the recording, do not replace it
                    child.argv = [("--resume" if a == "--overwrite" else a) for a in child.argv]
                self._spawn(child)
            else:
                child.finished = True
                log.error("%s exited with status %d%s", child.spec.name, code,
                          "; respawn limit reached" if child.spec.respawn else "")
                gone.append(child.spec.name)
        return gone

    def stop(self, grace_s: float = STOP_GRACE_S) -> dict[str, int | None]:
        """SIGINT every running child (router last), wait ``grace_s``, SIGKILL the rest; name -> exit status."""
        self._stopping = True
        running = [c for c in reversed(self.children) if c.proc is not None and c.proc.poll() is None]
        routers = [c for c in running if c.spec.name == "router"]
        for group in ([c for c in running if c.spec.name != "router"], routers):
            for child in group:
                child.proc.send_signal(signal.SIGINT)
            deadline = time.monotonic() + grace_s
            for child in group:
                try:
                    child.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    log.warning("%s did not stop within %.1f s; killing it", child.spec.name, grace_s)
                    child.proc.kill()
                    child.proc.wait()
        for child in self.children:
            if child.reader is not None:
                child.reader.join(timeout=1.0)
        if self._own_dir is not None:
            shutil.rmtree(self._own_dir, ignore_errors=True)
        return {c.spec.name: (c.proc.returncode if c.proc is not None else None) for c in self.children}

    def __enter__(self) -> Launcher:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()


def _writable(directory: str | Path) -> None:
    """Make ``directory`` and check that files can be written in it (the journals); OSError otherwise."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    probe = d / ".scoutworker-write-test"
    probe.write_bytes(b"")
    probe.unlink()
