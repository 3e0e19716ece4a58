"""A service's input journal, so that a process killed mid-mission comes back in the state it died in.

Every node is a deterministic message handler: its state is a function of the messages it was handed, in
order (subscription deliveries, query answers, the MissionSpec the shell caught up with). :class:`JournalBus`
wraps the bus a node is given and appends each of them to a file *before* the node sees it, so the journal is
never behind anything the node published. A restarted process builds a new node on a new JournalBus over the
same file and :meth:`JournalBus.replay` hands it the journaled messages again with publishing held back: the
node arrives in the state of the one that died (event sourcing, as a database replays its write-ahead log).
The last message it held back on each key is then published, in case the one that died never got it out.

The file is a stream of msgpack records ``[kind, index, key, payload]``; ``payload`` is the message encoded by
:mod:`scoutworker.protocol.codec` (empty for a query that got no answer). A record torn by a kill is cut off on open.
The journal survives the death of the process (each record reaches the OS before the node acts on it), not a power
loss (no fsync).
"""

from __future__ import annotations

import collections
import logging
import os
from pathlib import Path
from typing import Any, Callable, cast

import msgpack

from .bus import Bus, Callback, QueryHandler, Subscription
from .codec import decode, encode
from .limits import MAX_PAYLOAD_BYTES
from .messages import Message

__all__ = ["Journal", "JournalBus", "JournalError"]

log = logging.getLogger(__name__)

_SUB, _CALL, _GET, _EVENT = "sub", "call", "get", "event"


class JournalError(RuntimeError):
    """A journal that cannot be read or written; the message is one line."""


class Journal:
    """An append-only file of the messages handed to one node; see the module text.

    Opening reads the records already there (:attr:`entries`, decoded) and cuts off a torn last one.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.entries, good = self._read()
            with open(self.path, "ab") as f:
                f.truncate(good)
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        except OSError as exc:
            raise JournalError(f"cannot open the journal {self.path}: {exc.strerror or exc}") from exc
        self._packer = msgpack.Packer(use_bin_type=True)

    def _read(self) -> tuple[list[tuple[str, int, str, Message | None]], int]:
        """The records that read whole, and the offset after the last of them: a torn or damaged record ends
        the journal there (the file is cut back to it on open)."""
        if not self.path.exists():
            return [], 0
        unpacker = msgpack.Unpacker(raw=False, max_buffer_size=2 * MAX_PAYLOAD_BYTES,
                                    max_bin_len=MAX_PAYLOAD_BYTES)
        entries, good = [], 0
        with open(self.path, "rb") as f:
            try:
                while chunk := f.read(1 << 20):
                    unpacker.feed(chunk)
                    for record in unpacker:
                        kind, index, key, payload = record
                        entries.append((kind, int(index), key, decode(payload) if payload else None))
                        good = unpacker.tell()
            except Exception as exc:                    # noqa: BLE001 - any damage: stop at the last good record
                log.warning("journal %s: record %d does not read (%s); dropping it and what follows", self.path,
                            len(entries), exc)
        return entries, good

    def append(self, kind: str, index: int, key: str, msg: Message | None) -> None:
        """Write one record whole, or none: a write that fails (disk full) is cut back off before it raises."""
        data = memoryview(self._packer.pack([kind, index, key, encode(msg) if msg is not None else b""]))
        start = os.lseek(self._fd, 0, os.SEEK_END)
        try:
            while data:
                data = data[os.write(self._fd, data):]
        except OSError:
            os.ftruncate(self._fd, start)
            raise

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class JournalBus(Bus):
    """A bus that journals what it hands its node; everything else goes to the bus it wraps.

    The node must be built on this bus (its subscriptions are numbered in the order it makes them, which a
    node does the same way every time) and the shell hands it a MissionSpec through :meth:`call`.
    """

    def __init__(self, inner: Bus, journal: Journal):
        self.inner, self.journal = inner, journal
        self.stats = inner.stats                       # the one counter set of the bus underneath
        self._callbacks: list[Callback] = []
        self._replaying: collections.deque | None = None
        self._held: dict[str, Message] = {}

    def __getattr__(self, name: str) -> Any:       # declare_publishers, declare_token, alive, pending ...
        return getattr(self.inner, name)

    # -- what the node is handed ---------------------------------------------------------------------------
    def subscribe(self, key_expr: str, callback: Callback) -> Subscription:
        index = len(self._callbacks)
        self._callbacks.append(callback)

        def journaled(key: str, msg: Message) -> None:
            self.journal.append(_SUB, index, key, msg)
            self._callbacks[index](key, msg)

        return self.inner.subscribe(key_expr, journaled)

    def call(self, handler: Callable[[str, Message], None], key: str, msg: Message) -> None:
        """Hand ``msg`` to the node's MissionSpec handler (the shell's catch-up), journaled."""
        self.journal.append(_CALL, 0, key, msg)
        handler(key, msg)

    def run_event(self, name: str, handler: Callable[[], None]) -> None:
        """Run a node's timer decision (say the bridge starting without the missing services), journaled so that
        a replay takes it at the same point: the node's method ``name`` is called again then."""
        self.journal.append(_EVENT, 0, name, None)
        handler()

    def get(self, key: str, timeout_s: float = 2.0) -> Message | None:
        if self._replaying is not None and self._replaying:
            if self._replaying[0][0] != _GET or self._replaying[0][2] != key:
                raise JournalError(f"journal {self.journal.path}: the node asked {key} where the journal does "
                                   "not; it was written by another version of the node")
            return self._replaying.popleft()[3]
        # live, or the journal ends here: the process died waiting for this answer, so it is asked again now
        msg = self.inner.get(key, timeout_s)
        self.journal.append(_GET, 0, key, msg)
        return msg

    def declare_queryable(self, key: str, handler: QueryHandler) -> Subscription:
        return self.inner.declare_queryable(key, handler)

    # -- what the node publishes ---------------------------------------------------------------------------
    def publish(self, key: str, msg: Message) -> None:
        if self._replaying is not None:
            self._held.pop(key, None)
            self._held[key] = msg                          # the latest on each key, in publication order
            return
        self.inner.publish(key, msg)

    def publish_raw(self, key: str, data: bytes) -> None:
        self.inner.publish_raw(key, data)

    def spin_once(self, timeout_s: float = 0.0) -> int:
        return self.inner.spin_once(timeout_s)

    def close(self) -> None:
        self.journal.close()
        self.inner.close()

    # -- restart -------------------------------------------------------------------------------------------
    def replay(self, node: object) -> int:
        """Hand the journaled messages to ``node`` again, publishing nothing; then publish the last message the
        node made on each key. Returns the number of messages handed over. The journal keeps growing from
        where it ends, so a process that dies again comes back the same way."""
        entries = collections.deque(self.journal.entries)
        self.journal.entries = []                         # handed over: not kept for the life of the process
        self._replaying, self._held = entries, {}
        handed = 0
        try:
            while entries:
                kind, index, key, msg = entries.popleft()
                if kind == _GET:
                    continue                              # the shell's own query for the mission, answered by _CALL
                if kind == _EVENT:
                    getattr(node, key)()
                    continue
                if not 0 <= index < len(self._callbacks) or msg is None or kind not in (_SUB, _CALL):
                    raise JournalError(f"journal {self.journal.path}: record {kind} {index} on {key} does not "
                                       "match the node's subscriptions")
                handed += 1
                target = cast(Any, node)._on_mission if kind == _CALL else self._callbacks[index]
                try:
                    target(key, msg)
                except JournalError:
                    raise
                except Exception:                          # noqa: BLE001 - as the bus did the first time
                    log.exception("callback raised on journaled message from %s", key)
        finally:
            self._replaying, held = None, self._held
            self._held = {}
        for key, msg in held.items():
            self.inner.publish(key, msg)
        return handed
