"""Zenoh session configuration from command-line flags, shared by every process shell.

Mirrors zenoh-python's ``examples/common.py``: ``--mode``, ``--connect``, ``--listen`` and
``--config`` map onto the Zenoh configuration tree. Unlike the upstream examples, multicast
scouting is *off* by default (robots on shared Wi-Fi must not discover strangers); pass
``--multicast-scouting`` to turn it on. The flag always overrides the config file's
``scouting/multicast/enabled``. Every problem with the configuration is raised as one
:class:`ConfigError` with a one-line message; the shells turn it into exit status 2.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Sequence

import zenoh

from scoutworker.protocol.errors import ProtocolError
from scoutworker.protocol.limits import MAX_PAYLOAD_BYTES

__all__ = [
    "CA_CERTIFICATE",
    "LOCAL_ROUTER",
    "ROUTER_ENV",
    "connection_of",
    "local_router",
    "ConfigError",
    "MODES",
    "add_zenoh_arguments",
    "certificate_files",
    "config_from_args",
    "make_config",
    "validate_endpoint",
    "unreachable",
    "zenoh_error_line",
]

#: Zenoh session modes accepted by ``--mode``.
MODES = ("peer", "client", "router")

# <protocol>/<address>[?<metadata>][#<config>], as Zenoh's endpoint grammar.
_ENDPOINT_RE = re.compile(r"^(?P<proto>[A-Za-z][A-Za-z0-9+-]*)/(?P<addr>[^?#]+)(\?[^#]*)?(#.*)?$")
# Transports whose address is <host>:<port> (host may be a bracketed IPv6 literal).
_HOST_PORT_PROTOCOLS = frozenset({"tcp", "udp", "tls", "quic", "ws"})
_HOST_PORT_RE = re.compile(r"^(?P<host>\[[0-9A-Fa-f:.]+\]|[^:\[\]]+):(?P<port>[0-9]+)$")
# Rust source locations Zenoh appends to its error strings ("... at /root/.cargo/...rs:86.").
_RUST_LOCATION_RE = re.compile(r"\s+at\s+\S+\.rs:\d+\.?")


#: The CA certificate every process of a secure deployment checks the others against (in ``--certs DIR``).
CA_CERTIFICATE = "ca.pem"
#: Where a process connects when no flag says otherwise: the local router (``scoutworker run router``, the router
#: of ``scoutworker launch deploy/local.yaml``), so services started one by one find each other with no flags.
#: The environment variable ``SCOUTWORKER_ROUTER`` names another (:func:`local_router`).
LOCAL_ROUTER = "tcp/127.0.0.1:7447"
ROUTER_ENV = "SCOUTWORKER_ROUTER"


def local_router() -> str:
    """The local router's endpoint: ``$SCOUTWORKER_ROUTER`` if set, else :data:`LOCAL_ROUTER`."""
    import os
    value = os.environ.get(ROUTER_ENV, "").strip()
    if not value:
        return LOCAL_ROUTER
    try:
        return validate_endpoint(value, "connect")
    except ConfigError:
        raise ConfigError(f"${ROUTER_ENV}={value[:200]!r} is not an endpoint: expected <protocol>/<host>:<port>, "
                          f"e.g. {LOCAL_ROUTER}") from None


class ConfigError(ProtocolError):
    """The Zenoh configuration (file, flag or endpoint) is invalid."""


def certificate_files(directory: str | Path, identity: str) -> tuple[Path, Path, Path]:
    """(CA certificate, ``identity``'s certificate, its key) under ``directory``; ConfigError naming the first
    one missing."""
    d = Path(directory).expanduser()
    files = (d / CA_CERTIFICATE, d / f"{identity}.pem", d / f"{identity}.key")
    for f in files:
        if not f.is_file():
            raise ConfigError(f"no {f.name} in {d} (`scoutworker certs {d}` makes development certificates)")
    return files


def add_zenoh_arguments(parser: argparse.ArgumentParser, identity: str | None = None) -> argparse.ArgumentParser:
    """Add the Zenoh session flags to ``parser`` (in their own argument group) and return it; ``identity`` is
    the default certificate of ``--certs`` (the service's role)."""
    group = parser.add_argument_group("zenoh")
    group.add_argument(
        "--mode", "-m", choices=MODES, default=None,
        help=f"Zenoh session mode (default: client of the local router, {LOCAL_ROUTER} or ${ROUTER_ENV}, when no "
             "other Zenoh flag is given; else peer)."
    )
    group.add_argument(
        "--connect",
        "-e",
        metavar="ENDPOINT",
        action="append",
        default=None,
        help="Endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable).",
    )
    group.add_argument(
        "--listen",
        "-l",
        metavar="ENDPOINT",
        action="append",
        default=None,
        help="Endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).",
    )
    group.add_argument(
        "--config", "-c", metavar="FILE.json5", default=None, help="Zenoh configuration file."
    )
    group.add_argument(
        "--certs", metavar="DIR", default=None,
        help="TLS with mutual authentication: the CA ca.pem and this process's IDENTITY.pem / IDENTITY.key "
             "in DIR (`scoutworker certs DIR`); use tls/ endpoints")
    group.add_argument(
        "--identity", metavar="ROLE", default=identity,
        help=f"which certificate of --certs this process presents (default: {identity or 'none'})")
    group.add_argument(
        "--acl", metavar="FILE.json", default=None,
        help="Zenoh access_control block (JSON) for a router (`scoutworker launch` makes it from the manifest)")
    _on_off(group, "multicast-scouting", "multicast scouting", "use explicit endpoints")
    _on_off(group, "shared-memory", "Zenoh's shared-memory transport",
            "its first uses delay a session's first 3 kB messages")
    return parser


def _on_off(group, name: str, what: str, why_off: str) -> None:
    """``--NAME`` / ``--no-NAME`` flags of a feature that is off by default (``dest`` NAME with underscores)."""
    dest = name.replace("-", "_")
    pair = group.add_mutually_exclusive_group()
    pair.add_argument(f"--{name}", dest=dest, action="store_true", default=False,
                      help=f"Enable {what} (off by default: {why_off}).")
    pair.add_argument(f"--no-{name}", dest=dest, action="store_false", help=f"Disable {what} (the default).")


def connection_of(args: argparse.Namespace) -> str:
    """Where the flags make a session connect, in words: ``client of tcp/127.0.0.1:7447`` and the like."""
    if getattr(args, "config", None) and not (getattr(args, "connect", None) or getattr(args, "listen", None)):
        return f"as {args.config} says"
    mode = getattr(args, "mode", None) or "peer"
    parts = [f"{mode}"]
    if getattr(args, "connect", None):
        parts.append("of " + ", ".join(args.connect))
    if getattr(args, "listen", None):
        parts.append("listening on " + ", ".join(args.listen))
    return " ".join(parts)


def config_from_args(args: argparse.Namespace) -> zenoh.Config:
    """Build a :class:`zenoh.Config` from flags added by :func:`add_zenoh_arguments`.

    With none of ``--mode``, ``--connect``, ``--listen`` and ``--config``, the session is a client of
    :data:`LOCAL_ROUTER` (and ``args`` says so, for :func:`connection_of`).

    Raises
    ------
    ConfigError
        If the config file is missing or does not parse, or an endpoint is malformed.
    """
    if not any(getattr(args, name, None) for name in ("mode", "connect", "listen", "config")):
        router = local_router()
        if getattr(args, "certs", None) and router.startswith("tcp/"):
            router = "tls/" + router[4:]                  # the secure profile's router speaks TLS only
        args.mode, args.connect = "client", [router]
    return make_config(
        mode=getattr(args, "mode", None),
        connect=getattr(args, "connect", None),
        listen=getattr(args, "listen", None),
        config_file=getattr(args, "config", None),
        multicast_scouting=bool(getattr(args, "multicast_scouting", False)),
        shared_memory=bool(getattr(args, "shared_memory", False)),
        certs=getattr(args, "certs", None),
        identity=getattr(args, "identity", None),
        acl=getattr(args, "acl", None),
    )


def make_config(
    *,
    mode: str | None = None,
    connect: Sequence[str] | None = None,
    listen: Sequence[str] | None = None,
    config_file: str | Path | None = None,
    multicast_scouting: bool = False,
    shared_memory: bool = False,
    certs: str | Path | None = None,
    identity: str | None = None,
    acl: str | Path | None = None,
) -> zenoh.Config:
    """Build a :class:`zenoh.Config` from plain values (the programmatic twin of the flags).

    ``connect`` / ``listen`` of ``None`` keep the file's (or Zenoh's default) endpoints; an
    explicit list replaces them. Zenoh's shared-memory transport (on by default in zenoh 1.x for
    payloads over 3072 bytes) is off unless ``shared_memory``: its first uses in a session cost
    5-11 ms per message (``python -m scoutworker.budgets.zenoh_ping`` vs ``--no-shm``), which lands on the
    first scans and patches of a mission, and between robot and base station it is never used.
    A message larger than ``scoutworker.protocol.limits.MAX_PAYLOAD_BYTES`` is dropped by Zenoh on reception.

    ``certs`` (a directory) turns on TLS with mutual authentication: the process checks its peers against the
    CA there and presents ``identity``'s certificate, on the links it opens and, a router, on those it
    accepts. ``acl`` is a JSON file holding a Zenoh ``access_control`` block (scoutworker/launch/security.py).
    """
    conf = _load_file(config_file) if config_file is not None else zenoh.Config()
    if mode is not None:
        if mode not in MODES:
            raise ConfigError(f"invalid zenoh mode {mode!r}: expected one of {', '.join(MODES)}")
        _insert(conf, "mode", mode)
    if connect is not None:
        _insert(conf, "connect/endpoints", [validate_endpoint(e, "connect") for e in connect])
    if listen is not None:
        _insert(conf, "listen/endpoints", [validate_endpoint(e, "listen") for e in listen])
    _insert(conf, "scouting/multicast/enabled", bool(multicast_scouting))
    _insert(conf, "transport/shared_memory/enabled", bool(shared_memory))
    # Zenoh drops a fragmented message larger than this while reassembling it (its default: 1 GiB), so a
    # payload the codec would refuse (scoutworker.protocol.limits) is never held whole in memory; the margin is headers
    _insert(conf, "transport/link/rx/max_message_size", MAX_PAYLOAD_BYTES + 2**20)
    if certs is not None:
        if not identity:
            raise ConfigError("--certs needs --identity: which certificate this process presents")
        plain = [e for e in _endpoints(conf) if not e.startswith(("tls/", "quic/"))]
        if plain:
            raise ConfigError(f"--certs needs tls/ endpoints, got {plain[0]}: a plain link would carry the "
                              "mission unauthenticated")
        ca, cert, key = (str(f.resolve()) for f in certificate_files(certs, identity))
        tls = {"root_ca_certificate": ca, "enable_mtls": True, "verify_name_on_connect": True,
               "connect_certificate": cert, "connect_private_key": key}
        if mode == "router":
            tls.update(listen_certificate=cert, listen_private_key=key)
        _insert(conf, "transport/link/tls", tls)
    if acl is not None:
        path = Path(acl)
        try:
            block = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ConfigError(f"cannot read the access control {path}: {exc}") from None
        _insert(conf, "access_control", block)
    return conf


def _endpoints(conf: zenoh.Config) -> list[str]:
    """The connect and listen endpoints ``conf`` uses in its mode (the lists, or the mode's of lists per mode)."""
    mode = json.loads(conf.get_json("mode")) or "peer"
    found: list[str] = []
    for key in ("connect/endpoints", "listen/endpoints"):
        value = json.loads(conf.get_json(key))
        found += [str(e) for e in ((value.get(mode) if isinstance(value, dict) else value) or [])]
    return found


def validate_endpoint(endpoint: str, role: str = "connect") -> str:
    """Return ``endpoint`` if it is a well-formed Zenoh locator, else raise :class:`ConfigError`.

    Checks the ``<protocol>/<address>`` shape and, for IP transports (tcp, udp, tls, quic,
    ws), a ``<host>:<port>`` address with a port in 0..65535 (0 only for ``listen``).
    """
    match = _ENDPOINT_RE.match(endpoint.strip()) if isinstance(endpoint, str) else None
    if match is None:
        raise ConfigError(
            f"invalid --{role} endpoint {endpoint!r}: "
            "expected <protocol>/<address>[?<metadata>][#<config>], e.g. tcp/127.0.0.1:7447"
        )
    proto, addr = match.group("proto").lower(), match.group("addr")
    if proto in _HOST_PORT_PROTOCOLS:
        host_port = _HOST_PORT_RE.match(addr)
        if host_port is None:
            raise ConfigError(
                f"invalid --{role} endpoint {endpoint!r}: {proto} address must be <host>:<port>"
            )
        port = int(host_port.group("port"))
        lowest = 0 if role == "listen" else 1
        if not lowest <= port <= 65535:
            raise ConfigError(
                f"invalid --{role} endpoint {endpoint!r}: port {port} not in {lowest}..65535"
            )
    return endpoint.strip()


def _load_file(path: str | Path) -> zenoh.Config:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"zenoh config file not found: {path}")
    try:
        return zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        raise ConfigError(f"cannot parse zenoh config {path}: {_one_line(exc)}") from exc


def _insert(conf: zenoh.Config, key: str, value: object) -> None:
    try:
        conf.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise ConfigError(f"invalid zenoh config value {key}={value!r}: {_one_line(exc)}") from exc


def unreachable(exc: BaseException) -> bool:
    """Whether a Zenoh error says no endpoint could be reached (nothing listens, or the TLS handshake failed)."""
    return "Unable to connect" in str(exc)


def zenoh_error_line(exc: BaseException) -> str:
    """A Zenoh error (possibly multi-line, Rust-flavoured) as one readable line."""
    return _one_line(exc)


def _one_line(exc: BaseException) -> str:
    """Condense a (possibly multi-line, Rust-flavoured) Zenoh error into one readable line."""
    text = _RUST_LOCATION_RE.sub("", str(exc))
    lines = [line.strip(" |") for line in text.splitlines()]
    lines = [line for line in lines if line and not line.startswith("^")]
    # json5 parse errors: " --> 3:5", "3 | bad text", "= expected ...": keep position + reason.
    position = next((ln[3:].strip() for ln in lines if ln.startswith("-->")), None)
    reason = next((ln[1:].strip() for ln in lines if ln.startswith("=")), None)
    if reason is not None:
        return f"line:column {position}: {reason}" if position else reason
    return " ".join(lines) or type(exc).__name__


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A Zenoh TCP endpoint ``tcp/HOST:PORT`` on a port the OS reports free now (for tests and local runs)."""
    import socket
    with socket.socket() as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"
