"""The Bus over Eclipse Zenoh: reliable BLOCK publishers, callbacks dispatched by spinning.

Threading model (like rclpy's single-threaded executor): Zenoh invokes its callbacks on its own
threads; :class:`ZenohBus` never runs node code there. Each Zenoh callback only appends an
event (sample, query, query reply) to one thread-safe inbox; :meth:`ZenohBus.spin_once` and
:meth:`ZenohBus.get`, called on the owner's thread, take events out in arrival order, decode
payloads and call the subscriber callbacks and queryable handlers. Nodes therefore run
single-threaded and need no locks.

Queryables: a query is parked in the inbox and answered by the next ``spin_once`` (or by a
``get`` waiting on the same thread, so a process can query its own queryable without
deadlock); the querier waits for the reply up to its own timeout. Handlers should be cheap.

Payloads are :func:`scoutworker.protocol.codec.encode` bytes with Zenoh encoding ``application/msgpack``.
Every publisher is declared once per key with reliable delivery, congestion control BLOCK and
express off: map and graph messages are large and must never be dropped by a full queue.
"""

from __future__ import annotations

import itertools
import logging
import math
import queue
import time
from dataclasses import dataclass
from typing import Any, Callable, Union

import zenoh

from scoutworker.protocol.bus import Bus, BusStats, Callback, QueryHandler, Subscription, decode_on
from scoutworker.protocol.codec import ENCODING, encode
from scoutworker.protocol.errors import BusClosedError, DecodeError
from scoutworker.protocol.keys import check_key
from scoutworker.protocol.messages import Message

__all__ = ["RawCallback", "ZenohBus"]

logger = logging.getLogger(__name__)

#: Raw subscriber callback: ``callback(key, payload, receive_stamp_ns)`` (ns since the epoch).
RawCallback = Callable[[str, bytes, int], None]

#: Minimum interval between two decode-failure warnings for one key (seconds).
DECODE_WARNING_PERIOD_S = 5.0


def _no_target(*args: object) -> None:
    """The target of a liveliness token: nothing is ever delivered to one."""


class _Handle:
    """Subscriber, raw subscriber, queryable or liveliness token of a :class:`ZenohBus`."""

    __slots__ = ("key_expr", "target", "raw", "active", "entity", "_bus")

    def __init__(self, bus: ZenohBus, key_expr: str, target: Callable[..., Any] | None, *,
                 raw: bool = False) -> None:
        self.key_expr = key_expr
        self.target: Callable[..., Any] = target if target is not None else _no_target   # tokens have none
        self.raw = raw
        self.active = True
        self.entity: Any = None  # the zenoh Subscriber / Queryable / token, set once declared
        self._bus = bus

    def undeclare(self) -> None:
        """Stop delivery (events queued for this handle are discarded) or withdraw the token.

        Idempotent.
        """
        if not self.active:
            return
        self.active = False
        self._bus._forget(self)
        if self.entity is not None:
            try:
                self.entity.undeclare()
            except zenoh.ZError as exc:  # session already closed: nothing left to undeclare
                logger.debug("undeclare %s: %s", self.key_expr, exc)

    def __repr__(self) -> str:
        state = "active" if self.active else "undeclared"
        kind = "raw " if self.raw else ""
        return f"<ZenohBus {kind}handle {self.key_expr!r} {state}>"


@dataclass(frozen=True)
class _SampleEvent:
    handle: _Handle
    key: str
    data: bytes
    stamp_ns: int


@dataclass(frozen=True)
class _QueryEvent:
    handle: _Handle
    query: zenoh.Query


@dataclass(frozen=True)
class _ReplyEvent:
    get_id: int
    reply: zenoh.Reply | None  # None: the query is finalised, no more replies will come


_Event = Union[_SampleEvent, _QueryEvent, _ReplyEvent]


class _WarningLimiter:
    """Log at most one warning per key per ``period_s``, reporting how many were suppressed."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._last: dict[object, tuple[float, int]] = {}

    def warn(self, key: object, fmt: str, *args: object) -> None:
        now = time.monotonic()
        last, suppressed = self._last.get(key, (-math.inf, 0))
        if now - last < self.period_s:
            self._last[key] = (last, suppressed + 1)
            return
        self._last[key] = (now, 0)
        if suppressed:
            logger.warning(fmt + " (%d similar suppressed)", *args, suppressed)
        else:
            logger.warning(fmt, *args)


class ZenohBus(Bus):
    """Bus over a Zenoh session; see the module docstring for the threading model.

    Parameters
    ----------
    session
        An open Zenoh session. It stays the caller's: :meth:`close` undeclares what the bus
        declared and leaves the session open (except for a bus made by :meth:`open`).
    reliable_block
        True (default): reliable delivery and congestion control BLOCK on every key.
        False: best effort and DROP (only for lossy telemetry experiments).

    Not thread-safe apart from the Zenoh callbacks: publish, subscribe, get and spin from one
    thread. The inbox is unbounded (BLOCK end to end): spin regularly.
    """

    def __init__(self, session: zenoh.Session, *, reliable_block: bool = True) -> None:
        self.stats = BusStats()
        self._session = session
        self._owns_session = False
        if reliable_block:
            self._congestion = zenoh.CongestionControl.BLOCK
            self._reliability = zenoh.Reliability.RELIABLE
        else:
            self._congestion = zenoh.CongestionControl.DROP
            self._reliability = zenoh.Reliability.BEST_EFFORT
        self._encoding = zenoh.Encoding(ENCODING)
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._handles: list[_Handle] = []
        self._inbox: queue.SimpleQueue[_Event] = queue.SimpleQueue()
        self._deferred: list[_Event] = []  # taken out by get() while waiting, for spin_once
        self._get_ids = itertools.count(1)
        self._warnings = _WarningLimiter(DECODE_WARNING_PERIOD_S)
        self._closed = False

    @classmethod
    def open(cls, config: zenoh.Config, **kwargs: Any) -> ZenohBus:
        """Open a Zenoh session from ``config`` and return a bus that closes it on :meth:`close`."""
        bus = cls(zenoh.open(config), **kwargs)
        bus._owns_session = True
        return bus

    @property
    def session(self) -> zenoh.Session:
        """The underlying Zenoh session."""
        return self._session

    # -- publishing -----------------------------------------------------------------------

    def publish(self, key: str, msg: Message) -> None:
        if not isinstance(msg, Message):
            raise TypeError(f"can only publish protocol messages, got {type(msg).__name__}")
        self.publish_raw(key, encode(msg))

    def publish_raw(self, key: str, data: bytes) -> None:
        self._check_open()
        data = bytes(data)
        self._publisher(key).put(data)
        self.stats.record_published(key, len(data))

    def declare_publishers(self, keys) -> None:
        """Declare the publishers of ``keys`` now rather than on their first message (keeps that message fast)."""
        for key in keys:
            self._publisher(key)

    def _publisher(self, key: str) -> zenoh.Publisher:
        publisher = self._publishers.get(key)
        if publisher is None:
            check_key(key, concrete=True)
            publisher = self._session.declare_publisher(
                key,
                encoding=self._encoding,
                congestion_control=self._congestion,
                reliability=self._reliability,
                express=False,
            )
            self._publishers[key] = publisher
        return publisher

    def wait_for_subscribers(self, key: str, timeout_s: float = 2.0) -> bool:
        """Wait up to ``timeout_s`` s until a subscriber matching the concrete ``key`` is known.

        Zenoh only routes a publication to subscribers whose declaration has reached this
        session; a publisher that starts right after connecting would otherwise lose its
        first messages. Returns True once one is known (local subscribers count).
        """
        self._check_open()
        publisher = self._publisher(key)
        deadline = time.monotonic() + timeout_s
        while True:
            status = publisher.matching_status
            if getattr(status, "matching", status):  # MatchingStatus, or bool in older stubs
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)

    # -- subscribing ----------------------------------------------------------------------

    def subscribe(self, key_expr: str, callback: Callback) -> Subscription:
        return self._declare_subscriber(key_expr, callback, raw=False)

    def subscribe_raw(self, key_expr: str, callback: RawCallback) -> Subscription:
        """Call ``callback(key, payload, receive_stamp_ns)`` from spin, without decoding.

        ``receive_stamp_ns`` is the wall-clock time (ns since the epoch) at which the Zenoh
        callback received the sample, not the time of dispatch. Used by the recorder.
        """
        return self._declare_subscriber(key_expr, callback, raw=True)

    def _declare_subscriber(self, key_expr: str, target: Callable, *, raw: bool) -> _Handle:
        self._check_open()
        check_key(key_expr)
        handle = _Handle(self, key_expr, target, raw=raw)
        inbox = self._inbox

        def on_sample(sample: zenoh.Sample) -> None:  # runs on a Zenoh thread: enqueue only
            if sample.kind == zenoh.SampleKind.PUT:
                inbox.put(_SampleEvent(handle, str(sample.key_expr), sample.payload.to_bytes(),
                                       time.time_ns()))

        handle.entity = self._session.declare_subscriber(key_expr, on_sample)
        self._handles.append(handle)
        return handle

    # -- queries --------------------------------------------------------------------------

    def declare_queryable(self, key: str, handler: QueryHandler) -> Subscription:
        """Answer queries on ``key`` with ``handler()``, called from :meth:`spin_once`/:meth:`get`.

        The reply is sent on ``key``; a None result (or a handler that raises) sends no reply.
        """
        self._check_open()
        check_key(key)
        handle = _Handle(self, key, handler)
        inbox = self._inbox

        def on_query(query: zenoh.Query) -> None:  # Zenoh thread: park it for the spinner
            inbox.put(_QueryEvent(handle, query))

        handle.entity = self._session.declare_queryable(key, on_query)
        self._handles.append(handle)
        return handle

    def get(self, key: str, timeout_s: float = 2.0) -> Message | None:
        """Query ``key`` and return the first successfully decoded reply, or None.

        Waits at most ``timeout_s`` seconds. While waiting, queries addressed to this bus's
        own queryables are answered; samples that arrive are kept for the next
        :meth:`spin_once`, in order. Replies that fail to decode are logged and counted in
        ``stats.dropped``.
        """
        self._check_open()
        check_key(key)
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        get_id = next(self._get_ids)
        inbox = self._inbox
        handler: Any = zenoh.handlers.Callback(
            lambda reply: inbox.put(_ReplyEvent(get_id, reply)),
            lambda: inbox.put(_ReplyEvent(get_id, None)),
        )
        self._session.get(key, handler, timeout=timeout_s)
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            try:
                event = inbox.get(timeout=remaining)
            except queue.Empty:
                return None
            if isinstance(event, _ReplyEvent):
                if event.get_id != get_id:
                    continue  # late reply to an earlier get() that already returned
                if event.reply is None:
                    return None
                msg = self._decode_reply(key, event.reply)
                if msg is not None:
                    return msg
            elif isinstance(event, _QueryEvent):
                self._answer(event)
            else:
                self._deferred.append(event)

    def _decode_reply(self, key: str, reply: zenoh.Reply) -> Message | None:
        sample = reply.ok
        if sample is None:
            err = reply.err
            detail = err.payload.to_string() if err is not None else "unknown error"
            logger.info("query %s: error reply: %s", key, detail)
            return None
        reply_key = str(sample.key_expr)
        try:
            return decode_on(reply_key, sample.payload.to_bytes())
        except DecodeError as exc:
            self.stats.record_dropped(reply_key)
            self._warnings.warn(reply_key, "dropping reply to query %s from %s: %s",
                                key, reply_key, exc)
            return None

    def _answer(self, event: _QueryEvent) -> int:
        handle, query = event.handle, event.query
        try:
            if not handle.active:
                return 0
            try:
                reply = handle.target()
                if reply is not None:
                    query.reply(handle.key_expr, encode(reply), encoding=self._encoding)
            except Exception:
                logger.exception("queryable handler %s raised on query %s",
                                 handle.key_expr, query.selector)
            return 1
        finally:
            query.drop()  # finalise now: the querier must not wait for its timeout

    # -- liveliness -----------------------------------------------------------------------

    def declare_token(self, key: str) -> Subscription:
        """Declare a liveliness token on ``key``; it vanishes on undeclare, close or crash."""
        self._check_open()
        check_key(key, concrete=True)
        handle = _Handle(self, key, None)
        handle.entity = self._session.liveliness().declare_token(key)
        self._handles.append(handle)
        return handle

    def alive(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """Keys of the liveliness tokens currently matching ``key_expr``, sorted."""
        self._check_open()
        check_key(key_expr)
        replies = self._session.liveliness().get(key_expr, timeout=timeout_s)
        return sorted({str(r.ok.key_expr) for r in replies if r.ok is not None})

    # -- spinning -------------------------------------------------------------------------

    @property
    def pending(self) -> int:
        """Approximate number of events waiting for :meth:`spin_once`."""
        return len(self._deferred) + self._inbox.qsize()

    def spin_once(self, timeout_s: float = 0.0) -> int:
        """Dispatch the events queued so far, waiting up to ``timeout_s`` s for a first one.

        Events are handled in arrival order; events produced while dispatching (e.g. a
        callback publishing to a key this bus subscribes to) wait for the next call. Returns
        the number of subscriber callbacks plus queryable handlers invoked.
        """
        self._check_open()
        done = 0
        deferred, self._deferred = self._deferred, []
        for i, event in enumerate(deferred):
            done += self._dispatch(event)
            if self._deferred:  # a callback called get(): older events stay in front
                self._deferred[:0] = deferred[i + 1:]
                return done
        budget = self._inbox.qsize()
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            if budget > 0:
                budget -= 1
                try:
                    event = self._inbox.get_nowait()
                except queue.Empty:
                    break
            elif done == 0 and (remaining := deadline - time.monotonic()) > 0:
                try:
                    event = self._inbox.get(timeout=remaining)
                except queue.Empty:
                    break
                budget = self._inbox.qsize()
            else:
                break
            done += self._dispatch(event)
            if self._deferred:  # a callback called get(): keep arrival order, resume next spin
                break
        return done

    def _dispatch(self, event: _Event) -> int:
        if isinstance(event, _SampleEvent):
            return self._deliver(event)
        if isinstance(event, _QueryEvent):
            return self._answer(event)
        return 0  # a reply to a get() that already returned

    def _deliver(self, event: _SampleEvent) -> int:
        handle = event.handle
        if not handle.active:
            return 0
        try:
            if handle.raw:
                handle.target(event.key, event.data, event.stamp_ns)
            else:
                try:
                    msg = decode_on(event.key, event.data)
                except DecodeError as exc:
                    self.stats.record_dropped(event.key)
                    # one warning per key and kind of fault per period: every distinct reason is logged
                    self._warnings.warn((event.key, exc.type_tag, exc.field), "dropping message on %s: %s",
                                        event.key, exc)
                    return 0
                handle.target(event.key, msg)
        except Exception:
            logger.exception("subscriber %s callback raised on message from %s",
                             handle.key_expr, event.key)
        self.stats.record_delivered(event.key)
        return 1

    # -- teardown -------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise BusClosedError("the zenoh bus is closed")

    def _forget(self, handle: _Handle) -> None:
        if handle in self._handles:
            self._handles.remove(handle)

    def close(self) -> None:
        """Undeclare subscribers, queryables, publishers and tokens; finalise parked queries."""
        if self._closed:
            return
        self._closed = True
        for handle in list(self._handles):
            handle.undeclare()
        for publisher in self._publishers.values():
            try:
                publisher.undeclare()
            except zenoh.ZError as exc:
                logger.debug("undeclare publisher: %s", exc)
        self._publishers.clear()
        events = self._deferred
        self._deferred = []
        while True:
            try:
                events.append(self._inbox.get_nowait())
            except queue.Empty:
                break
        for event in events:
            if isinstance(event, _QueryEvent):
                event.query.drop()
        if self._owns_session:
            self._session.close()
        logger.debug("zenoh bus closed: %d published, %d delivered, %d dropped",
                     self.stats.total("published"), self.stats.total("delivered"),
                     self.stats.total("dropped"))
