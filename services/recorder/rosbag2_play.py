"""Play a ROS 2 bag into Zenoh as a ROS 2 robot would send it: ``scoutworker replay BAG_DIR``.

A rosbag2 directory (``metadata.yaml`` beside its storage files, MCAP or SQLite 3, read by ``rosbags``, the ``ros``
extra) is played the way ``ros2 bag play`` behind ``zenoh-bridge-ros2dds`` puts it on Zenoh: each message's CDR
bytes, unchanged, on the topic's ``zenoh-bridge-ros2dds`` key (``/scan`` -> ``scan``, under ``--ros-namespace``),
with the bag's timing scaled by ``--rate``. The ros2 bridge (``--robot ros2``) takes them like a live robot's;
with ``--drive recorded`` it knows nobody follows its paths (scoutworker.services.bridge.ros2). Only the robot's
own topics are played by default: a bag's ``/plan`` or ``/map`` is not what the mission should hear.
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path
from typing import Sequence

from scoutworker.protocol.bus import Bus
from scoutworker.protocol.ros2 import ros2dds_key
from scoutworker.services.recorder.record import RecorderError
from scoutworker.services.recorder.replay import Pacer

__all__ = ["ROBOT_TOPICS", "BagPlayError", "check_bag", "is_rosbag2", "play_rosbag2"]

logger = logging.getLogger(__name__)

#: What a robot sends that the ros2 bridge reads: the laser, its frames, its odometry.
ROBOT_TOPICS = ("/scan", "/tf", "/tf_static", "/odom")


class BagPlayError(RecorderError):
    """A bag that cannot be played (not a bag, unreadable, none of the wanted topics); one line for the user."""


def is_rosbag2(path: str | Path) -> bool:
    """Whether ``path`` is a rosbag2 directory (it holds a ``metadata.yaml``)."""
    path = Path(path)
    return path.is_dir() and (path / "metadata.yaml").is_file()


def check_bag(path: str | Path, topics: Sequence[str] = ROBOT_TOPICS, namespace: str = "") -> dict[str, str]:
    """The Zenoh key of each of ``topics`` that the bag ``path`` holds; BagPlayError if it is no bag, cannot be
    read, or holds none of them, or a topic is no ROS 2 name (before anything is connected or published)."""
    try:
        keys = {topic: ros2dds_key(topic, namespace) for topic in topics}
    except ValueError as exc:
        raise BagPlayError(str(exc)) from exc
    try:
        from rosbags.rosbag2 import Reader, ReaderError
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError("replaying a ROS 2 bag needs rosbags: pip install 'scoutworker[ros]'",
                                  name="rosbags") from exc
    if not is_rosbag2(path):
        raise BagPlayError(f"{path}: not a ROS 2 bag (a directory with a metadata.yaml)")
    try:
        with Reader(Path(path)) as reader:
            have = {c.topic for c in reader.connections}
    except (ReaderError, OSError, KeyError) as exc:
        raise BagPlayError(f"{path}: cannot read the bag: {_line(exc)}") from exc
    if not have & set(keys):
        raise BagPlayError(f"{path}: none of {', '.join(topics)} in the bag (it has "
                           f"{', '.join(sorted(have)) or 'no topic'})")
    return {topic: key for topic, key in keys.items() if topic in have}


def _line(exc: Exception) -> str:
    return str(exc).splitlines()[0] if str(exc) else repr(exc)


def play_rosbag2(path: str | Path, bus: Bus, *, rate: float = 1.0, topics: Sequence[str] = ROBOT_TOPICS,
                 namespace: str = "", start_offset_s: float = 0.0, stop: threading.Event | None = None) -> int:
    """Publish the messages of the bag ``path`` on ``topics`` to ``bus`` (``publish_raw``: the CDR bytes on the
    ``zenoh-bridge-ros2dds`` key of each topic) in bag-time order, paced by ``rate`` (0: as fast as possible).
    Returns how many were published.

    Raises
    ------
    BagPlayError
        Not a bag, a bag ``rosbags`` cannot read, none of ``topics`` in it, or a topic that is no ROS 2 name.
    ValueError
        A negative rate or offset.
    ModuleNotFoundError
        ``rosbags`` is not installed (``pip install 'scoutworker[ros]'``).
    """
    if not rate >= 0:
        raise ValueError(f"rate must be >= 0, got {rate}")
    if not start_offset_s >= 0:
        raise ValueError(f"start offset must be >= 0, got {start_offset_s}")
    keys = check_bag(path, topics, namespace)
    from rosbags.rosbag2 import Reader, ReaderError

    stop = stop if stop is not None else threading.Event()
    published = 0
    try:
        with Reader(Path(path)) as reader:
            connections = [c for c in reader.connections if c.topic in keys]
            start = reader.start_time + int(start_offset_s * 1e9)
            pacer = Pacer(rate, stop)
            for connection, t_ns, raw in reader.messages(connections=connections, start=start):
                if stop.is_set() or not pacer.wait(t_ns):
                    break
                bus.publish_raw(keys[connection.topic], raw)
                published += 1
    except (ReaderError, OSError, KeyError) as exc:        # a bag rosbags cannot read: its metadata or storage
        raise BagPlayError(f"{path}: cannot read the bag: {_line(exc)}") from exc
    logger.info("played %d messages of %s", published, path)
    return published
