"""``python -m scoutworker.services.foxglove`` (``scoutworker run foxglove``): the mission, live, in Foxglove.

A Foxglove WebSocket server (``foxglove-sdk``, the ``foxglove`` extra) that draws the mission's messages as they
cross Zenoh, with the same topics as ``scoutworker export --foxglove`` (:mod:`.scene`): open Foxglove, connect to
``ws://HOST:8765``. It only listens, so it runs on the robot or the base station, beside any other service; with
``--mcap FILE`` it also writes what it serves. A payload that does not decode is logged and dropped.
"""

from __future__ import annotations

import logging
import sys
import time

import zenoh

from scoutworker.protocol.bus import decode_on
from scoutworker.protocol.errors import DecodeError, UnknownKeyError
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.session import ConfigError, config_from_args, zenoh_error_line
from scoutworker.protocol.zenoh_bus import ZenohBus
from scoutworker.services.exit_codes import EXIT_INTERNAL, EXIT_UNREACHABLE, EXIT_USAGE
from scoutworker.services.foxglove.scene import DRAWN, FoxgloveScene, foxglove_modules
from scoutworker.services.shell import (
    CATCH_UP_TIMEOUT_S,
    LOG_FORMAT,
    SPIN_PERIOD_S,
    build_parser,
    install_stop_handlers,
    open_session,
)

log = logging.getLogger("scoutworker.services.foxglove")


def parser(prog: str | None = None):
    p = build_parser("foxglove", prog)
    p.add_argument("--host", default="127.0.0.1", help="address the WebSocket server binds (default 127.0.0.1; "
                                                       "0.0.0.0 for Foxglove on another machine)")
    p.add_argument("--port", type=int, default=8765, help="WebSocket port (default 8765, Foxglove's)")
    p.add_argument("--map-period", type=float, default=1.0, metavar="S",
                   help="at most one whole map per S seconds (default 1.0)")
    p.add_argument("--mcap", default=None, metavar="FILE", help="also write what is served to this MCAP file")
    return p


def catch_up(bus: ZenohBus, keys: MissionKeys, scene: FoxgloveScene) -> None:
    """Started mid-mission: the ``MissionSpec`` (goals, run), the mapper's whole map and the planner's whole scout
    graph, asked for as the other services ask (nothing answers before a mission: then the scene starts with the
    first message)."""
    for key in (keys.mission, keys.map_snapshot, keys.scout_graph_snapshot):
        answer = bus.get(key, timeout_s=CATCH_UP_TIMEOUT_S)        # None, or a reply decoded as its key's type
        if isinstance(answer, DRAWN) and answer.mission == keys.name:
            scene.add(time.time_ns(), answer)
            log.info("caught up: %s", type(answer).__name__)


#: On stop, how long to wait for the messages already on their way [s].
DRAIN_S = 0.2


def _latch_listener(scene: FoxgloveScene, base: type):
    """A server listener that sends a subscribing client the topic's last message (:meth:`FoxgloveScene.replay`);
    ``base`` is foxglove-sdk's ServerListener (imported with the extra)."""

    class Latch(base):
        def on_subscribe(self, client, channel) -> None:
            try:
                scene.replay(channel.topic)
            except Exception:                   # on the server's thread: said, never raised into it
                log.exception("cannot send %s to a new subscriber", channel.topic)

    return Latch()


def main(argv=None, prog: str | None = None) -> int:
    """Serve until SIGINT/SIGTERM; the exit status (2 bad flags or the extra left out, 4 no router)."""
    args = parser(prog).parse_args(argv)
    logging.basicConfig(level=args.log_level, format=LOG_FORMAT)
    logging.getLogger().setLevel(args.log_level)
    try:
        foxglove, _, _ = foxglove_modules("the Foxglove service")
    except ModuleNotFoundError as exc:
        print(f"{prog or 'python -m scoutworker.services.foxglove'}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:
        keys = MissionKeys(args.mission)
        conf = config_from_args(args)
        live = foxglove.Context()                        # the server's; the recording has its own, so the
        record = foxglove.Context() if args.mcap else None   # copies a late viewer is sent are not written
        scene = FoxgloveScene(live, map_period_s=args.map_period, record_context=record)
    except (ConfigError, ValueError) as exc:
        print(f"{prog or 'python -m scoutworker.services.foxglove'}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    stop = install_stop_handlers()
    session = open_session(conf, args, "foxglove")
    if session is None:
        return EXIT_UNREACHABLE
    writer = None
    try:
        if args.mcap:
            writer = foxglove.open_mcap(args.mcap, allow_overwrite=True, context=record)
        server = foxglove.start_server(name=f"scoutworker {keys.name}", host=args.host, port=args.port,
                                       context=live, server_listener=_latch_listener(scene, foxglove.ServerListener))
    except Exception as exc:                        # the port taken, an address not ours, an --mcap not writable
        if writer is not None:
            writer.close()
        session.close()
        log.error("cannot serve on %s:%d%s: %s", args.host, args.port,
                  f" (--mcap {args.mcap})" if args.mcap else "", exc)
        return EXIT_USAGE
    dropped = 0

    def on_raw(key: str, payload: bytes, stamp_ns: int) -> None:
        nonlocal dropped
        try:
            msg = decode_on(key, payload)            # of the type its key carries, and of the key's mission
        except (DecodeError, UnknownKeyError) as exc:
            dropped += 1
            log.warning("dropping message on %s: %s", key, exc)
            return
        if isinstance(msg, DRAWN) and msg.mission == keys.name:
            try:
                scene.add(stamp_ns, msg)
            except Exception as exc:                 # well-formed, but not drawable: this one only
                # (the rule for every service: a message is logged and dropped, it never stops the service)
                dropped += 1
                log.warning("cannot draw %s on %s: %s", type(msg).__name__, key, exc)

    try:
        bus = ZenohBus(session)
        bus.subscribe_raw(keys.all, on_raw)
        catch_up(bus, keys, scene)
        log.info("foxglove serving mission %r on ws://%s:%d", keys.name, args.host, server.port)
        while not stop.is_set():
            bus.spin_once(SPIN_PERIOD_S)
            try:
                scene.tick(time.time_ns())
            except Exception:                         # a map that cannot be drawn: said, and the service goes on
                log.exception("cannot draw the map")
        bus.spin_once(DRAIN_S)                        # what arrived with the stop (a mission's last route) is drawn
        scene.finish()
    except zenoh.ZError as exc:
        log.error("zenoh session failed: %s", zenoh_error_line(exc))
        return EXIT_INTERNAL
    finally:
        server.stop()
        if writer is not None:
            writer.close()
        session.close()
    log.info("foxglove stopped: %s; %d dropped", ", ".join(f"{t} {n}" for t, n in scene.written.items()), dropped)
    return 0


if __name__ == "__main__":
    sys.exit(main())
