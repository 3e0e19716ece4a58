"""A mission's messages in Foxglove's well-known schemas (``foxglove-sdk``, the ``foxglove`` extra).

One converter for a recording written again (``scoutworker export --foxglove``) and for the live service
(``scoutworker run foxglove``). Frames of REP 105 (``map``, ``base_link``):

========================  ===========================  =======================================================
topic                     schema                       from
========================  ===========================  =======================================================
``/map``                  ``foxglove.Grid``            the ``MapPatch`` es applied as they come (a repeat of a
                                                       version already applied, or a patch of another grid, left
                                                       out); the whole map at most once per ``map_period_s``, and
                                                       the last
``/scan``                 ``foxglove.LaserScan``       each ``ScoutScan``, in ``base_link`` (the look-around at the
                                                       start: one message per sector, same time)
``/tf``                   ``foxglove.FrameTransform``  ``map`` -> ``base_link`` at each scan's pose
``/scout/graph``          ``foxglove.SceneUpdate``     G_S: edges, viewpoints visited
``/worker/components``    ``foxglove.SceneUpdate``     G_W, one colour per component
``/worker/route``         ``foxglove.SceneUpdate``     the validated route (a line), or the goal pairs left
                                                       unresolved (straight lines)
``/goals``                ``foxglove.SceneUpdate``     worker start and goals, from the ``MissionSpec``
``/status``               ``foxglove.Log``             each ``MissionStatus`` (errors at level error)
========================  ===========================  =======================================================

Each grid cell holds the map's value in the int8 field ``occupancy`` (-1 unknown, 0 free, 100 occupied, as in
``nav_msgs/OccupancyGrid``) and its colour in ``red``, ``green``, ``blue``, ``alpha`` (unknown clear, free light,
occupied dark), so the layout draws the three apart. A grid larger than :data:`scoutworker.sim.limits.MAX_GRID_CELLS`
is not drawn; a ``MissionSpec`` of another run starts the scene afresh.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np

from scoutworker.protocol.graphs import ScoutGraphMirror
from scoutworker.protocol.messages import (
    MapPatch,
    MapSnapshot,
    MissionSpec,
    MissionStatus,
    RouteStatus,
    ScoutGraph,
    ScoutScan,
    WorkerComponents,
)
from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN
from scoutworker.sim.limits import MAX_GRID_CELLS

__all__ = ["DRAWN", "FoxgloveScene", "TOPICS", "goal_points", "uniform_runs"]

#: Output topic -> Foxglove schema name.
TOPICS = {"/map": "foxglove.Grid", "/scan": "foxglove.LaserScan", "/tf": "foxglove.FrameTransform",
          "/scout/graph": "foxglove.SceneUpdate", "/worker/components": "foxglove.SceneUpdate",
          "/worker/route": "foxglove.SceneUpdate", "/goals": "foxglove.SceneUpdate", "/status": "foxglove.Log"}

#: The message types the scene draws (a ``MapSnapshot``, the mapper's answer to a late joiner, as a whole patch).
DRAWN = (MissionSpec, MapPatch, MapSnapshot, ScoutScan, ScoutGraph, WorkerComponents, RouteStatus, MissionStatus)

#: Cell colours (RGBA) of unknown, free and occupied cells.
_CELL_RGBA = {int(UNKNOWN): (128, 128, 128, 0), int(FREE): (235, 235, 235, 255), int(OCCUPIED): (30, 30, 30, 255)}

#: Component colours (RGB, tab10), cycled by label.
_PALETTE = ((0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16), (0.58, 0.4, 0.74),
            (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.5, 0.5, 0.5), (0.74, 0.74, 0.13), (0.09, 0.75, 0.81))


def foxglove_modules(what: str):
    """``(foxglove, foxglove.channels, foxglove.messages)``; one line naming the extra when it is left out."""
    try:
        import foxglove
        from foxglove import channels, messages
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(f"{what} needs foxglove-sdk: pip install 'scoutworker[foxglove]'",
                                  name="foxglove") from exc
    return foxglove, channels, messages


def uniform_runs(angles: np.ndarray) -> list[slice]:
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


def goal_points(spec: MissionSpec | None) -> np.ndarray | None:
    """Worker start, then the goals (rows 0..m, as the goal indices of the route status count them)."""
    if spec is None:
        return None
    try:
        start = np.asarray((spec.scenario.get("worker") or {}).get("start"), dtype=float)[:2]
        goals = np.asarray(spec.scenario.get("goals", []), dtype=float).reshape(-1, 2)
    except (TypeError, ValueError, IndexError):
        return None
    return np.vstack([start.reshape(1, 2), goals]) if start.size == 2 else None


class WholeMap:
    """The mapper's patches (and snapshots) gathered into the whole grid, and when to write it whole: at once for
    the first patch, then at most once per ``period_s`` of log time, and the last (:meth:`pending`). Patches of
    another grid, repeated versions and grids larger than any scenario may have are counted in ``skipped``."""

    def __init__(self, period_s: float):
        self.period_ns = period_s * 1e9
        self.skipped = 0
        self.reset()

    def reset(self) -> None:
        self.grid: np.ndarray | None = None
        self.geometry: tuple | None = None              # rows, cols, resolution [m], origin (x, y) [m]
        self._version = 0
        self._last_ns: int | None = None
        self.pending: int | None = None                 # log time of patches not yet written whole

    def add(self, t_ns: int, msg: MapPatch | MapSnapshot) -> bool:
        """Apply a patch (a snapshot as a whole patch); True when the whole map is due now (then :meth:`written`)."""
        if isinstance(msg, MapSnapshot):
            rows, cols = msg.cells.shape
            msg = MapPatch(mission=msg.mission, stamp_ns=msg.stamp_ns, run=msg.run, seq=0, version=msg.version,
                           row0=0, col0=0, cells=msg.cells, rows=rows, cols=cols, resolution_m=msg.resolution_m,
                           origin_xy_m=msg.origin_xy_m)
        shape = (msg.rows, msg.cols, float(msg.resolution_m), tuple(map(float, msg.origin_xy_m)))
        if msg.rows * msg.cols > MAX_GRID_CELLS:
            self.skipped += 1                           # more cells than any scenario may have
            return False
        if self.geometry is None:
            self.geometry, self.grid = shape, np.full((msg.rows, msg.cols), UNKNOWN, dtype=np.int8)
        if shape != self.geometry or msg.version <= self._version:
            self.skipped += 1                           # another grid, or a version already applied (a repeat)
            return False
        assert self.grid is not None
        self._version = msg.version
        h, w = msg.cells.shape
        self.grid[msg.row0:msg.row0 + h, msg.col0:msg.col0 + w] = msg.cells
        if self._last_ns is None or t_ns - self._last_ns >= self.period_ns:
            return True
        self.pending = int(t_ns)
        return False

    def due(self, now_ns: int) -> bool:
        """Patches wait and the period has passed since the last whole map."""
        return self.pending is not None and now_ns - (self._last_ns or 0) >= self.period_ns

    def written(self, t_ns: int) -> None:
        """The whole map was written at ``t_ns``."""
        self._last_ns, self.pending = int(t_ns), None


class FoxgloveScene:
    """Converts one mission's messages (:meth:`add`, with their log time) into Foxglove messages logged on the
    channels of ``context`` (an MCAP writer's, a WebSocket server's, or both) and of ``record_context`` if given.
    ``written`` counts per topic.

    The last message of each topic but the log is kept, and :meth:`replay` logs it again on ``context`` alone: a
    live server calls it when a client subscribes, so a viewer that connects mid-mission sees the goals, the
    graphs and the scout at once, as a ROS 2 subscriber of a transient-local topic would. The copy goes to every
    viewer of that topic (the SDK logs to a whole server, not to one client), which shows the same state again;
    a recording beside it, on ``record_context``, gets no copies. A lock keeps a copy from overtaking a newer
    message of its topic."""

    def __init__(self, context, *, map_period_s: float = 1.0, record_context=None):
        if not map_period_s >= 0.0 or not math.isfinite(map_period_s):
            raise ValueError(f"map period must be a finite number of seconds >= 0, got {map_period_s}")
        _, fc, self.fm = foxglove_modules("drawing for Foxglove")
        kinds = {"/map": fc.GridChannel, "/scan": fc.LaserScanChannel, "/tf": fc.FrameTransformChannel,
                 "/status": fc.LogChannel}
        self._chans = {topic: kinds.get(topic, fc.SceneUpdateChannel)(topic, context=context) for topic in TOPICS}
        self._recorded = ({topic: kinds.get(topic, fc.SceneUpdateChannel)(topic, context=record_context)
                           for topic in TOPICS} if record_context is not None else {})
        self._latest: dict[str, tuple[Any, int]] = {}
        self._lock = threading.Lock()                  # logging and replay, from the server's thread
        self.written = {topic: 0 for topic in TOPICS}
        self.map = WholeMap(map_period_s)
        self._pose_of: dict[int, np.ndarray] = {}
        self._graphs = ScoutGraphMirror()              # G_S from the planner's whole graphs and deltas
        self._goals: np.ndarray | None = None
        self._run: str | None = None
        lut = np.zeros((256, 4), dtype=np.uint8)
        for value, rgba in _CELL_RGBA.items():
            lut[value & 0xFF] = rgba
        self._lut = lut

    def _reset(self) -> None:
        """Forget the map and the graphs (a new run of the mission)."""
        with self._lock:
            self._latest = {}
        self.map.reset()
        self._pose_of = {}
        self._graphs = ScoutGraphMirror()

    # -- output --------------------------------------------------------------------------------------------------
    def _log(self, topic: str, msg: Any, t_ns: int) -> None:
        with self._lock:
            self._chans[topic].log(msg, log_time=int(t_ns))
            if topic != "/status":                  # a log line is an event, not a state to show late
                self._latest[topic] = (msg, int(t_ns))
        if self._recorded:
            self._recorded[topic].log(msg, log_time=int(t_ns))
        self.written[topic] += 1

    def replay(self, topic: str) -> bool:
        """Log the last message of ``topic`` again on ``context`` (not counted in ``written``); False when there
        is none (no message yet, the log, or a topic not drawn). Safe from another thread (a server's callback)."""
        with self._lock:
            latest = self._latest.get(topic)
            if latest is None:
                return False
            self._chans[topic].log(latest[0], log_time=latest[1])
        return True

    def _stamp(self, t_ns: int):
        return self.fm.Timestamp(int(t_ns) // 1_000_000_000, int(t_ns) % 1_000_000_000)

    def _color(self, rgb, a: float = 1.0):
        return self.fm.Color(r=rgb[0], g=rgb[1], b=rgb[2], a=a)

    def _at(self, x: float, y: float, z: float = 0.0):
        fm = self.fm
        return fm.Pose(position=fm.Vector3(x=float(x), y=float(y), z=z), orientation=fm.Quaternion(w=1.0))

    def _line(self, segments: np.ndarray, rgb, thickness: float, kind=None):
        """Line segments (k, 2, 2) [m] (a strip of points (k, 2) when ``kind`` says so)."""
        fm = self.fm
        return fm.LinePrimitive(type=kind if kind is not None else fm.LinePrimitiveLineType.LineList,
                                thickness=thickness, scale_invariant=True,
                                points=[fm.Point3(x=float(x), y=float(y), z=0.0)
                                        for x, y in np.asarray(segments).reshape(-1, 2)],
                                color=self._color(rgb))

    def _entity(self, t_ns: int, ident: str, **primitives):
        return self.fm.SceneEntity(timestamp=self._stamp(t_ns), frame_id="map", id=ident, **primitives)

    # -- input ---------------------------------------------------------------------------------------------------
    def add(self, t_ns: int, msg: Any) -> None:
        """Draw one message of the mission (other types are left alone); once a ``MissionSpec`` was seen, only
        messages of its run."""
        handler = self._HANDLERS.get(type(msg))
        if handler is None:
            return
        if not isinstance(msg, MissionSpec) and self._run is not None and getattr(msg, "run", "") != self._run:
            return
        handler(self, int(t_ns), msg)

    def tick(self, now_ns: int) -> None:
        """Write the whole map if patches wait and the period has passed (a live scene between patches)."""
        if self.map.due(now_ns):
            self._flush_map(now_ns)

    def finish(self) -> None:
        """Write the whole map once more if patches came since the last one."""
        if self.map.pending is not None:
            self._flush_map(self.map.pending)

    def _flush_map(self, t_ns: int) -> None:
        fm = self.fm
        assert self.map.grid is not None and self.map.geometry is not None
        rows, cols, res, (ox, oy) = self.map.geometry
        cells = np.empty((rows, cols, 5), dtype=np.uint8)
        cells[..., 0] = self.map.grid.view(np.uint8)
        cells[..., 1:] = self._lut[cells[..., 0]]
        kind = fm.PackedElementFieldNumericType
        fields = [fm.PackedElementField(name="occupancy", offset=0, type=kind.Int8)]
        fields += [fm.PackedElementField(name=name, offset=k, type=kind.Uint8)
                   for k, name in enumerate(("red", "green", "blue", "alpha"), start=1)]
        self._log("/map", fm.Grid(timestamp=self._stamp(t_ns), frame_id="map",
                                  pose=fm.Pose(position=fm.Vector3(x=ox, y=oy, z=0.0),
                                               orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                                  column_count=cols, cell_size=fm.Vector2(x=res, y=res), row_stride=5 * cols,
                                  cell_stride=5, fields=fields, data=cells.tobytes()), t_ns)
        self.map.written(t_ns)

    def _on_spec(self, t_ns: int, spec: MissionSpec) -> None:
        fm = self.fm
        if self._run is not None and spec.run != self._run:
            self._reset()
        self._run = spec.run
        self._goals = pts = goal_points(spec)
        if pts is None:
            return
        self._log("/goals", fm.SceneUpdate(entities=[self._entity(
            t_ns, "goals",
            cubes=[fm.CubePrimitive(pose=self._at(*pts[0]), size=fm.Vector3(x=0.6, y=0.6, z=0.6),
                                    color=self._color((0.87, 0.6, 0.0)))],
            spheres=[fm.SpherePrimitive(pose=self._at(x, y), size=fm.Vector3(x=0.8, y=0.8, z=0.8),
                                        color=self._color((1.0, 1.0, 1.0))) for x, y in pts[1:]],
            texts=[fm.TextPrimitive(pose=self._at(x, y, 1.0), billboard=True, font_size=14.0, scale_invariant=True,
                                    color=self._color((0.0, 0.0, 0.0)), text=str(k))
                   for k, (x, y) in enumerate(pts[1:], start=1)])]), t_ns)

    def _on_patch(self, t_ns: int, msg: MapPatch | MapSnapshot) -> None:
        if self.map.add(t_ns, msg):
            self._flush_map(t_ns)

    def _on_scan(self, t_ns: int, msg: ScoutScan) -> None:
        fm = self.fm
        x, y, yaw = (float(v) for v in msg.pose)
        self._log("/tf", fm.FrameTransform(timestamp=self._stamp(t_ns), parent_frame_id="map",
                                           child_frame_id="base_link", translation=fm.Vector3(x=x, y=y, z=0.0),
                                           rotation=fm.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                                  w=math.cos(yaw / 2))), t_ns)
        dx, dy, dyaw = (float(v) for v in msg.sensor_offset)                  # the laser's mount on the base
        angles = np.asarray(msg.angles_rad, dtype=float) - yaw - dyaw         # the bridge gives them in map
        ranges = np.asarray(msg.ranges_m, dtype=float)
        for run in uniform_runs(angles) if angles.size else []:
            a = angles[run]
            self._log("/scan", fm.LaserScan(timestamp=self._stamp(t_ns), frame_id="base_link",
                                            pose=fm.Pose(position=fm.Vector3(x=dx, y=dy, z=0.0),
                                                         orientation=fm.Quaternion(x=0.0, y=0.0, z=math.sin(dyaw / 2),
                                                                                   w=math.cos(dyaw / 2))),
                                            start_angle=float(a[0]), end_angle=float(a[-1]),
                                            ranges=ranges[run].tolist()), t_ns)

    def _on_graph(self, t_ns: int, delta: ScoutGraph) -> None:
        msg = self._graphs.apply(delta)
        if msg is None:
            return                                     # a delta on a graph not seen: drawn from the next whole one
        fm = self.fm
        poses = np.asarray(msg.poses, dtype=float)[:, :2]
        ids = np.asarray(msg.node_ids, dtype=np.int64)
        self._pose_of = dict(zip(ids.tolist(), poses))
        # each edge end as a row of poses; edges naming an id the graph does not hold are left out
        order = np.argsort(ids, kind="stable")
        ends = np.asarray(msg.edges, dtype=np.int64).reshape(-1, 2)
        at = np.searchsorted(ids[order], ends).clip(0, max(ids.size - 1, 0))
        held = (ids[order][at] == ends).all(axis=1) if ids.size else np.zeros(len(ends), dtype=bool)
        edges = order[at[held]] if ids.size else np.zeros((0, 2), dtype=np.int64)
        visited = poses[np.asarray(msg.visited, dtype=bool)]
        self._log("/scout/graph", fm.SceneUpdate(entities=[self._entity(
            t_ns, "scout_graph", lines=[self._line(poses[edges], (0.55, 0.58, 0.64), 1.0)],
            spheres=[fm.SpherePrimitive(pose=self._at(px, py), size=fm.Vector3(x=0.25, y=0.25, z=0.25),
                                        color=self._color((0.12, 0.47, 0.71))) for px, py in visited])]), t_ns)

    def _vertex(self, node: int) -> np.ndarray | None:
        """Position of a worker vertex: a scout graph node, or goal ``-1 - node`` (worker start = goal 0)."""
        if node >= 0:
            return self._pose_of.get(node)
        k = -1 - node
        return self._goals[k] if self._goals is not None and k < len(self._goals) else None

    def _on_components(self, t_ns: int, msg: WorkerComponents) -> None:
        fm = self.fm
        label_of = dict(zip(np.asarray(msg.node_ids).tolist(), np.asarray(msg.labels).tolist()))
        label_of.update({-1 - k: int(lab) for k, lab in enumerate(np.asarray(msg.goal_labels).tolist())})
        by_label: dict[int, list] = {}
        for u, v in np.asarray(msg.edges).tolist():
            a, b = self._vertex(u), self._vertex(v)
            if a is None or b is None:
                continue
            by_label.setdefault(int(label_of.get(u, label_of.get(v, -1))), []).append((a, b))
        entities = [self._entity(t_ns, f"component_{lab}",
                                 lines=[self._line(np.array(segs, dtype=float), _PALETTE[lab % len(_PALETTE)], 3.0)])
                    for lab, segs in sorted(by_label.items())]
        self._log("/worker/components", fm.SceneUpdate(
            deletions=[fm.SceneEntityDeletion(timestamp=self._stamp(t_ns), type=fm.SceneEntityDeletionType.All)],
            entities=entities), t_ns)

    def _on_route(self, t_ns: int, msg: RouteStatus) -> None:
        fm = self.fm
        if msg.status == "validated" and len(msg.route) >= 2:
            drawn = self._line(np.asarray(msg.route, dtype=float), (0.84, 0.1, 0.37), 5.0,
                               kind=fm.LinePrimitiveLineType.LineStrip)
        else:
            goals = self._goals
            pairs = [(goals[a], goals[b]) for a, b in np.asarray(msg.unresolved).reshape(-1, 2).tolist()
                     if goals is not None and 0 <= min(a, b) and max(a, b) < len(goals)]
            drawn = self._line(np.array(pairs, dtype=float).reshape(-1, 2, 2), (0.3, 0.3, 0.3), 2.0)
        self._log("/worker/route", fm.SceneUpdate(entities=[self._entity(t_ns, "route", lines=[drawn])]), t_ns)

    def _on_status(self, t_ns: int, msg: MissionStatus) -> None:
        fm = self.fm
        level = fm.LogLevel.Error if msg.state == "failed" else fm.LogLevel.Info
        text = (f"{msg.state}: iteration {msg.iterations}, phase {msg.phase}, scout {msg.scout_distance_m:.1f} m, "
                f"coverage {msg.coverage:.2f}" + (f", {msg.reason}" if msg.reason else "")
                + (f": {msg.error_msg}" if msg.error_msg else ""))
        self._log("/status", fm.Log(timestamp=self._stamp(t_ns), level=level, message=text, name="planner"), t_ns)

    _HANDLERS = {MissionSpec: _on_spec, MapPatch: _on_patch, MapSnapshot: _on_patch, ScoutScan: _on_scan,
                 ScoutGraph: _on_graph,
                 WorkerComponents: _on_components, RouteStatus: _on_route, MissionStatus: _on_status}
