"""Zenoh sub-commands of ``scoutworker``: ``run`` a service, ``start`` a mission on running services, ``echo``,
``certs`` (``launch`` is :mod:`scoutworker.cli.launch`)."""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time

from scoutworker.cli.base import report_result, scenario_from_args
from scoutworker.protocol.codec import decode
from scoutworker.protocol.errors import DecodeError, KeyExprError
from scoutworker.protocol.keys import DEFAULT_MISSION, EVERY_KEY, MissionKeys, announced, check_key
from scoutworker.protocol.messages import (
    PROTOCOL_VERSION,
    MapPatch,
    MapSnapshot,
    Message,
    MissionStatus,
    RouteStatus,
    ScoutGoal,
    ScoutScan,
)
from scoutworker.protocol.session import ConfigError, add_zenoh_arguments, config_from_args
from scoutworker.services import MISSION_SERVICES
from scoutworker.services.exit_codes import (
    EXIT_MISSION_FAILED,
    EXIT_OK,
    EXIT_PROTOCOL_MISMATCH,
    EXIT_SERVICES_MISSING,
    EXIT_STALLED,
)
from scoutworker.services.shell import release

__all__ = ["MISSION_SERVICES", "SERVICES", "MissionTimeout", "ProtocolMismatch", "check_protocol", "register",
           "run_zenoh_mission", "summarize", "wait_for_services"]

log = logging.getLogger(__name__)

#: Services ``scoutworker run`` can start (module ``scoutworker.services.<name>``); a mission needs MISSION_SERVICES
#: of them alive before it is published.
SERVICES = ("router", *MISSION_SERVICES, "recorder", "foxglove")


class MissionTimeout(RuntimeError):
    """The services did not come up, or the mission did not end, within the allowed time."""


class ServicesMissing(MissionTimeout):
    """Some of the mission's services were not alive (no liveliness token) within the allowed time."""


class ProtocolMismatch(RuntimeError):
    """Services of the mission speak another protocol version than this build: robot and base run different
    releases. Raised before the mission is published."""


class MissionStalled(MissionTimeout):
    """The mission made no progress (no planner status, no validator answer) for the allowed time: ``missing``
    names the services whose liveliness tokens are gone, ``iteration`` is the last one reported (-1: none)."""

    def __init__(self, stall_s: float, missing: list[str], iteration: int):
        self.stall_s, self.missing, self.iteration = stall_s, missing, iteration
        where = f"after iteration {iteration}" if iteration >= 0 else "before the first iteration"
        who = (f"services not alive: {', '.join(missing)}" if missing
               else "every service is alive, so one of them is stuck")
        super().__init__(f"no progress for {stall_s:.0f} s {where}; {who}")


# -- the mission over Zenoh (shared by ``start`` and ``launch``) --------------------------------------------------


def wait_for_services(bus, keys: MissionKeys, services=MISSION_SERVICES, timeout_s: float = 10.0,
                      stop: threading.Event | None = None) -> None:
    """Spin ``bus`` until a liveliness token of every service in ``services`` is up; then see that they speak this
    build's protocol version (:func:`check_protocol`).

    Raises
    ------
    ServicesMissing
        Naming the services still missing after ``timeout_s`` seconds.
    ProtocolMismatch
        Naming the services that announced another protocol version.
    """
    wanted = {keys.alive(s) for s in services}
    deadline = time.monotonic() + timeout_s
    while True:
        missing = wanted.difference(bus.alive(keys.alive_all, timeout_s=0.5))
        if not missing:
            break
        if time.monotonic() >= deadline or (stop is not None and stop.is_set()):
            names = sorted(k.rsplit("/", 1)[1] for k in missing)
            raise ServicesMissing(f"services not alive after {timeout_s:.0f} s: {', '.join(names)}")
        bus.spin_once(0.1)
    check_protocol(bus, keys, services)


def check_protocol(bus, keys: MissionKeys, services=MISSION_SERVICES) -> None:
    """Raise :class:`ProtocolMismatch` when a service of ``services`` announced another protocol version than this
    build's (:meth:`~scoutworker.protocol.keys.MissionKeys.protocol`); a service that announced none (a release
    before the announcement) is named in one warning and let be: its payloads are still checked one by one."""
    versions = announced(keys, bus.alive(keys.protocol_all, timeout_s=0.5))
    wrong = {s: sorted(versions[s]) for s in services if versions.get(s, {PROTOCOL_VERSION}) != {PROTOCOL_VERSION}}
    silent = [s for s in services if s not in versions]
    if silent:
        log.warning("%s announced no protocol version (an older scoutworker release?); this one speaks %d",
                    ", ".join(silent), PROTOCOL_VERSION)
    if wrong:
        who = ", ".join(f"{s} speaks {'/'.join(map(str, v))}" for s, v in sorted(wrong.items()))
        raise ProtocolMismatch(f"protocol versions differ: {who}, this scoutworker ({release()}) speaks "
                               f"{PROTOCOL_VERSION}; install one release on robot and base")


def run_zenoh_mission(bus, scenario, *, method: str = "ours", seed: int = 0, start_index: int = 0,
                      mission: str = DEFAULT_MISSION, on_status=None, services=MISSION_SERVICES,
                      wait_s: float = 10.0, timeout_s: float = 600.0, stall_s: float = 60.0,
                      stop: threading.Event | None = None) -> dict:
    """Publish a mission to running services, serve it as a queryable, and wait until it ends.

    Waits up to ``wait_s`` seconds for the liveliness tokens of ``services``, then publishes the
    MissionSpec and spins until the planner reports the end and the validator the final route, or
    ``timeout_s`` seconds pass, or ``stall_s`` seconds (0: no limit) pass without a status from the planner (it
    reports every iteration) or an answer from the validator. Returns the result JSON object
    (``MissionCollector.result``).

    Raises
    ------
    MissionStalled
        No progress for ``stall_s`` seconds: which services are gone, or that all are alive and one is stuck.
    MissionTimeout
        Services missing, mission not over in time, or ``stop`` set.
    scoutworker.mission.MissionFailed
        A service reported a failure.
    """
    from scoutworker.mission import MissionCollector, MissionFailed, mission_spec

    keys = MissionKeys(mission)
    spec = mission_spec(scenario, keys, method=method, seed=seed, start_index=start_index)
    progress = [time.monotonic(), -1]                       # when the last status came, and its iteration

    def heard(status) -> None:
        progress[:] = [time.monotonic(), int(status.seq)]
        if on_status is not None:
            on_status(status)
    collector = MissionCollector(bus, keys, on_status=heard, run=spec.run)
    # Serve the spec only once every service is up: a service catching up by query while others still
    # start would run ahead (the bridge's first scan reaching a planner that has no mission yet).
    wait_for_services(bus, keys, services, wait_s, stop)
    queryable = bus.declare_queryable(keys.mission, lambda: spec)
    try:
        t0 = time.perf_counter()
        bus.publish(keys.mission, spec)
        log.info("published mission %r (%s, method %s, seed %d, run %s)", keys.name, scenario.name, method, seed,
                 spec.run)
        deadline = time.monotonic() + timeout_s
        progress[0] = time.monotonic()
        last_answers = (collector.components, collector.route)
        while not collector.done:
            if stop is not None and stop.is_set():
                raise MissionTimeout("interrupted before the mission ended")
            if time.monotonic() > deadline:
                raise MissionTimeout(f"the mission did not end within {timeout_s:.0f} s")
            answers = (collector.components, collector.route)
            if answers[0] is not last_answers[0] or answers[1] is not last_answers[1]:
                # the validator's answers are progress too: a long build (Phase 2, the final route) is no stall
                progress[0], last_answers = time.monotonic(), answers
            if stall_s > 0 and time.monotonic() - progress[0] > stall_s:
                alive = set(bus.alive(keys.alive_all, timeout_s=0.5))
                missing = sorted(s for s in services if keys.alive(s) not in alive)
                raise MissionStalled(stall_s, missing, progress[1])
            bus.spin_once(0.05)
        wall_s = time.perf_counter() - t0
    finally:
        queryable.undeclare()
    if collector.failed:
        raise MissionFailed(collector.failed)
    return collector.result(scenario, method, seed, wall_s)


def summarize(msg: Message) -> str:
    """A short, one-line summary of a message for ``echo``."""
    if isinstance(msg, ScoutScan):
        return f"pose ({msg.pose[0]:.2f}, {msg.pose[1]:.2f}, {msg.pose[2]:.2f}) beams {len(msg.ranges_m)}"
    if isinstance(msg, MapPatch):
        return f"version {msg.version} window {msg.cells.shape[0]}x{msg.cells.shape[1]} at ({msg.row0}, {msg.col0})"
    if isinstance(msg, MapSnapshot):
        return f"version {msg.version} grid {msg.cells.shape[0]}x{msg.cells.shape[1]}"
    if isinstance(msg, ScoutGoal):
        return f"node {msg.node_id} path {len(msg.path)} poses"
    if isinstance(msg, MissionStatus):
        return (f"{msg.state} phase {msg.phase} coverage {msg.coverage:.3f} "
                f"distance {msg.scout_distance_m:.1f} m {msg.reason}").rstrip()
    if isinstance(msg, RouteStatus):
        return f"{msg.status} length {msg.route_length_m:.1f} m final {msg.final}"
    fields = [f for f in ("method", "seed", "phase", "map_version") if hasattr(msg, f)]
    return " ".join(f"{f} {getattr(msg, f)}" for f in fields)


# -- command functions --------------------------------------------------------------------------------------------

def cmd_run(args: argparse.Namespace) -> int:
    """``scoutworker run SERVICE [flags]``: run one service in this process until SIGINT/SIGTERM."""
    argv = list(args.service_args)
    if argv[:1] == ["--"]:
        argv = argv[1:]
    if args.service == "router":
        from scoutworker.services.router import main
        return main(argv, prog="scoutworker run router")
    if args.service == "recorder":
        from scoutworker.services.recorder.__main__ import main
        return main(argv, prog="scoutworker run recorder")
    if args.service == "bridge":                            # its --robot chooses the node
        from scoutworker.services.bridge.__main__ import main as bridge_main
        return bridge_main(argv, prog="scoutworker run bridge")
    if args.service == "foxglove":
        from scoutworker.services.foxglove.__main__ import main as foxglove_main
        return foxglove_main(argv, prog="scoutworker run foxglove")
    import importlib

    from scoutworker.services.shell import run_node
    node_module = importlib.import_module(f"scoutworker.services.{args.service}.node")
    node_cls = getattr(node_module, f"{args.service.capitalize()}Node")
    return run_node(node_cls, args.service, argv, prog=f"scoutworker run {args.service}")


def _zenoh_config(args: argparse.Namespace):
    from scoutworker.cli.base import UserError
    try:
        return config_from_args(args)
    except ConfigError as exc:
        raise UserError(str(exc)) from None


def mission_over_zenoh(args: argparse.Namespace, scenario, bus, stop=None, services=MISSION_SERVICES) -> int:
    """Run the mission of ``args`` on ``bus`` with the progress display, once ``services`` are up and speak this
    build's protocol; the exit status."""
    from scoutworker.cli.base import progress as _progress
    from scoutworker.mission import MissionFailed

    show, end = _progress(getattr(args, "quiet", False))
    try:
        result = run_zenoh_mission(bus, scenario, method=args.method, seed=args.seed, start_index=args.start_index,
                                   mission=args.mission, on_status=show, wait_s=args.wait, timeout_s=args.timeout,
                                   stall_s=args.stall, stop=stop, services=services)
    except MissionStalled as exc:
        end()
        print(f"scoutworker: mission stalled: {exc}", file=sys.stderr)
        return EXIT_STALLED
    except ServicesMissing as exc:
        end()
        print(f"scoutworker: {exc} (started with the same --mission? `scoutworker echo 'sw/**'` shows who is "
              "there)", file=sys.stderr)
        return EXIT_SERVICES_MISSING
    except ProtocolMismatch as exc:
        end()
        print(f"scoutworker: {exc}", file=sys.stderr)
        return EXIT_PROTOCOL_MISMATCH
    except (MissionFailed, MissionTimeout) as exc:
        end()
        print(f"scoutworker: mission failed: {exc}", file=sys.stderr)
        return EXIT_MISSION_FAILED
    end()
    report_result(result, args.result)
    return EXIT_OK


def cmd_start(args: argparse.Namespace) -> int:
    """``scoutworker start S.yaml`` (alias ``mission start``): publish a mission to running services."""
    import zenoh

    from scoutworker.protocol.zenoh_bus import ZenohBus
    scenario = scenario_from_args(args)
    args.mission = args.mission or DEFAULT_MISSION            # the name services started without --mission use
    conf = _zenoh_config(args)
    with zenoh.open(conf) as session:
        bus = ZenohBus(session)
        try:
            return mission_over_zenoh(args, scenario, bus)
        finally:
            bus.close()


def cmd_echo(args: argparse.Namespace) -> int:
    """``scoutworker echo EXPR``: print one line per message (key, type tag, seq, summary) until Ctrl-C."""
    import zenoh

    from scoutworker.cli.base import UserError
    from scoutworker.protocol.zenoh_bus import ZenohBus
    try:
        check_key(args.key_expr)
    except KeyExprError as exc:
        raise UserError(str(exc)) from None
    conf = _zenoh_config(args)
    count = 0

    def on_sample(key: str, data: bytes, stamp_ns: int) -> None:
        nonlocal count
        try:
            msg = decode(data)
        except DecodeError as exc:
            print(f"{key}  <undecodable {len(data)} B: {exc}>", flush=True)
            return
        seq = getattr(msg, "seq", "-")
        print(f"{key}  {msg.TYPE}  seq {seq}  {summarize(msg)}", flush=True)
        count += 1

    with zenoh.open(conf) as session:
        bus = ZenohBus(session)
        bus.subscribe_raw(args.key_expr, on_sample)
        try:
            while args.count is None or count < args.count:
                bus.spin_once(0.1)
        except KeyboardInterrupt:
            pass
        finally:
            bus.close()
    return 0


# -- argument parsers ---------------------------------------------------------------------------------------------

def add_mission_arguments(p: argparse.ArgumentParser, *, scenario_required: bool = True) -> None:
    """Flags of a mission over Zenoh (shared by ``start`` and ``launch``)."""
    from scoutworker.recon.methods import METHODS
    p.add_argument("--method", default="ours", choices=METHODS, help="the planner (default: ours)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the planner (default: 0)")
    p.add_argument("--start-index", type=int, default=0, help="which of scout.starts to use")
    p.add_argument("--result", help="write the result JSON here")
    p.add_argument("--mission", default=None,
                   help=f"mission name (key prefix sw/<mission>; default: {DEFAULT_MISSION} for start, a unique "
                        "name for launch --scenario)")
    p.add_argument("--wait", type=float, default=15.0, metavar="S", help="how long to wait for the services [s]")
    p.add_argument("--timeout", type=float, default=600.0, metavar="S", help="mission time limit [s]")
    p.add_argument("--stall", type=float, default=60.0, metavar="S",
                   help=f"end the mission (exit {EXIT_STALLED}) after this long without progress [s]; 0: never (an "
                        "operator across a radio link that may be out of range for longer)")
    p.add_argument("--quiet", action="store_true", help="no progress display")


def register(sub, commands: dict) -> None:
    """Add ``run``, ``start``, ``echo`` and ``certs`` to the ``scoutworker`` sub-parsers."""
    p = sub.add_parser("run", help="run one service over Zenoh (like python -m scoutworker.services.<name>)")
    p.add_argument("service", choices=SERVICES)
    p.add_argument("service_args", nargs=argparse.REMAINDER, help="the service's own flags (--connect ...)")
    commands["run"] = cmd_run

    p = sub.add_parser("start", help="publish a mission to running services (alias: mission start)")
    p.add_argument("scenario", help="scenario YAML")
    add_mission_arguments(p)
    add_zenoh_arguments(p, identity="operator")
    commands["start"] = cmd_start

    p = sub.add_parser("echo", help="decode and print live messages, like ros2 topic echo")
    p.add_argument("key_expr", nargs="?", default=EVERY_KEY, help=f"key expression (default: {EVERY_KEY})")
    p.add_argument("--count", type=int, default=None, help="exit after this many messages")
    add_zenoh_arguments(p, identity="recorder")                    # reads everything, writes nothing
    commands["echo"] = cmd_echo

    p = sub.add_parser("certs", help="make a development CA and a certificate per role (the secure profile)")
    p.add_argument("directory", help="where to write them (deploy/secure-*.yaml look in deploy/certs)")
    p.add_argument("--host", action="append", default=[], metavar="NAME_OR_IP",
                   help="a name or address the routers are reached at, besides localhost and 127.0.0.1 "
                        "(repeatable; the base station's address for deploy/secure-robot.yaml)")
    p.add_argument("--role", action="append", default=None, metavar="ROLE",
                   help="only these roles (default: every role of the shipped manifests); the CA is kept if "
                        "DIRECTORY has one")
    p.add_argument("--days", type=int, default=365, help="validity (default: 365)")
    commands["certs"] = cmd_certs


def cmd_certs(args) -> int:
    """``scoutworker certs DIR``: write the CA (unless there) and a certificate and key per role."""
    from scoutworker.cli.base import UserError
    from scoutworker.launch.security import ROLES, SecurityError, make_certificates

    if args.days < 1:
        raise UserError(f"--days: must be at least 1, got {args.days}")
    try:
        written = make_certificates(args.directory, args.role or ROLES, hosts=args.host, days=args.days)
    except SecurityError as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"cannot write certificates to {args.directory}: {exc.strerror or exc}") from None
    for path in written:
        print(path)
    return 0
