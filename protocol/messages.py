"""Message types that cross the wire: frozen dataclasses with versioned type tags and array schemas.

Every message carries ``mission`` (the mission name), ``stamp_ns`` (sender's wall clock,
``time.time_ns()``, integer nanoseconds since the Unix epoch) and ``run`` (the run id of the MissionSpec it
belongs to: every launch of a mission name is a run of its own, and a service drops what another run sends;
``""`` when the mission was given none), then its own fields. All fields are
keyword-only. Lengths are metres, angles radians, poses ``(x_m, y_m, yaw_rad)`` in the map frame
(REP-103).

Array fields are declared in the per-class ``ARRAYS`` schema as ``{name: (dtype, ndim)}`` and, for
2-D arrays of fixed width, ``ARRAY_COLUMNS = {name: columns}``. The constructor accepts any
array-like and casts it to the declared dtype when no value changes (float64 -> float32 and
int -> float are allowed, float -> int never; an integer cast must not overflow). Empty inputs
(``[]``) are reshaped to ``(0, columns)``. Stored arrays are read-only views; they are not copied,
so do not mutate the array you passed in.

A class's ``EXTENSIONS`` (``{name: value}``) are fields added to a version after it was first released: each
takes ``value`` when absent, is sent only when it holds another value, and a payload without it decodes. A
message that leaves them at those values is the same payload as before they existed, so a peer of the same
version that predates them reads it; one that sets them (a streaming robot's scans) is refused by such a peer
as carrying an unexpected field, and dropped there.

Equality (``==``, :func:`messages_equal`) compares arrays by dtype, shape and value (NaN equals
NaN). Messages are not hashable.
"""

from __future__ import annotations

import math
import secrets
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

import numpy as np

from scoutworker.protocol.fields import NORMALISERS, FieldSpec, fail, message_fields, messages_equal
from scoutworker.recon.cells import FREE, OCCUPIED, UNKNOWN

__all__ = [
    "Message", "MissionSpec", "ScoutScan", "MapPatch", "MapSnapshot", "ScoutGoal", "ScoutGraph",
    "WorkerComponents", "RouteStatus", "MissionStatus", "NodeState", "MESSAGE_TYPES", "FieldSpec",
    "message_fields", "messages_equal", "OCCUPANCY_VALUES", "LEGACY_TYPES", "new_run_id", "PROTOCOL_VERSION",
]

#: The version of the wire protocol this build speaks: every type tag ends in it (``sw.ScoutScan/2``), and each
#: service announces it when it comes up (:meth:`scoutworker.protocol.keys.MissionKeys.protocol`), so that robot and
#: base running different releases are told apart before a mission, not by the messages it drops.
PROTOCOL_VERSION = 2

#: Ternary occupancy values of map cells: unknown, free, occupied (as in nav_msgs/OccupancyGrid; the core's).
OCCUPANCY_VALUES = (int(UNKNOWN), int(FREE), int(OCCUPIED))

_message = dataclass(frozen=True, eq=False, kw_only=True)


@_message
class Message:
    """Base of all wire messages: ``mission`` name, sender ``stamp_ns`` (ns since epoch) and ``run`` id."""

    TYPE: ClassVar[str] = ""
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {}
    ARRAY_COLUMNS: ClassVar[Mapping[str, int]] = {}
    EXTENSIONS: ClassVar[Mapping[str, Any]] = {}

    mission: str
    stamp_ns: int
    run: str = ""

    def __post_init__(self) -> None:
        for spec in message_fields(type(self)):
            value = NORMALISERS[spec.kind](self, spec, getattr(self, spec.name))
            object.__setattr__(self, spec.name, value)
        self._require("mission", self.mission != "", "must be non-empty")
        self._require("stamp_ns", self.stamp_ns >= 0, f"must be >= 0, got {self.stamp_ns}")
        self._validate()

    def _validate(self) -> None:
        """Check cross-field invariants; subclasses override."""

    def _require(self, field: str, ok: bool, reason: str) -> None:
        if not ok:
            fail(self, field, reason)

    def _non_negative(self, *fields: str) -> None:
        for name in fields:
            value = getattr(self, name)
            self._require(name, value >= 0, f"must be >= 0, got {value}")  # False for NaN

    def _positive(self, *fields: str) -> None:
        for name in fields:
            value = getattr(self, name)
            self._require(name, 0 < value < math.inf, f"must be finite and > 0, got {value}")

    def _finite(self, *fields: str) -> None:
        for name in fields:
            value = getattr(self, name)
            ok = bool(np.isfinite(value).all()) if isinstance(value, np.ndarray) \
                else math.isfinite(value)
            self._require(name, ok, "must be finite")

    def _one_of(self, field: str, allowed: tuple) -> None:
        value = getattr(self, field)
        self._require(field, value in allowed, f"must be one of {allowed}, got {value!r}")

    def _same_length(self, ref: str, *fields: str) -> None:
        n = len(getattr(self, ref))
        for name in fields:
            m = len(getattr(self, name))
            self._require(name, m == n, f"length {m} does not match {ref} length {n}")

    def _ternary(self, field: str) -> None:
        cells = getattr(self, field)
        ok = bool(np.isin(cells, OCCUPANCY_VALUES).all())
        self._require(field, ok, f"values must be in {OCCUPANCY_VALUES} (unknown/free/occupied)")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Message):
            return NotImplemented
        return messages_equal(self, other)

    __hash__ = None  # type: ignore[assignment]  # arrays make value hashing meaningless


@_message
class MissionSpec(Message):
    """The mission: scenario (plain dict, checked by the scenario loader), method and seed. Its ``run`` names this
    run of the mission (:func:`new_run_id`); every message the services make for it carries the same."""

    TYPE: ClassVar[str] = f"sw.MissionSpec/{PROTOCOL_VERSION}"

    seed: int
    method: str
    scout_start_index: int
    scenario: dict[str, Any]

    def _validate(self) -> None:
        self._non_negative("seed", "scout_start_index")
        self._require("method", self.method != "", "must be non-empty")


@_message
class ScoutScan(Message):
    """One lidar scan of iteration ``seq`` taken at ``pose``; ``inf`` range = no return.

    In lock-step (the default) every scan is taken where the scout ended the motion toward goal ``seq - 1`` (or
    at its start, ``seq`` 0). A streaming robot scans at its own rate while it drives: ``frame`` counts its scans
    (0, 1, 2, ... in the run; -1 in lock-step) and ``arrived`` is false for a scan taken on the way, or while it
    waits for its next goal, and true for the one scan of iteration ``seq`` the planner decides on. A sensor
    mounted off the scout's base has its pose there in ``sensor_offset`` (x, y, yaw in the base frame, where
    ``pose`` is the base's): the beams start at ``pose`` composed with it.
    """

    TYPE: ClassVar[str] = f"sw.ScoutScan/{PROTOCOL_VERSION}"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {
        "angles_rad": ("float32", 1), "ranges_m": ("float32", 1)}
    EXTENSIONS: ClassVar[Mapping[str, Any]] = {"frame": -1, "arrived": True, "sensor_offset": (0.0, 0.0, 0.0)}

    seq: int
    pose: tuple[float, float, float]
    angles_rad: np.ndarray
    ranges_m: np.ndarray
    range_max_m: float
    scout_distance_m: float
    motion_ok: bool
    error: str
    frame: int = -1
    arrived: bool = True
    sensor_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def mark(self) -> int:
        """The scan's place in the robot's sequence: ``frame`` when streaming, else ``seq``."""
        return self.frame if self.frame >= 0 else self.seq

    @property
    def sensor_pose(self) -> tuple[float, float, float]:
        """Where the beams start: ``pose`` composed with ``sensor_offset``."""
        x, y, yaw = self.pose
        dx, dy, dyaw = self.sensor_offset
        c, s = math.cos(yaw), math.sin(yaw)
        return x + c * dx - s * dy, y + s * dx + c * dy, yaw + dyaw

    def _validate(self) -> None:
        self._non_negative("seq", "scout_distance_m")
        self._require("frame", self.frame >= -1, f"must be >= -1, got {self.frame}")
        self._finite("angles_rad", "scout_distance_m")
        self._positive("range_max_m")
        self._same_length("angles_rad", "ranges_m")
        self._require("ranges_m", bool((self.ranges_m >= 0).all()), "must be >= 0 or inf")


@_message
class MapPatch(Message):
    """The window ``[row0:row0+h, col0:col0+w]`` of the ternary grid that scan ``seq`` changed (scan ``frame`` of a
    streaming robot; -1 in lock-step)."""

    TYPE: ClassVar[str] = f"sw.MapPatch/{PROTOCOL_VERSION}"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {"cells": ("int8", 2)}
    EXTENSIONS: ClassVar[Mapping[str, Any]] = {"frame": -1}

    seq: int
    version: int
    row0: int
    col0: int
    cells: np.ndarray
    rows: int
    cols: int
    resolution_m: float
    origin_xy_m: tuple[float, float]
    frame: int = -1

    @property
    def mark(self) -> int:
        """The place in the robot's sequence of the scan this patch integrates (:attr:`ScoutScan.mark`)."""
        return self.frame if self.frame >= 0 else self.seq

    def _validate(self) -> None:
        self._non_negative("seq", "version", "row0", "col0")
        self._require("frame", self.frame >= -1, f"must be >= -1, got {self.frame}")
        self._positive("rows", "cols", "resolution_m")
        h, w = self.cells.shape
        self._require("cells", self.row0 + h <= self.rows and self.col0 + w <= self.cols,
                      f"window at ({self.row0}, {self.col0}) of shape {self.cells.shape} "
                      f"exceeds grid shape ({self.rows}, {self.cols})")
        self._ternary("cells")


@_message
class MapSnapshot(Message):
    """The whole ternary grid at map ``version``; row 0 is the bottom row (y = origin y)."""

    TYPE: ClassVar[str] = f"sw.MapSnapshot/{PROTOCOL_VERSION}"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {"cells": ("int8", 2)}

    version: int
    cells: np.ndarray
    resolution_m: float
    origin_xy_m: tuple[float, float]

    def _validate(self) -> None:
        self._non_negative("version")
        self._positive("resolution_m")
        self._ternary("cells")


@_message
class ScoutGoal(Message):
    """The planner's answer to scan ``seq``: drive ``path`` (n, 3) poses to ``node_id``."""

    TYPE: ClassVar[str] = f"sw.ScoutGoal/{PROTOCOL_VERSION}"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {"path": ("float64", 2)}
    ARRAY_COLUMNS: ClassVar[Mapping[str, int]] = {"path": 3}

    seq: int
    node_id: int
    path: np.ndarray

    def _validate(self) -> None:
        self._non_negative("seq")
        self._finite("path")


@_message
class ScoutGraph(Message):
    """The scout graph G_S after iteration ``seq``; ``request`` asks the validator for work.

    G_S only grows: nodes get ids 0, 1, 2, ... in the order they are added, edges rows in the order they are
    added, and a node's ``visited`` only turns true. So the planner sends it as **versioned deltas**: ``version``
    counts the graph messages of one planner run (1, 2, ...) and ``base_version`` names the message a delta
    applies on. A **whole graph** (``base_version`` 0) carries every node (ids ``0..n-1``) and every edge. A
    **delta** carries the nodes added since ``base_version`` (ids ``base_nodes..``), the older nodes whose
    ``visited`` changed, and the edges added since (rows ``base_edges..``); its edges may name any node up to its
    last. ``gains`` are those of the nodes a message carries, at iteration ``seq`` (so a receiver's gain of an
    older node is the one it had when last carried: the gains are for viewers; no service reads them). A receiver keeps
    the graph with :class:`~scoutworker.protocol.graphs.ScoutGraphMirror`; one that misses a delta (a late joiner,
    a restart, a lost message) asks the planner's queryable ``scout/graph/snapshot`` for the whole graph. A
    message without the four fields (``version`` 0, as before they existed) is a whole graph.
    """

    TYPE: ClassVar[str] = f"sw.ScoutGraph/{PROTOCOL_VERSION}"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {
        "node_ids": ("int64", 1), "poses": ("float64", 2), "visited": ("bool", 1),
        "gains": ("float64", 1), "edges": ("int64", 2)}
    ARRAY_COLUMNS: ClassVar[Mapping[str, int]] = {"poses": 3, "edges": 2}
    EXTENSIONS: ClassVar[Mapping[str, Any]] = {"version": 0, "base_version": 0, "base_nodes": 0, "base_edges": 0}
    REQUESTS: ClassVar[tuple[str, ...]] = ("", "components", "thorough", "final")

    seq: int
    map_version: int
    phase: int
    node_ids: np.ndarray
    poses: np.ndarray
    visited: np.ndarray
    gains: np.ndarray
    edges: np.ndarray
    request: str
    scout_pose: tuple[float, float, float]
    version: int = 0
    base_version: int = 0
    base_nodes: int = 0
    base_edges: int = 0

    @property
    def whole(self) -> bool:
        """Whether this message is the whole graph (not a delta on an earlier one)."""
        return self.base_version == 0

    @property
    def node_count(self) -> int:
        """|V_S| of the graph this message brings its receiver to."""
        if self.whole:
            return len(self.node_ids)
        return max(self.base_nodes, int(self.node_ids[-1]) + 1 if len(self.node_ids) else 0)

    def _validate(self) -> None:
        self._non_negative("seq", "map_version", "version", "base_version", "base_nodes", "base_edges")
        self._one_of("phase", (1, 2))
        self._one_of("request", self.REQUESTS)
        self._same_length("node_ids", "poses", "visited", "gains")
        self._finite("poses")
        ids = self.node_ids
        if self.whole:
            self._require("base_nodes", self.base_nodes == 0 and self.base_edges == 0,
                          "a whole graph (base_version 0) has base_nodes and base_edges 0")
            if self.version > 0 and bool((ids == np.arange(len(ids))).all()):
                # ids 0..n-1 (so unique): an unknown id is one outside that range, found without a hash of the ids
                outside = self.edges[(self.edges < 0) | (self.edges >= len(ids))]
                self._require("edges", outside.size == 0, f"refer to unknown node ids {np.unique(outside)[:5]}")
                return
            self._require("node_ids", len(np.unique(ids)) == len(ids), "ids must be unique")
            if self.version > 0:
                self._require("node_ids", bool((ids == np.arange(len(ids))).all()),
                              "a versioned whole graph has ids 0..n-1 in order")
            unknown = np.setdiff1d(self.edges, ids)
            self._require("edges", unknown.size == 0, f"refer to unknown node ids {unknown[:5]}")
            return
        self._require("version", self.version > self.base_version,
                      f"a delta's version must exceed its base_version {self.base_version}, got {self.version}")
        self._require("node_ids", bool((ids >= 0).all() and (np.diff(ids) > 0).all()),
                      "a delta's ids must be >= 0 and increasing")
        added = ids[ids >= self.base_nodes]
        self._require("node_ids", bool((added == np.arange(self.base_nodes, self.base_nodes + len(added))).all()),
                      f"a delta's new ids must run on from base_nodes {self.base_nodes} without a gap")
        n = self.node_count
        bad = self.edges[(self.edges < 0) | (self.edges >= n)]
        self._require("edges", bad.size == 0, f"refer to node ids outside [0, {n}): {bad[:5]}")


@_message
class WorkerComponents(Message):
    """Components of the worker graph G_W; goal vertex i has id ``-1 - i`` in ``edges``."""

    TYPE: ClassVar[str] = f"sw.WorkerComponents/{PROTOCOL_VERSION}"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {
        "node_ids": ("int64", 1), "labels": ("int64", 1), "goal_labels": ("int64", 1),
        "edges": ("int64", 2)}
    ARRAY_COLUMNS: ClassVar[Mapping[str, int]] = {"edges": 2}
    #: ``request``: the scout graph's request this answers when it was ``thorough`` ("" for ``components`` and
    #: ``final``), so that a late answer to an iteration's cheap request is not taken for its thorough one
    EXTENSIONS: ClassVar[Mapping[str, Any]] = {"request": ""}
    ANSWERS: ClassVar[tuple[str, ...]] = ("", "thorough")

    seq: int
    map_version: int
    node_ids: np.ndarray
    labels: np.ndarray
    goal_labels: np.ndarray
    edges: np.ndarray
    bridges: int
    all_connected: bool
    request: str = ""

    def _validate(self) -> None:
        self._non_negative("seq", "map_version", "bridges")
        self._one_of("request", self.ANSWERS)
        self._same_length("node_ids", "labels")
        self._require("goal_labels", bool((self.goal_labels >= -1).all()), "must be >= -1")
        ids = self.edges.ravel()
        bad = np.setdiff1d(ids[ids >= 0], self.node_ids)
        self._require("edges", bad.size == 0, f"refer to unknown node ids {bad[:5]}")
        low = -len(self.goal_labels)
        self._require("edges", bool((ids >= low).all()),
                      f"goal vertex ids must be in [{low}, -1] for {-low} goals")


@_message
class RouteStatus(Message):
    """The worker route through every goal (``validated``) or the goal pairs still unresolved."""

    TYPE: ClassVar[str] = f"sw.RouteStatus/{PROTOCOL_VERSION}"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {
        "route": ("float64", 2), "goal_indices_on_route": ("int64", 1),
        "unresolved": ("int64", 2)}
    ARRAY_COLUMNS: ClassVar[Mapping[str, int]] = {"route": 2, "unresolved": 2}
    STATUSES: ClassVar[tuple[str, ...]] = ("validated", "unresolved", "pending")

    seq: int
    status: str
    route: np.ndarray
    route_length_m: float
    goal_indices_on_route: np.ndarray
    unresolved: np.ndarray
    final: bool

    def _validate(self) -> None:
        self._non_negative("seq", "route_length_m")
        self._one_of("status", self.STATUSES)
        self._finite("route")
        idx = self.goal_indices_on_route
        self._require("goal_indices_on_route", bool(((idx >= 0) & (idx < len(self.route))).all()),
                      f"must index the {len(self.route)} route points")
        if self.status == "validated":
            self._require("route", len(self.route) > 0, "must be non-empty when validated")
            self._require("unresolved", len(self.unresolved) == 0,
                          "must be empty when validated")


@_message
class MissionStatus(Message):
    """Mission progress: phase, coverage in [0, 1], scout travel (m) and decision time (ms)."""

    TYPE: ClassVar[str] = f"sw.MissionStatus/{PROTOCOL_VERSION}"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {"scout_path": ("float64", 2)}
    ARRAY_COLUMNS: ClassVar[Mapping[str, int]] = {"scout_path": 2}
    STATES: ClassVar[tuple[str, ...]] = ("running", "finished", "failed")

    seq: int
    phase: int
    state: str
    reason: str
    error_code: int
    error_msg: str
    coverage: float
    scout_distance_m: float
    phase1_distance_m: float
    iterations: int
    decision_ms: float
    scout_path: np.ndarray

    def _validate(self) -> None:
        self._non_negative("seq", "phase", "scout_distance_m", "phase1_distance_m",
                           "iterations", "decision_ms")
        self._one_of("state", self.STATES)
        self._require("coverage", 0.0 <= self.coverage <= 1.0,
                      f"must be in [0, 1], got {self.coverage}")
        self._finite("scout_distance_m", "phase1_distance_m", "decision_ms", "scout_path")


@_message
class NodeState(Message):
    """A service's state for the mission, like a ROS 2 lifecycle transition: ``active`` once it has built
    everything the mission needs (maps, masks, models), ``waiting`` from the bridge while it holds the first scan
    until the services it needs are active. Every active service answers a ``waiting`` by publishing its state
    again, so a bridge that starts late still learns who is up."""

    TYPE: ClassVar[str] = f"sw.NodeState/{PROTOCOL_VERSION}"
    STATES: ClassVar[tuple[str, ...]] = ("waiting", "active")

    service: str
    state: str

    def _validate(self) -> None:
        self._require("service", self.service != "", "must be non-empty")
        self._one_of("state", self.STATES)


#: Type tag -> message class, for every message defined here.
MESSAGE_TYPES: dict[str, type[Message]] = {
    cls.TYPE: cls for cls in (MissionSpec, ScoutScan, MapPatch, MapSnapshot, ScoutGoal,
                              ScoutGraph, WorkerComponents, RouteStatus, MissionStatus, NodeState)}

#: Tags of the first protocol version -> message class. Version 1 had no ``run``; its payloads (recordings,
#: journals made before version 2) decode with ``run=""``, and nothing is sent in it any more.
LEGACY_TYPES: dict[str, type[Message]] = {cls.TYPE.rpartition("/")[0] + "/1": cls
                                          for cls in MESSAGE_TYPES.values()}


def new_run_id() -> str:
    """A new run id: 16 random hex digits, unique among the runs of a mission name."""
    return secrets.token_hex(8)
