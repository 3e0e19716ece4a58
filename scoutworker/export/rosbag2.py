"""A recording as a ROS 2 bag: ``scoutworker export --rosbag2 IN.mcap OUT_DIR``.

One mission of a recording written again as a rosbag2 directory (``metadata.yaml`` and an MCAP storage file, bag
version 8, which rosbag2 reads from Humble on with its MCAP storage plugin) with the ROS 2 message types a ROS
user's tools already know, serialised to CDR by ``rosbags`` (the ``ros`` extra), for ``ros2 bag play`` and the
tools a ROS user has, with no package of ours:

============== ============================= =========================================================================
topic          type                          from
============== ============================= =========================================================================
/map           nav_msgs/msg/OccupancyGrid    the map patches, as whole maps at most once per map period of log time,
                                             and the last (-1 unknown, 0 free, 100 occupied: the mapper's values)
/scan          sensor_msgs/msg/LaserScan     each scan in ``base_link`` (one message per evenly spaced stretch)
/tf            tf2_msgs/msg/TFMessage        ``map`` -> ``base_link`` at each scan (REP-105 names)
/scout/pose    geometry_msgs/msg/PoseStamped the scout's pose at each scan, in ``map``
/scout/plan    nav_msgs/msg/Path             each path the planner sends the scout
/worker/route  nav_msgs/msg/Path             each validated worker route
/goals         geometry_msgs/msg/PoseArray   the worker start, then the goals in order (from the ``MissionSpec``)
============== ============================= =========================================================================

Every message keeps the log time of the message it comes from, as its bag time and its header stamp. The bag is
written beside its final name and moved there once complete, so a failed export leaves nothing behind.
"""

from __future__ import annotations

import logging
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from scoutworker.figures.recording import pick_mission, recorded_missions
from scoutworker.protocol.messages import MapPatch, MapSnapshot, MissionSpec, RouteStatus, ScoutGoal, ScoutScan
from scoutworker.services.foxglove.scene import WholeMap, goal_points, uniform_runs

__all__ = ["TOPICS", "BagExportSummary", "export_rosbag2"]

logger = logging.getLogger(__name__)

#: Topic -> ROS 2 message type of the bag.
TOPICS = {"/map": "nav_msgs/msg/OccupancyGrid", "/scan": "sensor_msgs/msg/LaserScan", "/tf": "tf2_msgs/msg/TFMessage",
          "/scout/pose": "geometry_msgs/msg/PoseStamped", "/scout/plan": "nav_msgs/msg/Path",
          "/worker/route": "nav_msgs/msg/Path", "/goals": "geometry_msgs/msg/PoseArray"}

#: The message types the bag is made from.
EXPORTED = (MissionSpec, MapPatch, MapSnapshot, ScoutScan, ScoutGoal, RouteStatus)


@dataclass
class BagExportSummary:
    """Messages written per topic, and the mission exported."""

    mission: str
    written: dict[str, int] = field(default_factory=dict)


class _Bag:
    """The messages of one mission as ROS 2 messages on an open rosbag2 writer."""

    def __init__(self, writer, typestore, map_period_s: float):
        self.writer, self.store, self.types = writer, typestore, typestore.types
        self.connections = {topic: writer.add_connection(topic, msgtype, typestore=typestore)
                            for topic, msgtype in TOPICS.items()}
        self.written = {topic: 0 for topic in TOPICS}
        self.map = WholeMap(map_period_s)

    # -- building blocks -----------------------------------------------------------------------------------------
    def _write(self, topic: str, msg: Any, t_ns: int) -> None:
        self.writer.write(self.connections[topic], int(t_ns), self.store.serialize_cdr(msg, TOPICS[topic]))
        self.written[topic] += 1

    def _header(self, t_ns: int, frame: str):
        T = self.types
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(t_ns) // 1_000_000_000,
                                                                               nanosec=int(t_ns) % 1_000_000_000),
                                        frame_id=frame)

    def _pose(self, x: float, y: float, yaw: float = 0.0):
        T = self.types
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))

    def _path(self, t_ns: int, poses: np.ndarray):
        """A nav_msgs/Path of (n, 2) or (n, 3) poses [m, m, rad] in ``map``."""
        T = self.types
        poses = np.asarray(poses, dtype=float)
        yaw = poses[:, 2] if poses.shape[1] > 2 else np.zeros(len(poses))
        return T["nav_msgs/msg/Path"](header=self._header(t_ns, "map"), poses=[
            T["geometry_msgs/msg/PoseStamped"](header=self._header(t_ns, "map"), pose=self._pose(x, y, a))
            for (x, y), a in zip(poses[:, :2].tolist(), yaw.tolist())])

    # -- input ---------------------------------------------------------------------------------------------------
    def add(self, t_ns: int, msg: Any) -> None:
        if isinstance(msg, (MapPatch, MapSnapshot)):
            if self.map.add(t_ns, msg):
                self._write_map(t_ns)
        elif isinstance(msg, ScoutScan):
            self._on_scan(t_ns, msg)
        elif isinstance(msg, ScoutGoal) and len(msg.path):
            self._write("/scout/plan", self._path(t_ns, msg.path), t_ns)
        elif isinstance(msg, RouteStatus) and msg.status == "validated" and len(msg.route) >= 2:
            self._write("/worker/route", self._path(t_ns, msg.route), t_ns)
        elif isinstance(msg, MissionSpec):
            points = goal_points(msg)
            if points is not None:
                T = self.types
                self._write("/goals", T["geometry_msgs/msg/PoseArray"](
                    header=self._header(t_ns, "map"), poses=[self._pose(x, y) for x, y in points.tolist()]), t_ns)

    def finish(self) -> None:
        """Write the whole map once more if patches came since the last one."""
        if self.map.pending is not None:
            self._write_map(self.map.pending)

    def _write_map(self, t_ns: int) -> None:
        T = self.types
        assert self.map.grid is not None and self.map.geometry is not None
        rows, cols, res, (ox, oy) = self.map.geometry
        stamp = self._header(t_ns, "map")
        info = T["nav_msgs/msg/MapMetaData"](map_load_time=stamp.stamp, resolution=res, width=cols, height=rows,
                                             origin=self._pose(ox, oy))
        # row 0 at the origin, y growing with the row: nav_msgs/OccupancyGrid's own layout
        self._write("/map", T["nav_msgs/msg/OccupancyGrid"](header=stamp, info=info,
                                                            data=self.map.grid.reshape(-1).copy()), t_ns)
        self.map.written(t_ns)

    def _on_scan(self, t_ns: int, msg: ScoutScan) -> None:
        T = self.types
        x, y, yaw = (float(v) for v in msg.pose)
        pose = self._pose(x, y, yaw)
        transforms = [T["geometry_msgs/msg/TransformStamped"](
            header=self._header(t_ns, "map"), child_frame_id="base_link",
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0), rotation=pose.orientation))]
        dx, dy, dyaw = (float(v) for v in msg.sensor_offset)
        frame = "base_link"
        if (dx, dy, dyaw) != (0.0, 0.0, 0.0):              # a laser off the base: its own frame, on base_link
            frame = "laser"
            transforms.append(T["geometry_msgs/msg/TransformStamped"](
                header=self._header(t_ns, "base_link"), child_frame_id="laser",
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=dx, y=dy, z=0.0),
                    rotation=self._pose(0.0, 0.0, dyaw).orientation)))
        self._write("/tf", T["tf2_msgs/msg/TFMessage"](transforms=transforms), t_ns)
        self._write("/scout/pose", T["geometry_msgs/msg/PoseStamped"](header=self._header(t_ns, "map"), pose=pose),
                    t_ns)
        angles = np.asarray(msg.angles_rad, dtype=float) - yaw - dyaw         # the bridge gives them in map
        ranges = np.asarray(msg.ranges_m, dtype=np.float32)
        for run in uniform_runs(angles) if angles.size else []:
            a = angles[run]
            step = float((a[-1] - a[0]) / (a.size - 1)) if a.size > 1 else 0.0
            self._write("/scan", T["sensor_msgs/msg/LaserScan"](
                header=self._header(t_ns, frame), angle_min=float(a[0]), angle_max=float(a[-1]),
                angle_increment=step, time_increment=0.0, scan_time=0.0, range_min=0.0,
                range_max=float(msg.range_max_m), ranges=ranges[run].copy(),
                intensities=np.zeros(0, dtype=np.float32)), t_ns)


def rosbags_modules(what: str):
    """``rosbags``' writer and ROS 2 type store, or a ModuleNotFoundError naming the extra."""
    try:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(f"{what} needs rosbags: pip install 'scoutworker[ros]'", name="rosbags") from exc
    return Writer, StoragePlugin, get_typestore(Stores.ROS2_HUMBLE)


def export_rosbag2(source: str | Path, output: str | Path, *, mission: str | None = None,
                   map_period_s: float = 1.0, overwrite: bool = False) -> BagExportSummary:
    """Write mission ``mission`` (default: the first whose ``MissionSpec`` was recorded, else the only one) of the
    recording ``source`` as the rosbag2 directory ``output``.

    Raises
    ------
    RecordingNotFoundError, CorruptRecordingError
        No such recording, or not an MCAP file.
    RecordingContentError
        The mission is not in the recording, or several missions and no ``MissionSpec`` to choose one.
    FileExistsError
        ``output`` exists and ``overwrite`` is not set, or it is not a bag (no ``metadata.yaml``) to replace.
    ValueError
        A map period that is not a finite number of seconds >= 0.
    ModuleNotFoundError
        ``rosbags`` is not installed (``pip install 'scoutworker[ros]'``).
    """
    Writer, StoragePlugin, typestore = rosbags_modules("export --rosbag2")
    if not map_period_s >= 0.0 or not math.isfinite(map_period_s):
        raise ValueError(f"map period must be a finite number of seconds >= 0, got {map_period_s}")
    source, output = Path(source), Path(output)
    if output.exists():
        if not overwrite:
            raise FileExistsError(f"{output} exists (--overwrite replaces it)")
        if not (output.is_dir() and (output / "metadata.yaml").is_file()):
            raise FileExistsError(f"{output} exists and is not a ROS 2 bag: not replaced")
    missions, spec_order = recorded_missions(source, EXPORTED)
    mission = pick_mission(source, missions, spec_order, mission, "nothing to export: no message of a mission recorded")

    # written under its own name (rosbag2 names the storage file, and the MCAP's own metadata, after the bag) in a
    # hidden directory beside it, then moved into place whole
    staging = output.with_name(f".{output.name}.partial")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    partial = staging / output.name
    try:
        with Writer(partial, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
            bag = _Bag(writer, typestore, map_period_s)
            unwritable = 0
            for t_ns, msg in missions[mission]:
                try:
                    bag.add(t_ns, msg)
                except (ValueError, IndexError, TypeError) as exc:      # well-formed, but not writable: this one
                    unwritable += 1
                    logger.debug("%s: cannot write a %s: %s", source, type(msg).__name__, exc)
            bag.finish()
        if output.exists():
            shutil.rmtree(output)
        partial.replace(output)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    if unwritable:
        logger.warning("%s: left out %d messages that cannot be written", source, unwritable)
    if bag.map.skipped:
        logger.warning("%s: left out %d map patches (repeated versions, or another grid)", source, bag.map.skipped)
    return BagExportSummary(mission, dict(bag.written))

