"""MCAP recorder: raw bus payloads into zstd-chunked MCAP files, split by size or duration.

Layout of a recording (rosbag2-like, readable by any MCAP tool):

- one Channel per (key, type tag), topic = the Zenoh key, ``message_encoding`` ``msgpack``,
  metadata ``{"type": <tag>}``; normally a key carries one type, so one channel per key;
- one Schema per type tag, named by the tag (``sw.ScoutScan/2``), with schema encoding
  ``jsonschema`` and the message's JSON Schema (:mod:`scoutworker.protocol.schema`), so generic
  tools show field names and ``mcap doctor`` has nothing to warn of; a tag of another build is
  named with an empty schema (the spec's self-describing case). Payloads that do not decode are
  still recorded, on a channel of type ``"unknown"`` without schema (schema id 0);
- ``log_time`` = receive time (ns since the epoch), ``publish_time`` = the message's
  ``stamp_ns`` (``log_time`` for undecodable payloads), ``sequence`` = per-channel counter
  from 1, continued across split files so gaps stay visible;
- a Metadata record ``recording`` with the recorded key expressions and the split index.

The current chunk is finished and flushed to the OS at least every ``flush_period_s`` (1 s),
so a recorder killed with SIGKILL loses at most the last second; ``recover`` rebuilds the
missing summary. With ``max_size_mb`` or ``max_duration_s`` the recording is split into
``<stem>_0.mcap``, ``<stem>_1.mcap``, ...; otherwise it is written to ``path`` itself.
"""

from __future__ import annotations

import logging
import os
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Sequence

import zenoh
import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap.well_known import SchemaEncoding
from mcap.writer import CompressionType, Writer

from scoutworker.protocol.bus import Bus, Subscription
from scoutworker.protocol.codec import MCAP_ENCODING, decode_tagged, encode
from scoutworker.protocol.errors import DecodeError
from scoutworker.protocol.keys import EVERY_KEY, check_key
from scoutworker.protocol.messages import Message
from scoutworker.protocol.schema import SCHEMA_ENCODING, known_tag, schema_data
from scoutworker.protocol.zenoh_bus import ZenohBus

__all__ = [
    "CorruptRecordingError",
    "RecorderError",
    "Recorder",
    "RecordingExistsError",
    "RecordingNotFoundError",
    "RecordingSummary",
    "READ_ERRORS",
    "RecordStream",
    "UNKNOWN_TYPE",
    "recording_files",
    "split_path",
]

logger = logging.getLogger(__name__)

#: Type recorded for payloads that do not decode into a protocol message.
UNKNOWN_TYPE = "unknown"
#: Name of the Metadata record written at the start of every file.
METADATA_NAME = "recording"
#: Writer library string stored in the MCAP header.
LIBRARY = "scoutworker-recorder"
#: What the mcap readers raise on a file whose writer was killed (truncated chunk, no footer,
#: chunk that fails its CRC or does not decompress).
READ_ERRORS = (McapError, struct.error, EOFError, ValueError, zstandard.ZstdError)
_BYTES_PER_MB = 1_000_000


class RecordStream:
    """Every complete record of an MCAP stream, in file order, stopping at the first truncated one.

    For files whose writer was killed (no summary): ``truncated`` and ``reason`` say whether and why the
    iteration stopped early. Chunks are validated by CRC, so a torn last chunk is dropped whole.
    """

    def __init__(self, stream):
        self._records = StreamReader(stream, validate_crcs=True).records
        self.truncated = False
        self.reason = ""

    def __iter__(self):
        while True:
            try:
                record = next(self._records)
            except StopIteration:
                return
            except READ_ERRORS as exc:
                self.truncated, self.reason = True, str(exc) or type(exc).__name__
                return
            yield record
# Message record framing inside a chunk: opcode + length + channel id + sequence + 2 times.
_MESSAGE_OVERHEAD_BYTES = 1 + 8 + 2 + 4 + 8 + 8


class RecorderError(Exception):
    """Root of the errors raised by the recorder tools."""


class RecordingExistsError(RecorderError, FileExistsError):
    """The output file exists and overwriting was not asked for."""

    def __init__(self, path: Path) -> None:
        self.path = path
        super().__init__(f"{path} exists (pass overwrite=True / --overwrite to replace it)")


class RecordingNotFoundError(RecorderError, FileNotFoundError):
    """Neither the file nor a split set ``<stem>_0.mcap``... exists."""

    def __init__(self, path: Path) -> None:
        self.path = path
        super().__init__(f"no recording at {path} (nor {split_path(path, 0)})")


class CorruptRecordingError(RecorderError):
    """A file is not a readable MCAP recording."""

    def __init__(self, path: Path, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}")


def split_path(path: str | Path, index: int) -> Path:
    """Path of split file ``index`` of recording ``path`` (``run.mcap`` -> ``run_3.mcap``)."""
    path = Path(path)
    suffix = path.suffix or ".mcap"
    return path.with_name(f"{path.stem}_{index}{suffix}")


def recording_files(path: str | Path) -> list[Path]:
    """Files of recording ``path``: ``[path]`` if it exists, else its split set in order.

    Raises
    ------
    RecordingNotFoundError
        If neither exists.
    """
    path = Path(path)
    if path.is_file():
        return [path]
    files = []
    while (candidate := split_path(path, len(files))).is_file():
        files.append(candidate)
    if not files:
        raise RecordingNotFoundError(path)
    return files


@dataclass
class RecordingSummary:
    """What a :class:`Recorder` wrote: files, message and payload byte counts per key."""

    files: list[Path] = field(default_factory=list)
    messages: int = 0
    payload_bytes: int = 0
    undecodable: int = 0
    per_key: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None

    @property
    def duration_s(self) -> float:
        """Receive-time span from first to last message, seconds (0 when fewer than two)."""
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9


class _McapFile:
    """One open MCAP file with its schema and channel registrations."""

    def __init__(self, path: Path, index: int, keys: Sequence[str], chunk_size: int) -> None:
        self.path = path
        self.stream: IO[bytes] = open(path, "wb")
        self.writer = Writer(self.stream, chunk_size=chunk_size,
                             compression=CompressionType.ZSTD)
        self.writer.start(profile="", library=LIBRARY)
        self.writer.add_metadata(METADATA_NAME, {"keys": " ".join(keys), "split_index": str(index)})
        self.schemas: dict[str, int] = {}
        self.channels: dict[tuple[str, str], int] = {}
        self.messages = 0
        self.first_log_ns: int | None = None
        self.unflushed_bytes = 0

    def channel_id(self, key: str, tag: str) -> int:
        channel_id = self.channels.get((key, tag))
        if channel_id is None:
            schema_id = 0
            if tag != UNKNOWN_TYPE:
                schema_id = self.schemas.get(tag, 0)
                if schema_id == 0:
                    if known_tag(tag):              # field names and types for generic tools
                        schema_id = self.writer.register_schema(
                            name=tag, encoding=SCHEMA_ENCODING, data=schema_data(tag))
                    else:                           # a type of another build: named, not described
                        schema_id = self.writer.register_schema(
                            name=tag, encoding=SchemaEncoding.SelfDescribing, data=b"")
                    self.schemas[tag] = schema_id
            channel_id = self.writer.register_channel(
                topic=key, message_encoding=MCAP_ENCODING, schema_id=schema_id,
                metadata={"type": tag})
            self.channels[(key, tag)] = channel_id
        return channel_id

    def estimated_size(self) -> int:
        """Bytes on disk plus the (uncompressed) bytes of the chunk in progress."""
        return self.stream.tell() + self.unflushed_bytes

    def flush(self) -> None:
        self.writer.flush()
        self.unflushed_bytes = 0

    def close(self) -> None:
        self.writer.finish()
        self.stream.close()


class Recorder:
    """Record raw payloads of key expressions from a bus (or Zenoh session) into MCAP.

    Parameters
    ----------
    source
        A :class:`~scoutworker.protocol.zenoh_bus.ZenohBus` (or any bus with ``subscribe_raw``), a
        ``zenoh.Session`` (wrapped in a ZenohBus the recorder owns), or any other
        :class:`~scoutworker.protocol.bus.Bus`: then decoded messages are re-encoded (the codec is
        deterministic, so the bytes are the same), receive time is dispatch time and
        undecodable payloads cannot be recorded.
    path
        Output file; with splitting, the stem of ``<stem>_<i>.mcap``.
    keys
        Key expressions to record; one included in another is dropped (no duplicates).
    max_size_mb, max_duration_s
        Start a new split file before a message would push the file past this size
        (megabytes, 10^6 bytes, estimated before compression of the current chunk) or when
        the file spans this many seconds of receive time.
    flush_period_s
        Finish the current chunk and flush it to the OS at least this often, seconds.
    overwrite
        Replace existing output files instead of raising :class:`RecordingExistsError`.
    resume
        Go on with a recording whose recorder was killed (the launcher respawns it so): the complete messages of
        its last file are written into it again, in order and with their times, and recording continues after
        them; earlier split files are kept as they are. Nothing there: a new recording.

    The recorder writes from the bus's spin: call :meth:`spin_once` (it spins the bus and
    flushes on time) or, when the bus is spun elsewhere, call :meth:`poll` regularly.
    """

    def __init__(
        self,
        source: Bus | zenoh.Session,
        path: str | Path,
        *,
        keys: Sequence[str] = (EVERY_KEY,),
        max_size_mb: float | None = None,
        max_duration_s: float | None = None,
        flush_period_s: float = 1.0,
        chunk_size_bytes: int = 1024 * 1024,
        overwrite: bool = False,
        resume: bool = False,
    ) -> None:
        if isinstance(keys, str):
            keys = (keys,)
        if not keys:
            raise ValueError("keys must name at least one key expression")
        for name, value in (("max_size_mb", max_size_mb), ("max_duration_s", max_duration_s)):
            if value is not None and not value > 0:
                raise ValueError(f"{name} must be > 0, got {value}")
        if not flush_period_s > 0:
            raise ValueError(f"flush_period_s must be > 0, got {flush_period_s}")
        self._owns_bus = isinstance(source, zenoh.Session)
        self._bus: Bus = ZenohBus(source) if isinstance(source, zenoh.Session) else source
        self.path = Path(path)
        self.keys = _minimal_keys([check_key(k) for k in keys])
        self._split = max_size_mb is not None or max_duration_s is not None
        self._max_size_bytes = None if max_size_mb is None else int(max_size_mb * _BYTES_PER_MB)
        self._max_duration_ns = None if max_duration_s is None else int(max_duration_s * 1e9)
        self._flush_period_s = flush_period_s
        self._chunk_size = chunk_size_bytes
        self._overwrite = overwrite
        self._sequences: dict[tuple[str, str], int] = {}
        self._last_flush = time.monotonic()
        self.summary = RecordingSummary()
        self._file: _McapFile | None = None
        self._closed = False
        if resume:
            self._resume()
        else:
            self._open_file()
        self._subscriptions: list[Subscription] = [self._subscribe(k) for k in self.keys]
        logger.info("recording %s to %s", " ".join(self.keys), self._file.path)

    @property
    def bus(self) -> Bus:
        """The bus the recorder subscribes on."""
        return self._bus

    @property
    def current_file(self) -> Path | None:
        """File being written, or None once closed."""
        return None if self._file is None else self._file.path

    def _subscribe(self, key_expr: str) -> Subscription:
        subscribe_raw = getattr(self._bus, "subscribe_raw", None)
        if subscribe_raw is not None:
            return subscribe_raw(key_expr, self.write)

        def on_message(key: str, msg: Message) -> None:
            self.write(key, encode(msg), time.time_ns())

        return self._bus.subscribe(key_expr, on_message)

    def _open_file(self) -> None:
        index = len(self.summary.files)
        path = split_path(self.path, index) if self._split else self.path
        if path.exists() and not self._overwrite:
            raise RecordingExistsError(path)
        self._file = _McapFile(path, index, self.keys, self._chunk_size)
        self.summary.files.append(path)

    def _resume(self) -> None:
        """Open the last file of the recording again, with the complete messages a killed writer left in it."""
        last = self.path
        if self._split:
            index = 0
            while split_path(self.path, index + 1).exists():
                index += 1
            self.summary.files += [split_path(self.path, i) for i in range(index)]
            last = split_path(self.path, index)
        aside = last.with_name(last.name + ".interrupted")
        if last.exists() and not aside.exists():
            # (already aside: a resume was itself cut short; ``last`` is partial)
            os.replace(last, aside)
        for earlier in self.summary.files:              # sequences go on from the split files kept
            with open(earlier, "rb") as stream:
                channels: dict[int, tuple[str, str]] = {}
                for record in RecordStream(stream):
                    if isinstance(record, Channel):
                        channels[record.id] = (record.topic, record.metadata.get("type", UNKNOWN_TYPE))
                    elif isinstance(record, McapMessage) and record.channel_id in channels:
                        ch = channels[record.channel_id]
                        self._sequences[ch] = max(self._sequences.get(ch, 0), record.sequence)
        self._overwrite = True
        self._open_file()
        if not aside.exists():
            return
        topics: dict[int, str] = {}
        kept = 0
        with open(aside, "rb") as stream:
            records = RecordStream(stream)
            for record in records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, McapMessage) and record.channel_id in topics:
                    self.write(topics[record.channel_id], record.data, record.log_time, sequence=record.sequence)
                    kept += 1
        self._file.writer.add_metadata(METADATA_NAME, {"keys": " ".join(self.keys), "resumed_ns": str(time.time_ns())})
        self._file.flush()
        aside.unlink()
        logger.warning("resumed the recording %s: %d messages kept%s", last, kept,
                       f" (the killed writer's last chunk was torn: {records.reason})" if records.truncated else "")

    def _roll(self) -> None:
        assert self._file is not None
        self._file.close()
        logger.info("split: closed %s (%d messages)", self._file.path, self._file.messages)
        self._open_file()
        logger.info("split: recording to %s", self._file.path)

    def write(self, key: str, data: bytes, log_time_ns: int, sequence: int | None = None) -> None:
        """Record one payload received on ``key`` at ``log_time_ns`` (ns since the epoch); ``sequence``: the one
        it had in a recording being resumed (default: the channel's next)."""
        if self._closed or self._file is None:
            return
        try:
            msg, tag = decode_tagged(data)             # a version 1 payload keeps its tag (a recording played back)
            publish_time_ns = msg.stamp_ns
        except DecodeError:
            tag, publish_time_ns = UNKNOWN_TYPE, log_time_ns
            self.summary.undecodable += 1
        file = self._file
        if file.messages and self._must_split(file, len(data), log_time_ns):
            self._roll()
            file = self._file
        if sequence is None:
            sequence = self._sequences.get((key, tag), 0) + 1
        self._sequences[(key, tag)] = max(sequence, self._sequences.get((key, tag), 0))
        file.writer.add_message(channel_id=file.channel_id(key, tag), log_time=log_time_ns,
                                data=data, publish_time=publish_time_ns, sequence=sequence)
        file.messages += 1
        file.unflushed_bytes += len(data) + _MESSAGE_OVERHEAD_BYTES
        if file.first_log_ns is None:
            file.first_log_ns = log_time_ns
        s = self.summary
        s.messages += 1
        s.payload_bytes += len(data)
        s.per_key[key] = s.per_key.get(key, 0) + 1
        s.start_ns = log_time_ns if s.start_ns is None else min(s.start_ns, log_time_ns)
        s.end_ns = log_time_ns if s.end_ns is None else max(s.end_ns, log_time_ns)
        self.poll()

    def _must_split(self, file: _McapFile, nbytes: int, log_time_ns: int) -> bool:
        if self._max_size_bytes is not None:
            if file.estimated_size() + nbytes + _MESSAGE_OVERHEAD_BYTES > self._max_size_bytes:
                return True
        if self._max_duration_ns is not None and file.first_log_ns is not None:
            if log_time_ns - file.first_log_ns >= self._max_duration_ns:
                return True
        return False

    def poll(self, now_s: float | None = None) -> bool:
        """Flush the chunk in progress if ``flush_period_s`` has passed; True if flushed.

        ``now_s`` is a :func:`time.monotonic` reading (default: now).
        """
        if self._file is None:
            return False
        now_s = time.monotonic() if now_s is None else now_s
        if now_s - self._last_flush < self._flush_period_s:
            return False
        self._last_flush = now_s
        if self._file.unflushed_bytes == 0:
            return False
        self._file.flush()
        return True

    def flush(self) -> None:
        """Finish the chunk in progress and flush it to the OS now."""
        if self._file is not None:
            self._file.flush()
            self._last_flush = time.monotonic()

    def spin_once(self, timeout_s: float = 0.0) -> int:
        """Spin the bus once (writing what arrived) and flush on time; returns deliveries."""
        delivered = self._bus.spin_once(timeout_s)
        self.poll()
        return delivered

    def close(self) -> RecordingSummary:
        """Write what is queued (own bus only), finish the file and return the summary."""
        if self._closed:
            return self.summary
        if self._owns_bus:
            self._bus.spin_once(0.0)
        self._closed = True
        for subscription in self._subscriptions:
            subscription.undeclare()
        if self._owns_bus:
            self._bus.close()
        if self._file is not None:
            self._file.close()
            self._file = None
        logger.info("recorded %d messages (%d bytes of payload, %d undecodable) in %.3f s to %s",
                    self.summary.messages, self.summary.payload_bytes, self.summary.undecodable,
                    self.summary.duration_s, ", ".join(str(p) for p in self.summary.files))
        return self.summary

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()


def _minimal_keys(keys: Sequence[str]) -> tuple[str, ...]:
    """Drop expressions included in another one (and duplicates), keeping the order."""
    kept: list[zenoh.KeyExpr] = []
    for key in dict.fromkeys(keys):
        expr = zenoh.KeyExpr(key)
        if any(other.includes(expr) for other in kept):
            continue
        kept = [other for other in kept if not expr.includes(other)]
        kept.append(expr)
    return tuple(str(expr) for expr in kept)
