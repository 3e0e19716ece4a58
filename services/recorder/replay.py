"""Replay an MCAP recording: republish the raw payloads on their keys with the recorded timing."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Iterator, Sequence

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message

from scoutworker.protocol.bus import Bus
from scoutworker.protocol.keys import check_key, key_matches
from scoutworker.services.recorder.record import READ_ERRORS, CorruptRecordingError, RecordStream, recording_files

__all__ = ["Pacer", "iter_recorded", "replay"]

logger = logging.getLogger(__name__)


def iter_recorded(path: str | Path) -> Iterator[tuple[Channel, Message]]:
    """Yield ``(channel, message)`` of recording ``path`` (file or split set) in log-time order.

    A file without summary (writer killed) is read sequentially up to its last complete
    chunk, with a warning; run ``recover`` to repair it.

    Raises
    ------
    RecordingNotFoundError
        If there is no such recording.
    CorruptRecordingError
        If a file is not MCAP at all.
    """
    for file in recording_files(path):
        with open(file, "rb") as stream:
            try:
                reader = make_reader(stream)
            except McapError as exc:
                raise CorruptRecordingError(file, str(exc)) from exc
            try:
                summary = reader.get_summary()
            except (McapError, *READ_ERRORS):              # no footer: the tail is torn
                summary = None
            if summary is None:                          # writer killed: read the records in file order
                logger.warning("%s has no summary (its writer was killed); reading what is readable, "
                               "run 'recover' to repair it", file)
                stream.seek(0)
                yield from sorted(_stream_messages(stream, file), key=lambda cm: cm[1].log_time)
                continue
            messages = reader.iter_messages(log_time_order=True)
            while True:
                try:
                    _, channel, message = next(messages)
                except StopIteration:
                    break
                except READ_ERRORS as exc:
                    logger.warning("%s is truncated (%s); replayed what was readable, "
                                   "run 'recover' to repair it", file, exc or type(exc).__name__)
                    break
                yield channel, message


def _stream_messages(stream, file) -> Iterator[tuple[Channel, Message]]:
    """(channel, message) of every complete record in file order, stopping at a truncated one."""
    channels: dict[int, Channel] = {}
    records = RecordStream(stream)
    for record in records:
        if isinstance(record, Channel):
            channels.setdefault(record.id, record)
        elif isinstance(record, Message) and record.channel_id in channels:
            yield channels[record.channel_id], record
    if records.truncated:
        logger.info("%s: stopped at a truncated record (%s)", file, records.reason)


class Pacer:
    """Holds messages to their recorded spacing of log time, scaled by ``rate`` (0: as fast as possible); the
    first message sets the clock. Shared by the MCAP and the ROS 2 bag replays."""

    def __init__(self, rate: float, stop: threading.Event):
        self.rate, self.stop = rate, stop
        self.first_ns: int | None = None
        self.wall_start = 0.0

    def wait(self, t_ns: int) -> bool:
        """Wait until the message of log time ``t_ns`` is due; False when ``stop`` was set meanwhile."""
        if self.first_ns is None:
            self.first_ns, self.wall_start = t_ns, time.monotonic()
        elif self.rate > 0:
            delay = self.wall_start + (t_ns - self.first_ns) / 1e9 / self.rate - time.monotonic()
            if delay > 0 and self.stop.wait(delay):
                return False
        return True


def replay(
    path: str | Path,
    bus: Bus,
    *,
    rate: float = 1.0,
    keys: Sequence[str] | None = None,
    loop: bool = False,
    start_offset_s: float = 0.0,
    stop: threading.Event | None = None,
) -> int:
    """Republish the recorded payloads of ``path`` on ``bus``; return how many were published.

    Parameters
    ----------
    path
        A recording file or the stem of a split set (``run.mcap`` for ``run_0.mcap``...).
    bus
        Any bus with ``publish_raw`` (the payload bytes go out unchanged, on the recorded key).
    rate
        Time scale: 1.0 keeps the recorded spacing of receive times, 2.0 plays twice as
        fast, 0 publishes as fast as possible.
    keys
        Key expressions; only messages on a key matching one of them are replayed (all
        when None).
    loop
        Start over at the end, until ``stop`` is set (forever without ``stop``).
    start_offset_s
        Skip the first ``start_offset_s`` seconds of the recording (receive time).
    stop
        Set it (from another thread or a signal handler) to end the replay early.
    """
    if not rate >= 0:
        raise ValueError(f"rate must be >= 0, got {rate}")
    if not start_offset_s >= 0:
        raise ValueError(f"start_offset_s must be >= 0, got {start_offset_s}")
    if isinstance(keys, str):
        keys = (keys,)
    filters = None if keys is None else [check_key(k) for k in keys]
    stop = stop if stop is not None else threading.Event()
    selected: dict[str, bool] = {}  # recorded key -> replayed
    published = 0
    while True:
        recording_start_ns: int | None = None
        pacer = Pacer(rate, stop)
        for channel, message in iter_recorded(path):
            if stop.is_set():
                return published
            wanted = selected.get(channel.topic)
            if wanted is None:
                wanted = selected[channel.topic] = filters is None or any(
                    key_matches(expr, channel.topic) for expr in filters)
            if recording_start_ns is None:
                recording_start_ns = message.log_time
            if message.log_time - recording_start_ns < start_offset_s * 1e9:
                continue
            if not wanted:
                continue
            if not pacer.wait(message.log_time):
                return published
            bus.publish_raw(channel.topic, message.data)
            published += 1
        if not loop or stop.is_set() or pacer.first_ns is None:
            break
        logger.info("replay of %s: looping after %d messages", path, published)
    logger.info("replayed %d messages from %s", published, path)
    return published
