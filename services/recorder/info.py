"""Describe an MCAP recording (``ros2 bag info``-like) from the file alone."""

from __future__ import annotations

import datetime
import logging
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Schema
from mcap.records import Message as McapMessage

from scoutworker.services.recorder.record import (
    READ_ERRORS,
    UNKNOWN_TYPE,
    CorruptRecordingError,
    RecordingNotFoundError,
    RecordStream,
)

__all__ = ["format_info", "info"]

logger = logging.getLogger(__name__)


def info(path: str | Path) -> dict[str, Any]:
    """Summarise one MCAP file.

    Returns a dict with ``path``, ``size_bytes``, ``complete`` (False when the summary is
    missing, i.e. the writer was killed: the figures then come from a sequential scan of the
    readable part), ``library``, ``start_ns`` / ``end_ns`` (first/last log time, ns since the
    epoch, None if empty), ``duration_s``, ``message_count`` and ``channels``: one dict per
    channel, sorted by key then type, with ``id``, ``key``, ``type`` (channel metadata
    ``type``, else the schema name, else ``"unknown"``), ``encoding``, ``count`` and
    ``frequency_hz`` (count / recording duration; 0.0 for a zero-length recording).

    Raises
    ------
    RecordingNotFoundError
        If ``path`` is not a file.
    CorruptRecordingError
        If it is not an MCAP file.
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingNotFoundError(path)
    with open(path, "rb") as stream:
        try:
            reader = make_reader(stream)
            library = reader.get_header().library
        except McapError as exc:
            raise CorruptRecordingError(path, str(exc)) from exc
        try:
            summary = reader.get_summary()
        except READ_ERRORS:
            summary = None
            complete = False
        else:
            complete = True
        if summary is not None and summary.statistics is not None:
            stats = summary.statistics
            channels, schemas = summary.channels, summary.schemas
            counts = dict(stats.channel_message_counts)
            total = stats.message_count
            start_ns = stats.message_start_time if total else None
            end_ns = stats.message_end_time if total else None
        else:
            stream.seek(0)
            channels, schemas, counts, total, start_ns, end_ns = _scan(stream, path)
    duration_s = 0.0 if start_ns is None else (end_ns - start_ns) / 1e9
    rows = [
        {
            "id": channel.id,
            "key": channel.topic,
            "type": _channel_type(channel, schemas),
            "encoding": channel.message_encoding,
            "count": counts.get(channel.id, 0),
            "frequency_hz": counts.get(channel.id, 0) / duration_s if duration_s > 0 else 0.0,
        }
        for channel in channels.values()
    ]
    rows.sort(key=lambda row: (row["key"], row["type"]))
    return {
        "path": str(path),
        "size_bytes": path.stat().st_size,
        "complete": complete,
        "library": library,
        "start_ns": start_ns,
        "end_ns": end_ns,
        "duration_s": duration_s,
        "message_count": total,
        "channels": rows,
    }


def _channel_type(channel: Channel, schemas: dict[int, Schema]) -> str:
    tag = channel.metadata.get("type")
    if tag:
        return tag
    schema = schemas.get(channel.schema_id)
    return schema.name if schema is not None and schema.name else UNKNOWN_TYPE


def _scan(stream, path: Path):
    """Count messages by reading records in order, tolerating a truncated end."""
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    counts: dict[int, int] = {}
    total = 0
    start_ns = end_ns = None
    records = RecordStream(stream)
    for record in records:
        if isinstance(record, Schema):
            schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            channels.setdefault(record.id, record)
        elif isinstance(record, McapMessage):
            counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
            total += 1
            t = record.log_time
            start_ns = t if start_ns is None else min(start_ns, t)
            end_ns = t if end_ns is None else max(end_ns, t)
    if records.truncated:
        logger.info("%s: stopped at a truncated record (%s)", path, records.reason)
    return channels, schemas, counts, total, start_ns, end_ns


def _format_time(stamp_ns: int | None) -> str:
    if stamp_ns is None:
        return "-"
    seconds, nanos = divmod(stamp_ns, 1_000_000_000)
    utc = datetime.datetime.fromtimestamp(seconds, tz=datetime.timezone.utc)
    return f"{utc:%b %d %Y %H:%M:%S}.{nanos:09d} UTC ({seconds}.{nanos:09d})"


def _format_size(size_bytes: int) -> str:
    size = float(size_bytes)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if size < 1024 or unit == "GiB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1024
    raise AssertionError("unreachable")


def format_info(summary: dict[str, Any]) -> str:
    """Render :func:`info`'s dict as ``ros2 bag info``-style text (no trailing newline)."""
    label = "{:<19}".format
    lines = [
        f"{label('Files:')}{summary['path']}",
        f"{label('Bag size:')}{_format_size(summary['size_bytes'])}",
        f"{label('Storage id:')}mcap{'' if summary['complete'] else ' (no summary: recover it)'}",
        f"{label('Duration:')}{summary['duration_s']:.9f}s",
        f"{label('Start:')}{_format_time(summary['start_ns'])}",
        f"{label('End:')}{_format_time(summary['end_ns'])}",
        f"{label('Messages:')}{summary['message_count']}",
    ]
    rows = summary["channels"]
    if not rows:
        lines.append(f"{label('Topic information:')}-")
    for i, row in enumerate(rows):
        head = label("Topic information:" if i == 0 else "")
        lines.append(
            f"{head}Topic: {row['key']} | Type: {row['type']} | Count: {row['count']} | "
            f"Frequency: {row['frequency_hz']:.2f} Hz | Serialization Format: {row['encoding']}")
    return "\n".join(lines)
