"""ROS 2 over Zenoh without ROS: topic keys, CDR messages and the planar frames of a ROS 2 robot.

A ROS 2 robot reaches Zenoh through ``zenoh-bridge-ros2dds`` (or its plugin in a Zenoh router): each ROS topic is
a Zenoh key, the topic name without its leading slash behind the bridge's optional namespace (``/scan`` ->
``scan``, with namespace ``robot1``: ``robot1/scan``), and each payload is the message in CDR with its 4-byte
encapsulation header, as DDS has it. :func:`ros2dds_key` makes those keys; :class:`RosCodec` reads and writes the
messages with ``rosbags``'s type store (the ``ros`` extra; the definitions of the messages used here are the same
in Humble and Jazzy), so nothing of ROS is installed.

``rmw_zenoh`` (ROS 2 nodes speaking Zenoh themselves) puts a topic on ``<domain>/<name>/<dds type>/<type hash>``
and announces it with liveliness tokens and per-message attachments (sequence number, source time stamp and
gid); :func:`rmw_zenoh_key` makes its keys, with the REP-2011 type hash that rosbags computes. The attachments and
tokens are not made here, so a robot on ``rmw_zenoh`` is reached through ``zenoh-bridge-ros2dds`` today.

:class:`TfBuffer` keeps the transforms a planar robot publishes (REP-105: ``map -> odom -> base_link ->
laser``; ``tf2_msgs/TFMessage`` on ``/tf`` and ``/tf_static``, or ``nav_msgs/Odometry``) and answers where one
frame is in another at a time stamp, interpolating between the two transforms around it.
"""

from __future__ import annotations

import bisect
import math
import re
from collections import deque
from dataclasses import dataclass
from functools import cached_property
from typing import Any

from scoutworker.protocol import limits

__all__ = ["LASER_SCAN", "ODOMETRY", "PATH", "TF_MESSAGE", "Pose2D", "RosCodec", "RosDecodeError", "TfBuffer",
           "compose", "quaternion_of_yaw", "ros2dds_key", "rmw_zenoh_key", "stamp_ns_of", "yaw_of_quaternion"]

LASER_SCAN = "sensor_msgs/msg/LaserScan"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
ODOMETRY = "nav_msgs/msg/Odometry"
PATH = "nav_msgs/msg/Path"

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


def _plain(name: str, what: str) -> str:
    """A ROS 2 name without its leading and trailing slashes, checked (letters, digits, ``_``; tokens not starting
    with a digit)."""
    stripped = name.strip("/")
    if not _NAME.match(stripped):
        raise ValueError(f"{what} {name!r} is not a ROS 2 name (letters, digits and _ between slashes)")
    return stripped


def ros2dds_key(topic: str, namespace: str = "") -> str:
    """The Zenoh key of a ROS 2 topic behind ``zenoh-bridge-ros2dds`` (its ``namespace`` setting, if any)."""
    key = _plain(topic, "topic")
    return f"{_plain(namespace, 'namespace')}/{key}" if namespace.strip("/") else key


def rmw_zenoh_key(topic: str, typename: str, type_hash: str, domain_id: int = 0) -> str:
    """The Zenoh key ``rmw_zenoh`` puts topic ``topic`` of type ``pkg/msg/Type`` on (``type_hash`` ``RIHS01_...``,
    or ``*`` to match any)."""
    pkg, kind, name = typename.split("/")
    return f"{int(domain_id)}/{_plain(topic, 'topic')}/{pkg}::{kind}::dds_::{name}_/{type_hash}"


class RosDecodeError(ValueError):
    """A ROS 2 payload that does not read as its type; the message is one line."""


class RosCodec:
    """CDR of the ROS 2 messages a scout bridge uses, through ``rosbags`` (the ``ros`` extra)."""

    @cached_property
    def store(self):
        try:
            from rosbags.typesys import Stores, get_typestore
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError("ROS 2 messages need the ros extra: pip install 'scoutworker[ros]'") from exc
        return get_typestore(Stores.ROS2_HUMBLE)

    def type_hash(self, typename: str) -> str:
        """The REP-2011 hash (``RIHS01_...``) of ``typename``."""
        return self.store.hash_rihs01(typename)

    def decode(self, payload: bytes, typename: str) -> Any:
        if len(payload) > limits.MAX_PAYLOAD_BYTES:
            raise RosDecodeError(f"{typename}: payload of {len(payload):,} bytes is larger than "
                                 f"{limits.MAX_PAYLOAD_BYTES:,}")
        try:
            return self.store.deserialize_cdr(bytes(payload), typename)
        except Exception as exc:                         # noqa: BLE001 - any malformed CDR is one line
            raise RosDecodeError(f"{typename}: not valid CDR ({type(exc).__name__}: {exc})"[:300]) from None

    def encode(self, msg: Any, typename: str) -> bytes:
        return bytes(self.store.serialize_cdr(msg, typename))

    def msg(self, typename: str, **fields: Any) -> Any:
        return self.store.types[typename](**fields)

    def header(self, stamp_ns: int, frame_id: str) -> Any:
        stamp = self.msg("builtin_interfaces/msg/Time", sec=int(stamp_ns // 1_000_000_000),
                         nanosec=int(stamp_ns % 1_000_000_000))
        return self.msg("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)

    def pose(self, x: float, y: float, yaw: float) -> Any:
        qx, qy, qz, qw = quaternion_of_yaw(yaw)
        return self.msg("geometry_msgs/msg/Pose",
                        position=self.msg("geometry_msgs/msg/Point", x=float(x), y=float(y), z=0.0),
                        orientation=self.msg("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz, w=qw))

    def transform(self, stamp_ns: int, parent: str, child: str, x: float, y: float, yaw: float) -> Any:
        qx, qy, qz, qw = quaternion_of_yaw(yaw)
        return self.msg("geometry_msgs/msg/TransformStamped", header=self.header(stamp_ns, parent),
                        child_frame_id=child,
                        transform=self.msg("geometry_msgs/msg/Transform",
                                           translation=self.msg("geometry_msgs/msg/Vector3", x=float(x), y=float(y),
                                                                z=0.0),
                                           rotation=self.msg("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz,
                                                             w=qw)))

    def path(self, stamp_ns: int, frame_id: str, poses) -> Any:
        """``nav_msgs/Path`` of ``poses`` (n, 3) [m, m, rad] in ``frame_id``."""
        header = self.header(stamp_ns, frame_id)
        return self.msg(PATH, header=header, poses=[self.msg("geometry_msgs/msg/PoseStamped", header=header,
                                                             pose=self.pose(*p)) for p in poses])


def stamp_ns_of(header: Any) -> int:
    """A ROS header's stamp [ns]."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The rotation about z of a quaternion (a planar robot's heading)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_of_yaw(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


@dataclass(frozen=True)
class Pose2D:
    """A frame's planar pose in its parent: x, y [m], yaw [rad]."""

    x: float
    y: float
    yaw: float


def compose(a: Pose2D, b: Pose2D) -> Pose2D:
    """``b`` (given in frame A, whose pose in its parent is ``a``) in A's parent."""
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Pose2D(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, math.remainder(a.yaw + b.yaw, math.tau))


class TfBuffer:
    """Planar transforms by child frame (each frame has one parent): static ones, and the recent history of the
    others, looked up at a stamp by interpolation (as ``tf2``'s buffer does, in 2-D)."""

    #: Transforms kept per moving frame (about 10 s at 20 Hz).
    HISTORY = 200

    def __init__(self) -> None:
        self._parent: dict[str, str] = {}
        self._static: dict[str, Pose2D] = {}
        self._moving: dict[str, deque[tuple[int, Pose2D]]] = {}

    #: A transform this much older than the newest of its frame is a clock that jumped back [ns]: the frame's
    #: history starts again (tf2 clears its buffer then); a little older is out of order and skipped.
    JUMP_BACK_NS = 1_000_000_000

    def set(self, parent: str, child: str, stamp_ns: int, pose: Pose2D, static: bool = False) -> bool:
        """Keep a transform; False (and nothing kept) when it is not finite, names no frames or is out of
        order."""
        parent, child = parent.strip("/"), child.strip("/")
        if not parent or not child or parent == child or not all(map(math.isfinite, (pose.x, pose.y, pose.yaw))):
            return False
        self._parent[child] = parent
        if static:
            self._static[child] = pose
            self._moving.pop(child, None)
            return True
        self._static.pop(child, None)
        history = self._moving.setdefault(child, deque(maxlen=self.HISTORY))
        if history and stamp_ns <= history[-1][0]:
            if history[-1][0] - stamp_ns < self.JUMP_BACK_NS:
                return False                              # out of order (or again): skipped
            history.clear()                               # the clock jumped back
        history.append((int(stamp_ns), pose))
        return True

    def add_message(self, msg: Any, static: bool = False) -> None:
        """Every transform of a ``tf2_msgs/TFMessage``."""
        for t in msg.transforms:
            r = t.transform.rotation
            self.set(t.header.frame_id, t.child_frame_id, stamp_ns_of(t.header),
                     Pose2D(float(t.transform.translation.x), float(t.transform.translation.y),
                            yaw_of_quaternion(r.x, r.y, r.z, r.w)), static)

    def add_odometry(self, msg: Any) -> None:
        """``nav_msgs/Odometry``: the pose of ``child_frame_id`` in ``header.frame_id``."""
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        self.set(msg.header.frame_id, msg.child_frame_id, stamp_ns_of(msg.header),
                 Pose2D(float(p.x), float(p.y), yaw_of_quaternion(q.x, q.y, q.z, q.w)))

    def _link(self, child: str, stamp_ns: int, tolerance_ns: int) -> Pose2D | None:
        if child in self._static:
            return self._static[child]
        history = self._moving.get(child)
        if not history:
            return None
        stamps = [s for s, _ in history]
        i = bisect.bisect_left(stamps, stamp_ns)
        if i < len(stamps) and stamps[i] == stamp_ns:
            return history[i][1]
        if 0 < i < len(stamps):
            (s0, a), (s1, b) = history[i - 1], history[i]
            t = (stamp_ns - s0) / (s1 - s0)
            dyaw = math.remainder(b.yaw - a.yaw, math.tau)
            return Pose2D(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), math.remainder(a.yaw + t * dyaw, math.tau))
        nearest = history[0] if i == 0 else history[-1]
        return nearest[1] if abs(nearest[0] - stamp_ns) <= tolerance_ns else None

    def lookup(self, target: str, source: str, stamp_ns: int, tolerance_ns: int = 100_000_000) -> Pose2D | None:
        """The pose of frame ``source`` in frame ``target`` at ``stamp_ns`` (``target`` an ancestor of it), or
        None when a link is missing or has no transform within ``tolerance_ns`` of the stamp."""
        target, frame = target.strip("/"), source.strip("/")
        pose = Pose2D(0.0, 0.0, 0.0)
        for _ in range(64):
            if frame == target:
                return pose
            if frame not in self._parent:
                return None
            link = self._link(frame, stamp_ns, tolerance_ns)
            if link is None:
                return None
            pose = compose(link, pose)
            frame = self._parent[frame]
        return None
