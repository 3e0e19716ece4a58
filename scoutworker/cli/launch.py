"""``scoutworker launch MANIFEST``: the command line of :class:`scoutworker.launch.launcher.Launcher` (flags,
endpoints, the state directory, a mission run to its end with the processes respawned)."""

from __future__ import annotations

import argparse
import importlib.util
import logging
import shutil
import sys
import tempfile
import threading

from scoutworker.launch.launcher import (
    DEFAULT_ENDPOINT,
    Launcher,
    LaunchError,
    _writable,
    resolve_endpoints,
    with_free_port,
)
from scoutworker.launch.manifest import ManifestError, check_edges, load_manifest, load_peers, with_parameters
from scoutworker.launch.security import SecurityError, identity
from scoutworker.protocol.keys import DEFAULT_MISSION, unique_mission
from scoutworker.protocol.session import ConfigError, certificate_files, make_config, validate_endpoint

log = logging.getLogger("scoutworker.launch.launcher")


def add_launch_arguments(p: argparse.ArgumentParser) -> None:
    """Flags of ``scoutworker launch``."""
    from scoutworker.cli.services import add_mission_arguments
    p.add_argument("manifest", help="launch manifest YAML, or a shipped one by name (local, robot, base, ...)")
    p.add_argument("--scenario", help="publish this scenario's mission, wait for it to end, then stop")
    p.add_argument("--record", metavar="FILE.mcap", help="start the recorder, writing this file")
    p.add_argument("--foxglove", metavar="[HOST:]PORT", type=foxglove_address,
                   help="start the live Foxglove server, bound to HOST (default 127.0.0.1; 0.0.0.0 for Foxglove on "
                        "another machine) and PORT (Foxglove's is 8765); the `foxglove` extra")
    p.add_argument("--param", "-p", action="append", default=[], metavar="PROCESS.NAME=VALUE",
                   help="set a parameter of a process of the manifest, as its parameters block would (repeatable; "
                        "bridge.scan_mode=streaming, bridge.scan_rate_hz=10, bridge.speed_m_s=1.0)")
    p.add_argument("--hosts", nargs="+", choices=("robot", "base"), help="only start these host groups")
    p.add_argument("--endpoint", "--connect", dest="endpoint", metavar="ENDPOINT",
                   help="router endpoint to connect to (default: the manifest's, else " + DEFAULT_ENDPOINT + "); "
                        "with a router in the manifest, the router ours links to (the robot's to the base's)")
    p.add_argument("--listen", metavar="ENDPOINT",
                   help="where our router listens (local processes connect to it, 0.0.0.0 as 127.0.0.1)")
    p.add_argument("--certs", metavar="DIR",
                   help="the secure profile's certificates (`scoutworker certs DIR`; default: the manifest's "
                        "zenoh.certs): TLS with mutual authentication, and access control from the manifest")
    p.add_argument("--state-dir", metavar="DIR",
                   help="where the mission services journal what they are handed, so a respawned one resumes "
                        "where it died (default: a new temporary directory, removed when the launch ends; a "
                        "directory given here is kept, and a launch with the same --mission resumes from it)")
    add_mission_arguments(p)


def foxglove_address(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` -> (host, port); host 127.0.0.1 when left out, an IPv6 address in brackets (``[::1]:8765``)."""
    host, _, port = text.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 < number < 65536 or (host and not host.strip()):
        raise argparse.ArgumentTypeError(f"expected [HOST:]PORT with a port in 1..65535, got {text!r}")
    return (host or "127.0.0.1"), number


def cmd_launch(args: argparse.Namespace) -> int:
    """Run a manifest; with ``--scenario`` until the mission ends, else until SIGINT/SIGTERM."""
    from scoutworker.cli.base import UserError

    try:
        manifest = with_parameters(load_manifest(args.manifest), args.param)
        check_edges([manifest, *load_peers(manifest)])
        picked = False
        if args.listen is not None:
            validate_endpoint(args.listen, "listen")
            asked, args.listen = args.listen, with_free_port(args.listen)     # port 0: one the OS reports free
            picked = args.listen != asked
        # with a router of our own, --connect names the router it links to; our processes connect to ours
        uplink = args.endpoint if "router" in manifest.processes else None
        listen, endpoint = resolve_endpoints(manifest, listen=args.listen,
                                             connect=None if uplink is not None else args.endpoint)
        if listen is not None:                                  # only with a router in the manifest
            validate_endpoint(listen, "listen")
        if endpoint is not None:
            validate_endpoint(endpoint, "connect")
        if uplink is not None:
            validate_endpoint(uplink, "connect")
        if manifest.zenoh.get("config"):
            make_config(config_file=manifest.zenoh["config"])   # a config that does not parse: exit 2 now
        if args.foxglove is not None:
            if "foxglove" not in manifest.processes:
                raise UserError(f"--foxglove: {manifest.name} has no foxglove process (deploy/local.yaml and "
                                "deploy/base.yaml have one)")
            if args.hosts is not None and manifest.processes["foxglove"].host not in args.hosts:
                raise UserError(f"--foxglove: the foxglove process runs on {manifest.processes['foxglove'].host}, "
                                f"which --hosts {' '.join(args.hosts)} leaves out")
            if importlib.util.find_spec("foxglove") is None:
                raise UserError("--foxglove needs the foxglove extra: pip install 'scoutworker[foxglove]'")
    except (ManifestError, ConfigError) as exc:
        raise UserError(str(exc)) from None
    scenario = None
    if args.scenario:
        from scoutworker.cli.base import scenario_from_args
        scenario = scenario_from_args(args)
    named = False
    if args.mission is None:
        # a launch that runs its own mission gets a name of its own, so two on one router never mix; services
        # launched to wait for `mission start` answer the default name, as `mission start` uses it
        args.mission = unique_mission(scenario.name) if scenario is not None else DEFAULT_MISSION
        named = scenario is not None
    state_dir = args.state_dir or tempfile.mkdtemp(prefix="scoutworker-")
    try:
        _writable(state_dir)
        launcher = Launcher(manifest, endpoint=endpoint, listen=listen, mission=args.mission, record=args.record,
                            hosts=args.hosts, uplink=uplink, state_dir=state_dir, certs=args.certs,
                            foxglove=args.foxglove)
        if launcher.certs is not None:
            for child in launcher.children:                   # every certificate there before anything starts
                certificate_files(launcher.certs, identity(child.spec.name, child.spec.host))
            if args.scenario:
                certificate_files(launcher.certs, "operator")
        else:
            log.warning("%s is the open profile: anyone who reaches %s can read and steer the mission (the secure "
                        "profile: deploy/secure-*.yaml, docs/security.md)", manifest.name, listen or endpoint
                        or "its router")
    except (ConfigError, SecurityError, OSError) as exc:
        if args.state_dir is None:
            shutil.rmtree(state_dir, ignore_errors=True)
        if isinstance(exc, OSError) and not isinstance(exc, ConfigError):
            raise UserError(f"--state-dir {state_dir}: {exc.strerror or exc}") from None
        raise UserError(str(exc)) from None
    from scoutworker.services.shell import install_stop_handlers
    stop = install_stop_handlers()
    try:
        try:
            launcher.start()
        except LaunchError as exc:
            raise UserError(str(exc)) from None
        if picked:
            print(f"scoutworker: the router listens on {listen}", file=sys.stderr, flush=True)
        if named:
            print(f"scoutworker: mission {args.mission}", file=sys.stderr, flush=True)
        if scenario is None:
            while not stop.wait(0.2):
                launcher.poll()
            return 0
        return _launch_mission(args, launcher, scenario, endpoint, stop)
    finally:
        codes = launcher.stop()
        log.info("stopped: %s", ", ".join(f"{n} {c}" for n, c in codes.items()))
        if args.state_dir is None:
            shutil.rmtree(state_dir, ignore_errors=True)


def _launch_mission(args: argparse.Namespace, launcher: Launcher, scenario, endpoint: str,
                    stop: threading.Event) -> int:
    import zenoh

    from scoutworker.cli.services import MISSION_SERVICES, mission_over_zenoh
    from scoutworker.protocol.zenoh_bus import ZenohBus

    conf = make_config(mode="client", connect=None if endpoint is None else [endpoint],
                       config_file=launcher.manifest.zenoh.get("config"), certs=launcher.certs,
                       identity="operator")
    with zenoh.open(conf) as session:
        bus = ZenohBus(session)
        watchdog = threading.Thread(target=_watch, args=(launcher, stop), name="respawn", daemon=True)
        watchdog.start()
        try:
            # with a recorder, the mission waits for it too (its first messages are recorded)
            services = (*MISSION_SERVICES, "recorder") if "recorder" in launcher.names else MISSION_SERVICES
            return mission_over_zenoh(args, scenario, bus, stop, services=services)
        finally:
            bus.close()


def _watch(launcher: Launcher, stop: threading.Event) -> None:
    """Respawn dead processes while a mission runs on the main thread."""
    while not stop.wait(0.2) and not launcher._stopping:
        launcher.poll()


def register(sub, commands: dict) -> None:
    """Add ``launch`` to the ``scoutworker`` sub-parsers."""
    p = sub.add_parser("launch", help="start the processes of a launch manifest")
    add_launch_arguments(p)
    commands["launch"] = cmd_launch
