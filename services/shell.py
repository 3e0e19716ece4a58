"""The process shell shared by every service: flags, Zenoh session, liveliness tokens, spin until a signal."""

from __future__ import annotations

import argparse
import importlib.metadata
import logging
import os
import signal
import threading
import time
from pathlib import Path
from typing import Callable, Sequence

import zenoh

from scoutworker.protocol.bus import Bus
from scoutworker.protocol.errors import KeyExprError
from scoutworker.protocol.journal import Journal, JournalBus, JournalError
from scoutworker.protocol.keys import DEFAULT_MISSION, MissionKeys, announced
from scoutworker.protocol.messages import PROTOCOL_VERSION, MissionSpec
from scoutworker.protocol.session import (
    ConfigError,
    add_zenoh_arguments,
    config_from_args,
    connection_of,
    zenoh_error_line,
)
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.services.exit_codes import EXIT_INTERNAL, EXIT_UNREACHABLE, UNREACHABLE_HINT

__all__ = ["SPIN_PERIOD_S", "CATCH_UP_TIMEOUT_S", "LOG_FORMAT", "build_parser", "catch_up", "install_stop_handlers",
           "journal_path", "resume", "run_node", "serve"]

log = logging.getLogger(__name__)

#: Receive timeout of one spin of the service loop [s]; bounds the reaction time to a signal.
SPIN_PERIOD_S = 0.05
#: How long a starting service waits for an answer to its MissionSpec query [s].
CATCH_UP_TIMEOUT_S = 1.0
#: How often a service that has no mission yet asks for it again [s]: a MissionSpec published while this
#: process could not hear it (a link cut longer than Zenoh's lease, a restart) is served by the operator's
#: queryable, and a node ignores one it already has.
MISSION_RETRY_S = 2.0
#: Log line format of the services (the launcher prefixes the service name).
LOG_FORMAT = "[%(asctime)s] [%(levelname)s] [%(name)s]: %(message)s"

#: A node class: ``node_cls(bus, keys)`` subscribes on construction.
NodeFactory = Callable[[Bus, MissionKeys], object]


def build_parser(service: str, prog: str | None = None) -> argparse.ArgumentParser:
    """``--mission`` and ``--log-level`` plus the Zenoh session flags of :mod:`scoutworker.protocol.session`; ``prog``
    is the command the user typed (default ``python -m scoutworker.services.<service>``)."""
    parser = argparse.ArgumentParser(prog=prog or f"python -m scoutworker.services.{service}",
                                     description=f"The scoutworker {service} service over Zenoh.")
    parser.add_argument("--mission", default=DEFAULT_MISSION, help="Mission name (key prefix sw/<mission>).")
    parser.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"),
                        help="Logging level.")
    parser.add_argument("--state-dir", metavar="DIR",
                        help="journal what this service is handed under DIR/<mission>/, and resume from the "
                             "journal there when it is restarted (`scoutworker launch` gives each launch one)")
    add_zenoh_arguments(parser, identity=service)
    return parser


def install_stop_handlers() -> threading.Event:
    """An Event set by the first SIGINT or SIGTERM; a second one exits at once with status 128 + signal.

    Call from the main thread before opening the Zenoh session. The signals are blocked in the main
    thread (and so in Zenoh's threads, started later): a handler interrupting the spin loop's blocking
    ``queue.SimpleQueue.get(timeout=...)`` can leave it stuck for good. They are taken either by a thread
    that does not block them (numpy's BLAS workers; the Python handler then runs on the main thread at
    its next bytecode) or by a ``sigwait`` thread.
    """
    stop = threading.Event()
    signals = {signal.SIGINT, signal.SIGTERM}

    def on_signal(signum: int, frame: object = None) -> None:
        if stop.is_set():
            log.warning("received %s again, exiting at once", signal.Signals(signum).name)
            os._exit(128 + signum)
        log.info("received %s, shutting down", signal.Signals(signum).name)
        stop.set()

    for signum in signals:
        signal.signal(signum, on_signal)
    signal.pthread_sigmask(signal.SIG_BLOCK, signals)

    def wait_for_signals() -> None:
        while True:
            on_signal(signal.sigwait(signals))

    threading.Thread(target=wait_for_signals, name="signals", daemon=True).start()
    return stop


def catch_up(bus: Bus, keys: MissionKeys, node: object, timeout_s: float = CATCH_UP_TIMEOUT_S,
             quiet: bool = False) -> bool:
    """Query the MissionSpec and hand it to the node's ``_on_mission`` handler; True if one answered.

    A node ignores a repeated MissionSpec, so a late query answer after a live publication is harmless.
    """
    spec = bus.get(keys.mission, timeout_s=timeout_s)
    if not isinstance(spec, MissionSpec):
        (log.debug if quiet else log.info)("no mission published yet on %s; waiting for one", keys.mission)
        return False
    handler = getattr(node, "_on_mission", None)
    if handler is None:
        return False
    log.info("caught up with mission %r (method %s, seed %d)", spec.mission, spec.method, spec.seed)
    if isinstance(bus, JournalBus):
        bus.call(handler, keys.mission, spec)
    else:
        handler(keys.mission, spec)
    return True


def journal_path(state_dir: str | Path, keys: MissionKeys, service: str) -> Path:
    """Where ``service`` journals mission ``keys.name`` under ``state_dir``."""
    return Path(state_dir) / keys.name / f"{service}.journal"


def resume(bus: JournalBus, node: object, service: str, keys: MissionKeys | None = None) -> bool:
    """Bring a new node to where the journal ends (a restarted process); False when there is nothing to resume.

    With ``keys``, the MissionSpec served now is asked first: a journal of another run of the mission (one that
    holds no MissionSpec of the run served now: a ``--state-dir`` used again) is set aside, not replayed."""
    journal = bus.journal
    if not journal.entries:
        return False
    logger = logging.getLogger(f"scoutworker.services.{service}")
    if keys is not None:
        # the node may have refused a MissionSpec before it took the one served now: any of them may be it
        journaled = {(m.run, m.stamp_ns): m for _, _, _, m in journal.entries if isinstance(m, MissionSpec)}
        live = bus.inner.get(keys.mission, timeout_s=CATCH_UP_TIMEOUT_S)
        if isinstance(live, MissionSpec) and journaled and (live.run, live.stamp_ns) not in journaled:
            journaled = next(iter(journaled.values()))
            aside = journal.path.with_name(f"{journal.path.name}.{journaled.stamp_ns}")
            journal.close()
            os.replace(journal.path, aside)
            bus.journal = Journal(journal.path)
            logger.warning("%s: the journal is of an earlier run of mission %r (another MissionSpec); kept as %s, "
                           "starting afresh", service, keys.name, aside)
            return False
    t0 = time.perf_counter()
    handed = bus.replay(node)
    logger.warning("%s resumed from its journal %s: %d messages handed again in %.2f s", service, journal.path,
                   handed, time.perf_counter() - t0)
    return True


def release() -> str:
    """The installed scoutworker release (``0+unknown`` in a checkout that is not installed)."""
    try:
        return importlib.metadata.version("scoutworker")
    except importlib.metadata.PackageNotFoundError:
        return "0+unknown"


def protocol_mismatches(bus: ZenohBus, keys: MissionKeys, service: str) -> list[str]:
    """One line for each service up on the mission that announced another protocol version than this build's
    (robot and base on different releases): said by the one that comes up second. Empty where the access control
    does not let this service ask (the operator's check before a mission remains)."""
    try:
        versions = announced(keys, bus.alive(keys.protocol_all, timeout_s=0.5))
    except zenoh.ZError:
        return []
    return [f"{peer} speaks protocol {'/'.join(map(str, sorted(v - {PROTOCOL_VERSION})))}, this {service} speaks "
            f"{PROTOCOL_VERSION} (scoutworker {release()}): its messages will be dropped; install one release on "
            "robot and base"
            for peer, v in sorted(versions.items()) if v - {PROTOCOL_VERSION}]


def serve(bus: ZenohBus, keys: MissionKeys, node_cls: NodeFactory, service: str,
          stop: threading.Event, state_dir: str | Path | None = None) -> object:
    """Attach ``node_cls`` to ``bus``, catch up (or resume from the journal under ``state_dir``), declare the
    liveliness tokens (the protocol version, then alive), spin until ``stop`` is set."""
    # a node whose inputs come from outside the mission (a robot) says journaled = False: nothing to replay
    if state_dir is not None and getattr(node_cls, "journaled", True):
        bus = JournalBus(bus, Journal(journal_path(state_dir, keys, service)))
    node = node_cls(bus, keys)
    bus.declare_publishers(k for k in keys.typed()                      # the snapshots are queryables
                           if k not in (keys.map_snapshot, keys.scout_graph_snapshot))
    if not (isinstance(bus, JournalBus) and resume(bus, node, service, keys)):
        catch_up(bus, keys, node)
    bus.declare_token(keys.protocol(service))       # the protocol version, announced before alive
    bus.declare_token(keys.alive(service))  # after catching up: alive means subscribed and ready
    logger = logging.getLogger(f"scoutworker.services.{service}")
    logger.info("%s ready on mission %r", service, keys.name)
    for line in protocol_mismatches(bus, keys, service):
        logger.error("%s", line)
    tick = getattr(node, "tick", None)             # periodic work of a node (timeouts), if it has any
    due = getattr(node, "next_tick_s", None)       # how soon its next tick is due [s] (a streaming bridge's scan)
    asked = time.monotonic()
    try:
        while not stop.is_set():
            bus.spin_once(SPIN_PERIOD_S if due is None else min(SPIN_PERIOD_S, max(0.0, due())))
            if tick is not None:
                tick()
            if not getattr(node, "has_mission", True) and time.monotonic() - asked > MISSION_RETRY_S:
                asked = time.monotonic()
                catch_up(bus, keys, node, timeout_s=0.25, quiet=True)
    finally:
        if isinstance(bus, JournalBus):
            bus.journal.close()
    return node


def open_session(conf, args, service: str):
    """Say where ``service`` connects and open its Zenoh session; None, after one error line, when the router
    cannot be reached."""
    logging.getLogger(f"scoutworker.services.{service}").info("%s connecting: %s", service, connection_of(args))
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        log.error("cannot reach the Zenoh router (%s): %s; %s", connection_of(args), zenoh_error_line(exc),
                  UNREACHABLE_HINT)
        return None


def run_node(node_cls: NodeFactory, service: str, argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """Run one service until SIGINT/SIGTERM; returns the exit status (scoutworker.services.exit_codes: 0 clean, 2 bad
    flags or config, 4 the router cannot be reached)."""
    parser = build_parser(service, prog)
    add_arguments = getattr(node_cls, "add_arguments", None)     # a node's own flags (the bridge's mode)
    if add_arguments is not None:
        add_arguments(parser)
    args = parser.parse_args(None if argv is None else list(argv))
    logging.basicConfig(level=args.log_level, format=LOG_FORMAT)
    logging.getLogger().setLevel(args.log_level)  # also when a CLI configured logging first
    try:
        keys = MissionKeys(args.mission)
        conf = config_from_args(args)
    except (ConfigError, KeyExprError) as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    stop = install_stop_handlers()
    session = open_session(conf, args, service)
    if session is None:
        return EXIT_UNREACHABLE
    try:
        with session:
            bus = ZenohBus(session)
            try:
                factory = getattr(node_cls, "from_args", None)
                serve(bus, keys, factory(args) if factory is not None else node_cls, service, stop, args.state_dir)
            except JournalError as exc:
                log.error("%s", exc)
                return 1
            finally:
                bus.close()
                logging.getLogger(f"scoutworker.services.{service}").info(
                    "%s stopped: %d messages published, %d dropped, %d of another run", service,
                    bus.stats.total("published"), bus.stats.total("dropped"), bus.stats.total("stale"))
    except zenoh.ZError as exc:
        log.error("zenoh session failed: %s", zenoh_error_line(exc))
        return EXIT_INTERNAL
    return 0


