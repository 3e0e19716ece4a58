"""The Bus interface nodes talk through, and the deterministic in-process bus.

A node only sees :class:`Bus`: publish a message on a key, subscribe to a key expression,
declare a queryable, query one, and spin to get callbacks delivered on the caller's thread. The
same node runs on :class:`InProcessBus` (one process, FIFO, reproducible) and on the Zenoh bus
(``scoutworker.protocol.zenoh_bus``, one process per service).
"""

from __future__ import annotations

import collections
import logging
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Callable, Protocol, Union

from scoutworker.protocol.codec import decode_tagged, encode
from scoutworker.protocol.errors import BusClosedError, DecodeError, ProtocolError
from scoutworker.protocol.keys import check_key, key_matches, message_type_for, split_key
from scoutworker.protocol.messages import Message

__all__ = ["Subscription", "Bus", "BusStats", "InProcessBus", "Callback", "QueryHandler"]

logger = logging.getLogger(__name__)

#: Subscriber callback: ``callback(key, message)``.
Callback = Callable[[str, Message], None]
#: Queryable handler: returns the reply message, or None for "no reply".
QueryHandler = Callable[[], Union[Message, None]]


#: Keys an older protocol version was heard on (one warning each per process).
_OLDER_VERSION_SEEN: set[str] = set()


def decode_on(key: str, payload: bytes) -> Message:
    """Decode a payload that arrived on ``key``: of the type that key carries, and of the key's mission.

    A message whose ``mission`` field names another mission than its key (a client of another mission, or one
    forging a key) is refused like any malformed payload: :class:`DecodeError`, dropped and counted by the bus.
    A payload of an older protocol version decodes, and the first one on each key is logged once: robot and base
    run different versions (a newer one is refused as unsupported, and named so).
    """
    msg, tag = decode_tagged(payload, message_type_for(key))
    if tag != msg.TYPE and key not in _OLDER_VERSION_SEEN:
        _OLDER_VERSION_SEEN.add(key)
        logger.warning("%s on %s is of an older protocol version than this build's %s: a process of an older "
                       "scoutworker is publishing (or an older recording is played back); upgrade it", tag, key,
                       msg.TYPE)
    try:
        mission = split_key(key)[0]
    except ProtocolError:
        return msg
    if msg.mission != mission:
        raise DecodeError(msg.TYPE, "mission", f"is {msg.mission[:64]!r}, but the key belongs to mission "
                                               f"{mission!r}")
    return msg


class Subscription(Protocol):
    """Handle of a subscriber or queryable; ``undeclare`` stops it (idempotent)."""

    def undeclare(self) -> None: ...


@dataclass
class BusStats:
    """Per-key traffic counters of a bus.

    Attributes
    ----------
    published
        Messages published (including raw payloads) per key.
    delivered
        Callback invocations per key (one message to three subscribers counts three).
    bytes
        Encoded payload bytes published per key (not counted when nothing is encoded).
    dropped
        Payloads that failed to decode on delivery, per key.
    stale
        Messages of another run of the mission, dropped by the node they were delivered to, per key.
    """

    published: dict[str, int] = field(default_factory=dict)
    delivered: dict[str, int] = field(default_factory=dict)
    bytes: dict[str, int] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)
    stale: dict[str, int] = field(default_factory=dict)

    def record_published(self, key: str, nbytes: int | None) -> None:
        """Count one publication on ``key`` of ``nbytes`` encoded bytes (None: not encoded)."""
        self.published[key] = self.published.get(key, 0) + 1
        if nbytes is not None:
            self.bytes[key] = self.bytes.get(key, 0) + nbytes

    def record_delivered(self, key: str, count: int = 1) -> None:
        """Count ``count`` callback invocations for a message on ``key``."""
        if count:
            self.delivered[key] = self.delivered.get(key, 0) + count

    def record_dropped(self, key: str) -> None:
        """Count one payload on ``key`` that could not be decoded."""
        self.dropped[key] = self.dropped.get(key, 0) + 1

    def record_stale(self, key: str) -> None:
        """Count one message on ``key`` of another run, dropped by its node."""
        self.stale[key] = self.stale.get(key, 0) + 1

    def total(self, counter: str) -> int:
        """Sum of one counter (``"published" "delivered" "bytes" "dropped" "stale"``) over all keys."""
        return sum(getattr(self, counter).values())


class Bus(ABC):
    """Publish/subscribe/query transport for protocol messages.

    Callbacks and query handlers run on the thread that calls :meth:`spin_once` (or
    :meth:`get`), never concurrently. A callback that raises is logged and does not stop the
    others; a payload that fails to decode is logged, counted in ``stats.dropped`` and dropped.
    After :meth:`close`, every other method raises :class:`~scoutworker.protocol.errors.BusClosedError`.
    """

    stats: BusStats

    @abstractmethod
    def publish(self, key: str, msg: Message) -> None:
        """Publish ``msg`` on the concrete key ``key``."""

    def publish_raw(self, key: str, data: bytes) -> None:
        """Publish an already-encoded payload (tools, replay, fault-injection tests)."""
        raise NotImplementedError(f"{type(self).__name__} does not support publish_raw")

    @abstractmethod
    def subscribe(self, key_expr: str, callback: Callback) -> Subscription:
        """Call ``callback(key, msg)`` for every message on a key intersecting ``key_expr``."""

    @abstractmethod
    def declare_queryable(self, key: str, handler: QueryHandler) -> Subscription:
        """Answer queries on ``key`` with ``handler()``; a None result sends no reply."""

    @abstractmethod
    def get(self, key: str, timeout_s: float = 2.0) -> Message | None:
        """Query ``key`` and return the first reply, or None if none came within ``timeout_s``."""

    @abstractmethod
    def spin_once(self, timeout_s: float = 0.0) -> int:
        """Deliver pending messages, waiting up to ``timeout_s`` for some; return deliveries."""

    @abstractmethod
    def close(self) -> None:
        """Undeclare everything and release the transport; idempotent."""

    def run_event(self, name: str, handler: Callable[[], None]) -> None:
        """Run a node's timer decision ``handler`` (its method ``name``); a journaling bus records it
        (scoutworker.protocol.journal), so that a node rebuilt from its inputs takes it at the same point."""
        handler()

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class _LocalHandle:
    """Subscriber or queryable of an :class:`InProcessBus`."""

    __slots__ = ("key_expr", "target", "active", "_registry")

    def __init__(self, key_expr: str, target: Callable, registry: list[_LocalHandle]) -> None:
        self.key_expr = key_expr
        self.target = target
        self.active = True
        self._registry = registry
        registry.append(self)

    def undeclare(self) -> None:
        if self.active:
            self.active = False
            self._registry.remove(self)

    def __repr__(self) -> str:
        state = "active" if self.active else "undeclared"
        return f"<{type(self).__name__} {self.key_expr!r} {state}>"


class InProcessBus(Bus):
    """Deterministic single-process bus: a FIFO of ``(key, payload)`` delivered by spinning.

    ``publish`` appends to the queue; :meth:`spin` / :meth:`spin_once` pop in order and call
    every matching subscriber in subscription order. Messages published from a callback go to
    the back of the queue. With ``roundtrip=True`` (default) every message and query reply goes
    through :func:`~scoutworker.protocol.codec.encode` / :func:`~scoutworker.protocol.codec.decode`, so an in-process
    run exercises the codec exactly as Zenoh does; ``roundtrip=False`` passes the (immutable)
    message objects through and does not count bytes.

    Not thread-safe: publish, subscribe and spin from one thread.
    """

    def __init__(self, *, roundtrip: bool = True) -> None:
        self.roundtrip = roundtrip
        self.stats = BusStats()
        self._queue: collections.deque[tuple[str, bytes | Message]] = collections.deque()
        self._subscribers: list[_LocalHandle] = []
        self._queryables: list[_LocalHandle] = []
        self._spinning = False
        self._closed = False

    @property
    def pending(self) -> int:
        """Number of messages queued and not yet delivered."""
        return len(self._queue)

    def _check_open(self) -> None:
        if self._closed:
            raise BusClosedError("the in-process bus is closed")

    def publish(self, key: str, msg: Message) -> None:
        self._check_open()
        check_key(key, concrete=True)
        if not isinstance(msg, Message):
            raise TypeError(f"can only publish protocol messages, got {type(msg).__name__}")
        if self.roundtrip:
            data = encode(msg)
            self.stats.record_published(key, len(data))
            self._queue.append((key, data))
        else:
            self.stats.record_published(key, None)
            self._queue.append((key, msg))

    def publish_raw(self, key: str, data: bytes) -> None:
        self._check_open()
        check_key(key, concrete=True)
        data = bytes(data)
        self.stats.record_published(key, len(data))
        self._queue.append((key, data))

    def subscribe(self, key_expr: str, callback: Callback) -> Subscription:
        self._check_open()
        check_key(key_expr)
        return _LocalHandle(key_expr, callback, self._subscribers)

    def declare_queryable(self, key: str, handler: QueryHandler) -> Subscription:
        self._check_open()
        check_key(key)
        return _LocalHandle(key, handler, self._queryables)

    def get(self, key: str, timeout_s: float = 2.0) -> Message | None:
        """Call matching query handlers synchronously, in declaration order; first reply wins.

        ``timeout_s`` is unused: handlers answer synchronously. A handler that raises, or whose
        reply does not survive the codec round trip, is logged and the next one is asked.
        """
        self._check_open()
        check_key(key)
        for queryable in [q for q in self._queryables if key_matches(q.key_expr, key)]:
            try:
                reply = queryable.target()
                if reply is not None and not isinstance(reply, Message):
                    raise TypeError(f"reply is a {type(reply).__name__}, not a protocol message")
                if reply is not None and self.roundtrip:
                    reply = decode_on(key, encode(reply))
            except DecodeError as exc:
                logger.warning("dropping reply of queryable %s to %s: %s",
                               queryable.key_expr, key, exc)
                continue
            except Exception:
                logger.exception("queryable handler %s raised on query %s",
                                 queryable.key_expr, key)
                continue
            if reply is not None:
                return reply
        return None

    def spin_once(self, timeout_s: float = 0.0) -> int:
        """Deliver the messages queued when called (not those their callbacks publish).

        Returns the number of callback invocations. ``timeout_s`` is unused: with nothing
        queued nothing can arrive, so this returns 0 at once.
        """
        return self._drain(len(self._queue))

    def spin(self, max_messages: int | None = None) -> int:
        """Deliver queued messages FIFO until the queue is empty or ``max_messages`` were taken.

        Messages published by callbacks are delivered too. Returns the number of callback
        invocations.
        """
        if max_messages is not None and max_messages < 0:
            raise ValueError(f"max_messages must be >= 0, got {max_messages}")
        return self._drain(max_messages)

    def _drain(self, limit: int | None) -> int:
        self._check_open()
        if self._spinning:
            raise RuntimeError("InProcessBus spun from inside one of its callbacks; publish "
                               "instead and let the outer spin deliver")
        self._spinning = True
        delivered = taken = 0
        try:
            while self._queue and (limit is None or taken < limit):
                key, payload = self._queue.popleft()
                taken += 1
                delivered += self._deliver(key, payload)
        finally:
            self._spinning = False
        return delivered

    def _deliver(self, key: str, payload: bytes | Message) -> int:
        targets = [s for s in self._subscribers if key_matches(s.key_expr, key)]
        if not targets:
            return 0
        if isinstance(payload, Message):
            msg = payload
        else:
            try:
                msg = decode_on(key, payload)
            except DecodeError as exc:
                logger.warning("dropping message on %s: %s", key, exc)
                self.stats.record_dropped(key)
                return 0
        count = 0
        for sub in targets:
            if not sub.active:  # undeclared by an earlier callback for this same message
                continue
            try:
                sub.target(key, msg)
            except Exception:
                logger.exception("subscriber %s callback raised on message from %s",
                                 sub.key_expr, key)
            count += 1
        self.stats.record_delivered(key, count)
        return count

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._queue.clear()
        for handle in [*self._subscribers, *self._queryables]:
            handle.undeclare()
        logger.debug("in-process bus closed: %d messages published",
                     self.stats.total("published"))
