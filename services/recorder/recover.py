"""Rebuild a valid, indexed MCAP file from one whose writer died before writing its summary."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

from scoutworker.services.recorder.record import (
    LIBRARY,
    CorruptRecordingError,
    RecordingExistsError,
    RecordingNotFoundError,
    RecordStream,
)

__all__ = ["RecoverCounts", "recover"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RecoverCounts:
    """What :func:`recover` copied, and why it stopped reading the source.

    ``truncated`` is True when the source ended inside a record (the usual case after a
    kill); ``reason`` then says what the reader found. ``orphans`` counts messages whose
    channel was never defined (they cannot be rewritten and are skipped).
    """

    schemas: int
    channels: int
    messages: int
    metadata: int
    attachments: int
    orphans: int
    truncated: bool
    reason: str = ""


def recover(src: str | Path, dst: str | Path, *, overwrite: bool = False) -> RecoverCounts:
    """Stream every readable record of ``src`` into a new, finished MCAP file ``dst``.

    Schemas, channels, messages (with their log/publish times and sequence numbers),
    metadata and attachments are rewritten in the order they appear; chunks are validated
    by CRC, so a torn last chunk is dropped whole rather than copied half-written. A complete
    ``src`` is copied (and re-indexed) as is.

    Raises
    ------
    RecordingNotFoundError
        If ``src`` is not a file.
    RecordingExistsError
        If ``dst`` exists and ``overwrite`` is False.
    CorruptRecordingError
        If ``src`` does not start with the MCAP magic.
    ValueError
        If ``src`` and ``dst`` are the same file.
    """
    src, dst = Path(src), Path(dst)
    if not src.is_file():
        raise RecordingNotFoundError(src)
    if dst.exists():
        if dst.resolve() == src.resolve():
            raise ValueError(f"recover: source and destination are the same file: {src}")
        if not overwrite:
            raise RecordingExistsError(dst)
    with open(src, "rb") as source:
        if source.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
            raise CorruptRecordingError(src, "not an MCAP file (bad magic)")
    schema_ids: dict[int, int] = {}  # source id -> destination id
    channel_ids: dict[int, int] = {}
    n_messages = n_metadata = n_attachments = orphans = 0
    with open(src, "rb") as source, open(dst, "wb") as sink:
        records = RecordStream(source)
        writer = Writer(sink, compression=CompressionType.ZSTD)
        writer.start(profile="", library=LIBRARY)
        for record in records:
            if isinstance(record, Schema):
                if record.id not in schema_ids:
                    schema_ids[record.id] = writer.register_schema(
                        name=record.name, encoding=record.encoding, data=record.data)
            elif isinstance(record, Channel):
                if record.id not in channel_ids:
                    channel_ids[record.id] = writer.register_channel(
                        topic=record.topic, message_encoding=record.message_encoding,
                        schema_id=schema_ids.get(record.schema_id, 0),
                        metadata=dict(record.metadata))
            elif isinstance(record, Message):
                channel_id = channel_ids.get(record.channel_id)
                if channel_id is None:
                    orphans += 1
                    continue
                writer.add_message(channel_id=channel_id, log_time=record.log_time,
                                   data=record.data, publish_time=record.publish_time,
                                   sequence=record.sequence)
                n_messages += 1
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
                n_metadata += 1
            elif isinstance(record, Attachment):
                writer.add_attachment(create_time=record.create_time, log_time=record.log_time,
                                      name=record.name, media_type=record.media_type,
                                      data=record.data)
                n_attachments += 1
            # Header, indexes, statistics, summary offsets, DataEnd, Footer: rebuilt by Writer.
        writer.finish()
    counts = RecoverCounts(schemas=len(schema_ids), channels=len(channel_ids),
                           messages=n_messages, metadata=n_metadata, attachments=n_attachments,
                           orphans=orphans, truncated=records.truncated, reason=records.reason)
    if counts.truncated:
        logger.info("recovered %d messages on %d channels from %s into %s (source truncated: %s)",
                    n_messages, len(channel_ids), src, dst, counts.reason)
    else:
        logger.info("copied %d messages on %d channels from %s into %s (source was complete)",
                    n_messages, len(channel_ids), src, dst)
    return counts
