"""``python -m scoutworker.services.router``: a Zenoh router of our own (session in router mode), so no external zenohd
is needed."""

from __future__ import annotations

import argparse
import logging
from typing import Sequence

import zenoh

from scoutworker.protocol.session import (
    ConfigError,
    add_zenoh_arguments,
    config_from_args,
    local_router,
    validate_endpoint,
)
from scoutworker.services.shell import LOG_FORMAT, install_stop_handlers

__all__ = ["build_parser", "main"]

log = logging.getLogger("scoutworker.services.router")


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    """Router flags: ``--log-level`` plus the Zenoh session flags (``--mode`` is forced to router)."""
    parser = argparse.ArgumentParser(prog=prog or "python -m scoutworker.services.router",
                                     description="A Zenoh router for scoutworker services.")
    parser.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"),
                        help="Logging level.")
    add_zenoh_arguments(parser)
    return parser


def main(argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """Route until SIGINT/SIGTERM; 0 clean exit, 1 the session failed (port taken), 2 bad configuration."""
    parser = build_parser(prog)
    args = parser.parse_args(None if argv is None else list(argv))
    logging.basicConfig(level=args.log_level, format=LOG_FORMAT)
    logging.getLogger().setLevel(args.log_level)
    args.mode = "router"
    try:
        if args.listen is None and args.config is None:
            args.listen = [validate_endpoint(local_router(), "listen")]   # where every process connects by default
            if args.certs and args.listen[0].startswith("tcp/"):
                args.listen = ["tls/" + args.listen[0][4:]]
        conf = config_from_args(args)
    except ConfigError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    if args.certs and not args.acl:
        log.warning("TLS without --acl: any holder of a certificate of the CA may read and write every key")
    stop = install_stop_handlers()
    try:
        with zenoh.open(conf) as session:
            log.info("router %s listening on %s", session.zid(), ", ".join(args.listen or ["(config file)"]))
            while not stop.wait(0.2):
                pass
    except zenoh.ZError as exc:
        log.error("cannot start the router: %s", exc)
        return 1
    log.info("router stopped")
    return 0

