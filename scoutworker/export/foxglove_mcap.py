"""A recording as Foxglove shows it: ``scoutworker export --foxglove IN.mcap OUT.mcap``.

Our recordings hold msgpack payloads of our own messages, which Foxglove cannot draw. This writes one mission of
a recording again with Foxglove's well-known schemas (``foxglove-sdk``, the ``foxglove`` extra), in the frames of
REP 105 (``map``, ``base_link``), so that the 3D panel and the log panel show it with no set-up:

========================  ======================  =========================================================
topic                     schema                  from
========================  ======================  =========================================================
``/map``                  ``foxglove.Grid``       the ``MapPatch`` es applied as they came (a repeat of a version
                                                  already applied, or a patch of another grid, left out); the
                                                  whole map at most once per ``map_period_s`` of log time, and
                                                  the last
``/scan``                 ``foxglove.LaserScan``  each ``ScoutScan``, in ``base_link`` (the look-around at the
                                                  start: one message per sector, same time)
``/tf``                   ``foxglove.FrameTransform``  ``map`` -> ``base_link`` at each scan's pose
``/scout/graph``          ``foxglove.SceneUpdate``  G_S: edges, viewpoints visited
``/worker/components``    ``foxglove.SceneUpdate``  G_W, one colour per component
``/worker/route``         ``foxglove.SceneUpdate``  the validated route (a line), or the goal pairs left
                                                  unresolved (straight lines)
``/goals``                ``foxglove.SceneUpdate``  worker start and goals, from the ``MissionSpec``
``/status``               ``foxglove.Log``        each ``MissionStatus`` (errors at level error)
========================  ======================  =========================================================

Every message keeps the log time of the message it comes from. The output is written beside its final name and
moved there once complete, so a failed export leaves no file behind. Occupancy values are those of the map
(-1 unknown, 0 free, 100 occupied, as in ``nav_msgs/OccupancyGrid``), one int8 field ``occupancy``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from scoutworker.protocol.codec import decode
from scoutworker.protocol.errors import DecodeError
from scoutworker.protocol.messages import (
    MapPatch,
    MissionSpec,
    MissionStatus,
    RouteStatus,
    ScoutGraph,
    ScoutScan,
    WorkerComponents,
)
from scoutworker.recon.grid import UNKNOWN
from scoutworker.services.recorder import RecorderError, iter_recorded

__all__ = ["ExportError", "ExportSummary", "TOPICS", "export_foxglove"]

logger = logging.getLogger(__name__)

#: Output topic -> Foxglove schema name.
TOPICS = {"/map": "foxglove.Grid", "/scan": "foxglove.LaserScan", "/tf": "foxglove.FrameTransform",
          "/scout/graph": "foxglove.SceneUpdate", "/worker/components": "foxglove.SceneUpdate",
          "/worker/route": "foxglove.SceneUpdate", "/goals": "foxglove.SceneUpdate", "/status": "foxglove.Log"}

#: Component colours (RGB, tab10), cycled by label.
_PALETTE = ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16), (0.58, 0.4, 0.74),
            (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5), (0.74, 0.74, 0.13), (0.09, 0.75, 0.81))


class ExportError(RecorderError):
    """A readable recording that holds nothing of the mission asked for."""


@dataclass
class ExportSummary:
    """Messages written per output topic, and the mission exported."""

    mission: str
    written: dict[str, int] = field(default_factory=dict)


def _uniform_runs(angles: np.ndarray) -> list[slice]:
    """The stretches of ``angles`` spaced evenly (a LaserScan each): one for a plain scan, one per sector for the
    merged look-around."""
    if angles.size < 3:
        return [slice(0, angles.size)]
    step = np.diff(angles)
    cut = np.flatnonzero(np.abs(np.diff(step)) > 1e-4) + 2       # a beam whose spacing to the last differs
    starts = [0, *[int(c) for c in cut if 0 < c < angles.size]]
    runs, begin = [], 0
    for s in starts[1:]:
        if s - begin >= 2:
            runs.append(slice(begin, s))
            begin = s
    runs.append(slice(begin, angles.size))
    return runs


def export_foxglove(source: str | Path, output: str | Path, *, mission: str | None = None,
                    map_period_s: float = 1.0, overwrite: bool = False) -> ExportSummary:
    """Write mission ``mission`` (default: the first whose ``MissionSpec`` was recorded, else the only one) of the
    recording ``source`` to ``output`` with Foxglove's schemas (see the module text).

    Raises
    ------
    RecordingNotFoundError, CorruptRecordingError
        No such recording, or not an MCAP file.
    ExportError
        The mission is not in the recording, or several missions and no ``MissionSpec`` to choose one.
    FileExistsError
        ``output`` exists and ``overwrite`` is not set.
    ModuleNotFoundError
        ``foxglove-sdk`` is not installed (``pip install 'scoutworker[foxglove]'``).
    """
    try:
        import foxglove
        from foxglove import channels as fc
        from foxglove import messages as fm
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError("export --foxglove needs foxglove-sdk: pip install 'scoutworker[foxglove]'",
                                  name="foxglove") from exc
    if not map_period_s >= 0.0 or not math.isfinite(map_period_s):
        raise ValueError(f"map period must be a finite number of seconds >= 0, got {map_period_s}")
    source, output = Path(source), Path(output)
    if output.exists() and not overwrite:
        raise FileExistsError(f"{output} exists (--overwrite replaces it)")
    traffic = _read(source)
    mission = _pick(source, traffic, mission)

    ctx = foxglove.Context()
    partial = output.with_name(f".{output.name}.partial")
    writer = foxglove.open_mcap(partial, allow_overwrite=True, context=ctx)
    kinds = {"/map": fc.GridChannel, "/scan": fc.LaserScanChannel, "/tf": fc.FrameTransformChannel,
             "/status": fc.LogChannel}
    chans = {topic: kinds.get(topic, fc.SceneUpdateChannel)(topic, context=ctx) for topic in TOPICS}
    summary = ExportSummary(mission, {topic: 0 for topic in TOPICS})

    def log(topic: str, msg: Any, t_ns: int) -> None:
        chans[topic].log(msg, log_time=t_ns)
        summary.written[topic] += 1

    def stamp(t_ns: int):
        return fm.Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)

    def point(x: float, y: float, z: float = 0.0):
        return fm.Point3(x=float(x), y=float(y), z=z)

    def color(rgb, a: float = 1.0):
        return fm.Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)

    def at(x: float, y: float, z: float = 0.0):
        return fm.Pose(position=fm.Vector3(x=float(x), y=float(y), z=z), orientation=fm.Quaternion(w=1.0))

    def line(segments: np.ndarray, rgb, thickness: float, kind=None):
        """Line segments (k, 2, 2) [m] (a strip of points (k, 2) when ``kind`` says so)."""
        return fm.LinePrimitive(type=kind if kind is not None else fm.LinePrimitiveLineType.LineList,
                                thickness=thickness, scale_invariant=True,
                                points=[point(x, y) for x, y in np.asarray(segments).reshape(-1, 2)],
                                color=color(rgb))

    def entity(t_ns: int, ident: str, **primitives):
        return fm.SceneEntity(timestamp=stamp(t_ns), frame_id="map", id=ident, **primitives)

    grid: np.ndarray | None = None
    geometry: tuple | None = None
    last_map_ns: int | None = None
    pending_map_ns: int | None = None
    version = 0
    pose_of: dict[int, np.ndarray] = {}
    skipped_patches = 0
    complete = False

    def flush_map(t_ns: int) -> None:
        nonlocal last_map_ns, pending_map_ns
        assert grid is not None and geometry is not None
        rows, cols, res, (ox, oy) = geometry
        log("/map", fm.Grid(timestamp=stamp(t_ns), frame_id="map",
                            pose=fm.Pose(position=fm.Vector3(x=ox, y=oy, z=0.0),
                                         orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                            column_count=cols, cell_size=fm.Vector2(x=res, y=res), row_stride=cols, cell_stride=1,
                            fields=[fm.PackedElementField(name="occupancy", offset=0,
                                                          type=fm.PackedElementFieldNumericType.Int8)],
                            data=grid.tobytes()), t_ns)
        last_map_ns, pending_map_ns = t_ns, None

    try:
        spec = traffic.spec.get(mission)
        goal_points = _goal_points(spec)
        if goal_points is not None:
            t0 = traffic.first_ns[mission]
            log("/goals", fm.SceneUpdate(entities=[entity(
                t0, "goals",
                cubes=[fm.CubePrimitive(pose=at(*goal_points[0]), size=fm.Vector3(x=0.6, y=0.6, z=0.6),
                                        color=color((0.87, 0.6, 0.0)))],
                spheres=[fm.SpherePrimitive(pose=at(x, y), size=fm.Vector3(x=0.8, y=0.8, z=0.8),
                                            color=color((1.0, 1.0, 1.0))) for x, y in goal_points[1:]],
                texts=[fm.TextPrimitive(pose=at(x, y, 1.0), billboard=True, font_size=14.0, scale_invariant=True,
                                        color=color((0.0, 0.0, 0.0)), text=str(k))
                       for k, (x, y) in enumerate(goal_points[1:], start=1)])]), t0)
        for t_ns, msg in traffic.messages[mission]:
            if isinstance(msg, MapPatch):
                shape = (msg.rows, msg.cols, float(msg.resolution_m), tuple(map(float, msg.origin_xy_m)))
                if geometry is None:
                    geometry, grid = shape, np.full((msg.rows, msg.cols), UNKNOWN, dtype=np.int8)
                if shape != geometry or msg.version <= version:
                    skipped_patches += 1                 # another grid, or a version already applied (a repeat)
                    continue
                version = msg.version
                h, w = msg.cells.shape
                grid[msg.row0:msg.row0 + h, msg.col0:msg.col0 + w] = msg.cells
                if last_map_ns is None or t_ns - last_map_ns >= map_period_s * 1e9:
                    flush_map(t_ns)
                else:
                    pending_map_ns = t_ns
            elif isinstance(msg, ScoutScan):
                x, y, yaw = (float(v) for v in msg.pose)
                log("/tf", fm.FrameTransform(timestamp=stamp(t_ns), parent_frame_id="map",
                                             child_frame_id="base_link",
                                             translation=fm.Vector3(x=x, y=y, z=0.0),
                                             rotation=fm.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                                    w=math.cos(yaw / 2))), t_ns)
                angles = np.asarray(msg.angles_rad, dtype=float) - yaw        # the bridge gives them in map
                ranges = np.asarray(msg.ranges_m, dtype=float)
                for run in _uniform_runs(angles) if angles.size else []:
                    a = angles[run]
                    log("/scan", fm.LaserScan(timestamp=stamp(t_ns), frame_id="base_link",
                                              pose=fm.Pose(position=fm.Vector3(x=0.0, y=0.0, z=0.0),
                                                           orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                                              start_angle=float(a[0]), end_angle=float(a[-1]),
                                              ranges=ranges[run].tolist()), t_ns)
            elif isinstance(msg, ScoutGraph):
                poses = np.asarray(msg.poses, dtype=float)[:, :2]
                pose_of = dict(zip(np.asarray(msg.node_ids).tolist(), poses))
                index = {int(i): k for k, i in enumerate(np.asarray(msg.node_ids).tolist())}
                edges = np.array([[index[int(u)], index[int(v)]] for u, v in np.asarray(msg.edges)
                                  if int(u) in index and int(v) in index], dtype=np.int64).reshape(-1, 2)
                visited = poses[np.asarray(msg.visited, dtype=bool)]
                log("/scout/graph", fm.SceneUpdate(entities=[entity(
                    t_ns, "scout_graph", lines=[line(poses[edges], (0.55, 0.58, 0.64), 1.0)],
                    spheres=[fm.SpherePrimitive(pose=at(px, py), size=fm.Vector3(x=0.25, y=0.25, z=0.25),
                                                color=color((0.12, 0.47, 0.71))) for px, py in visited])]), t_ns)
            elif isinstance(msg, WorkerComponents):
                goals = goal_points
                label_of = dict(zip(np.asarray(msg.node_ids).tolist(), np.asarray(msg.labels).tolist()))
                label_of.update({-1 - k: int(lab) for k, lab in enumerate(np.asarray(msg.goal_labels).tolist())})
                by_label: dict[int, list] = {}
                for u, v in np.asarray(msg.edges).tolist():
                    a, b = _vertex(u, pose_of, goals), _vertex(v, pose_of, goals)
                    if a is None or b is None:
                        continue
                    lab = label_of.get(u, label_of.get(v, -1))
                    by_label.setdefault(int(lab), []).append((a, b))
                entities = [entity(t_ns, f"component_{lab}", lines=[line(np.array(segs, dtype=float),
                                                                         _PALETTE[lab % len(_PALETTE)], 3.0)])
                            for lab, segs in sorted(by_label.items())]
                log("/worker/components", fm.SceneUpdate(
                    deletions=[fm.SceneEntityDeletion(timestamp=stamp(t_ns),
                                                      type=fm.SceneEntityDeletionType.All)],
                    entities=entities), t_ns)
            elif isinstance(msg, RouteStatus):
                if msg.status == "validated" and len(msg.route) >= 2:
                    drawn = line(np.asarray(msg.route, dtype=float), (0.84, 0.1, 0.37), 5.0,
                                 kind=fm.LinePrimitiveLineType.LineStrip)
                else:
                    goals = goal_points
                    pairs = [(goals[a], goals[b]) for a, b in np.asarray(msg.unresolved).reshape(-1, 2).tolist()
                             if goals is not None and 0 <= min(a, b) and max(a, b) < len(goals)]
                    drawn = line(np.array(pairs, dtype=float).reshape(-1, 2, 2), (0.3, 0.3, 0.3), 2.0)
                log("/worker/route", fm.SceneUpdate(entities=[entity(t_ns, "route", lines=[drawn])]), t_ns)
            elif isinstance(msg, MissionStatus):
                level = fm.LogLevel.Error if msg.state == "failed" else fm.LogLevel.Info
                text = (f"{msg.state}: iteration {msg.iterations}, phase {msg.phase}, scout "
                        f"{msg.scout_distance_m:.1f} m, coverage {msg.coverage:.2f}"
                        + (f", {msg.reason}" if msg.reason else "") + (f": {msg.error_msg}" if msg.error_msg else ""))
                log("/status", fm.Log(timestamp=stamp(t_ns), level=level, message=text, name="planner"), t_ns)
        if pending_map_ns is not None:
            flush_map(pending_map_ns)
        complete = True
    finally:
        writer.close()
        if not complete:
            partial.unlink(missing_ok=True)
    partial.replace(output)
    if skipped_patches:
        logger.warning("%s: left out %d map patches (repeated versions, or another grid)", source, skipped_patches)
    return summary


@dataclass
class _Traffic:
    messages: dict[str, list[tuple[int, Any]]] = field(default_factory=dict)
    spec: dict[str, MissionSpec] = field(default_factory=dict)
    first_ns: dict[str, int] = field(default_factory=dict)
    spec_order: list[str] = field(default_factory=list)


_EXPORTED = (MissionSpec, MapPatch, ScoutScan, ScoutGraph, WorkerComponents, RouteStatus, MissionStatus)


def _read(path: Path) -> _Traffic:
    """Decode the recording's messages of the exported types, by mission, in log-time order."""
    out = _Traffic()
    undecodable = 0
    for _channel, message in iter_recorded(path):
        try:
            msg = decode(message.data)
        except DecodeError:
            undecodable += 1
            continue
        if not isinstance(msg, _EXPORTED):
            continue
        out.messages.setdefault(msg.mission, []).append((int(message.log_time), msg))
        out.first_ns.setdefault(msg.mission, int(message.log_time))
        if isinstance(msg, MissionSpec) and msg.mission not in out.spec:
            out.spec[msg.mission] = msg
            out.spec_order.append(msg.mission)
    if undecodable:
        logger.warning("%s: skipped %d undecodable payloads", path, undecodable)
    return out


def _pick(path: Path, traffic: _Traffic, mission: str | None) -> str:
    if mission is not None:
        if mission not in traffic.messages:
            raise ExportError(f"{path}: no messages of mission {mission!r} "
                              f"(recorded: {', '.join(sorted(traffic.messages)) or 'none'})")
        return mission
    if traffic.spec_order:
        return traffic.spec_order[0]
    if len(traffic.messages) == 1:
        return next(iter(traffic.messages))
    if not traffic.messages:
        raise ExportError(f"{path}: nothing to export: no message of a mission recorded")
    raise ExportError(f"{path}: several missions ({', '.join(sorted(traffic.messages))}) and no MissionSpec: "
                      "name one with --mission")


def _goal_points(spec: MissionSpec | None) -> np.ndarray | None:
    """Worker start, then the goals (rows 0..m, as the goal indices of the route status count them)."""
    if spec is None:
        return None
    try:
        start = np.asarray((spec.scenario.get("worker") or {}).get("start"), dtype=float)[:2]
        goals = np.asarray(spec.scenario.get("goals", []), dtype=float).reshape(-1, 2)
    except (TypeError, ValueError, IndexError):
        return None
    return np.vstack([start.reshape(1, 2), goals]) if start.size == 2 else None


def _vertex(node: int, pose_of: dict, goals: np.ndarray | None) -> np.ndarray | None:
    """Position of a worker vertex: a scout graph node, or goal ``-1 - node`` (worker start = goal 0)."""
    if node >= 0:
        return pose_of.get(node)
    k = -1 - node
    return goals[k] if goals is not None and k < len(goals) else None

