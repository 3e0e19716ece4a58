"""Message types that cross the wire: frozen dataclasses with versioned type tags and array schemas.

Every message carries ``mission`` (the mission name) and ``stamp_ns`` (sender's wall clock,
``time.time_ns()``, integer nanoseconds since the Unix epoch), then its own fields. All fields are
keyword-only. Lengths are metres, angles radians, poses ``(x_m, y_m, yaw_rad)`` in the map frame
(REP-103).

Array fields are declared in the per-class ``ARRAYS`` schema as ``{name: (dtype, ndim)}`` and, for
2-D arrays of fixed width, ``ARRAY_COLUMNS = {name: columns}``. The constructor accepts any
array-like and casts it to the declared dtype when no value changes (float64 -> float32 and
int -> float are allowed, float -> int never; an integer cast must not overflow). Empty inputs
(``[]``) are reshaped to ``(0, columns)``. Stored arrays are read-only views; they are not copied,
so do not mutate the array you passed in.

Equality (``==``, :func:`messages_equal`) compares arrays by dtype, shape and value (NaN equals
NaN). Messages are not hashable.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping, NamedTuple

import numpy as np

from protocol.errors import FieldError

__all__ = [
    "Message", "MissionSpec", "ScoutScan", "MapPatch", "MapSnapshot", "ScoutGoal", "ScoutGraph",
    "WorkerComponents", "RouteStatus", "MissionStatus", "NodeState", "MESSAGE_TYPES", "FieldSpec",
    "message_fields", "messages_equal", "OCCUPANCY_VALUES",
]

#: Ternary occupancy values of map cells: unknown, free, occupied (as in nav_msgs/OccupancyGrid).
OCCUPANCY_VALUES = (-1, 0, 100)

_message = dataclass(frozen=True, eq=False, kw_only=True)


class FieldSpec(NamedTuple):
    """Wire schema of one message field.

    ``kind`` is one of ``"int" "float" "str" "bool" "dict" "tuple" "array"``; ``length`` is the
    tuple length (``"tuple"`` only); ``dtype``/``ndim``/``columns`` describe arrays.
    """

    name: str
    kind: str
    length: int | None = None
    dtype: str | None = None
    ndim: int | None = None
    columns: int | None = None


_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1
_SCALAR_KINDS = {int: "int", float: "float", str: "str", bool: "bool"}


@functools.cache
def message_fields(cls: type) -> tuple[FieldSpec, ...]:
    """Return the wire schema of message class ``cls``, in declaration order."""
    hints = typing.get_type_hints(cls)
    specs = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        origin = typing.get_origin(hint)
        if hint in _SCALAR_KINDS:
            specs.append(FieldSpec(f.name, _SCALAR_KINDS[hint]))
        elif hint is dict or origin is dict:
            specs.append(FieldSpec(f.name, "dict"))
        elif origin is tuple:
            specs.append(FieldSpec(f.name, "tuple", length=len(typing.get_args(hint))))
        elif hint is np.ndarray:
            dtype, ndim = cls.ARRAYS[f.name]
            specs.append(FieldSpec(f.name, "array", dtype=dtype, ndim=ndim,
                                   columns=cls.ARRAY_COLUMNS.get(f.name)))
        else:  # a programming error in this module, caught by the tests
            raise TypeError(f"{cls.__name__}.{f.name}: unsupported field type {hint!r}")
    return tuple(specs)


def _fail(msg: Message, field: str, reason: str) -> typing.NoReturn:
    raise FieldError(type(msg).__name__, field, reason)


def _kind_name(value: Any) -> str:
    return "None" if value is None else type(value).__name__


_BOOLS = (bool, np.bool_)
# kind -> (accepted Python/numpy types, converter); bools are never accepted as numbers.
_SCALARS = {"int": ((int, np.integer), int),
            "float": ((int, float, np.integer, np.floating), float),
            "str": ((str,), str), "bool": (_BOOLS, bool)}


def _as_scalar(msg: Message, spec: FieldSpec, value: Any) -> Any:
    accepted, convert = _SCALARS[spec.kind]
    if not isinstance(value, accepted) or (spec.kind != "bool" and isinstance(value, _BOOLS)):
        _fail(msg, spec.name, f"expected {spec.kind}, got {_kind_name(value)}")
    value = convert(value)
    if spec.kind == "int" and not _INT64_MIN <= value <= _INT64_MAX:
        _fail(msg, spec.name, f"{value} does not fit in int64")
    return value


def _as_tuple(msg: Message, spec: FieldSpec, value: Any) -> tuple[float, ...]:
    if isinstance(value, np.ndarray):
        value = value.tolist() if value.ndim == 1 else value
    if not isinstance(value, (tuple, list)):
        _fail(msg, spec.name, f"expected {spec.length} floats, got {_kind_name(value)}")
    if len(value) != spec.length:
        _fail(msg, spec.name, f"expected {spec.length} floats, got length {len(value)}")
    out = tuple(_as_scalar(msg, spec._replace(kind="float"), v) for v in value)
    if not all(math.isfinite(v) for v in out):
        _fail(msg, spec.name, f"must be finite, got {out}")
    return out


def _plain(msg: Message, field: str, value: Any, path: str) -> Any:
    """Deep-copy ``value`` as plain msgpack-able data (tuples become lists)."""
    if isinstance(value, int) and not isinstance(value, bool) and not (
            _INT64_MIN <= value <= _INT64_MAX):
        _fail(msg, field, f"int at {path or 'top level'} does not fit in int64")
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_plain(msg, field, v, f"{path}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                _fail(msg, field, f"key {k!r} at {path or 'top level'} is not a str")
            out[k] = _plain(msg, field, v, f"{path}.{k}" if path else k)
        return out
    _fail(msg, field, f"value at {path or 'top level'} has unsupported type {_kind_name(value)} "
                      "(plain str/int/float/bool/None/list/dict only)")


def _as_dict(msg: Message, spec: FieldSpec, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        _fail(msg, spec.name, f"expected dict, got {_kind_name(value)}")
    return _plain(msg, spec.name, value, "")


def _as_array(msg: Message, spec: FieldSpec, value: Any) -> np.ndarray:
    target = np.dtype(spec.dtype)
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        _fail(msg, spec.name, f"not array-like: {exc}")
    if arr.size == 0 and arr.ndim != spec.ndim:
        arr = arr.reshape((0,) * spec.ndim if spec.columns is None else (0, spec.columns))
    if arr.dtype != target:
        src = arr.dtype
        if arr.size == 0:
            arr = arr.astype(target)
        elif target.kind == "f" and src.kind in "biuf":
            arr = arr.astype(target)
        elif target.kind in "iu" and src.kind in "biu":
            cast = arr.astype(target)
            if not np.array_equal(cast, arr):
                _fail(msg, spec.name, f"values do not fit in {spec.dtype}")
            arr = cast
        else:
            _fail(msg, spec.name, f"expected ndarray {spec.dtype} {spec.ndim}-D, "
                                  f"got {src.name} {arr.ndim}-D")
    if arr.ndim != spec.ndim:
        _fail(msg, spec.name, f"expected ndarray {spec.dtype} {spec.ndim}-D, "
                              f"got {arr.dtype.name} {arr.ndim}-D")
    if spec.columns is not None and arr.shape[1] != spec.columns:
        _fail(msg, spec.name, f"expected shape (n, {spec.columns}), got {arr.shape}")
    view = arr.view()
    view.flags.writeable = False
    return view


_NORMALISERS = {"int": _as_scalar, "float": _as_scalar, "str": _as_scalar, "bool": _as_scalar,
                "tuple": _as_tuple, "dict": _as_dict, "array": _as_array}


def _floats_equal(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def messages_equal(a: Message, b: Message) -> bool:
    """Return True when ``a`` and ``b`` are the same message type with equal fields.

    Arrays compare by dtype, shape and value, with NaN equal to NaN; so do floats.
    """
    if type(a) is not type(b):
        return False
    for spec in message_fields(type(a)):
        x, y = getattr(a, spec.name), getattr(b, spec.name)
        if spec.kind == "array":
            if x.dtype != y.dtype or x.shape != y.shape or not np.array_equal(
                    x, y, equal_nan=x.dtype.kind == "f"):
                return False
        elif spec.kind == "float":
            if not _floats_equal(x, y):
                return False
        elif x != y:
            return False
    return True


@_message
class Message:
    """Base of all wire messages: ``mission`` name and sender ``stamp_ns`` (ns since epoch)."""

    TYPE: ClassVar[str] = ""
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {}
    ARRAY_COLUMNS: ClassVar[Mapping[str, int]] = {}

    mission: str
    stamp_ns: int

    def __post_init__(self) -> None:
        for spec in message_fields(type(self)):
            value = _NORMALISERS[spec.kind](self, spec, getattr(self, spec.name))
            object.__setattr__(self, spec.name, value)
        self._require("mission", self.mission != "", "must be non-empty")
        self._require("stamp_ns", self.stamp_ns >= 0, f"must be >= 0, got {self.stamp_ns}")
        self._validate()

    def _validate(self) -> None:
        """Check cross-field invariants; subclasses override."""

    def _require(self, field: str, ok: bool, reason: str) -> None:
        if not ok:
            _fail(self, field, reason)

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
    """The mission: scenario (plain dict, checked by the scenario loader), method and seed."""

    TYPE: ClassVar[str] = "sw.MissionSpec/1"

    seed: int
    method: str
    scout_start_index: int
    scenario: dict[str, Any]

    def _validate(self) -> None:
        self._non_negative("seed", "scout_start_index")
        self._require("method", self.method != "", "must be non-empty")


@_message
class ScoutScan(Message):
    """One lidar scan of iteration ``seq`` taken at ``pose``; ``inf`` range = no return."""

    TYPE: ClassVar[str] = "sw.ScoutScan/1"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {
        "angles_rad": ("float32", 1), "ranges_m": ("float32", 1)}

    seq: int
    pose: tuple[float, float, float]
    angles_rad: np.ndarray
    ranges_m: np.ndarray
    range_max_m: float
    scout_distance_m: float
    motion_ok: bool
    error: str

    def _validate(self) -> None:
        self._non_negative("seq", "scout_distance_m")
        self._finite("angles_rad", "scout_distance_m")
        self._positive("range_max_m")
        self._same_length("angles_rad", "ranges_m")
        self._require("ranges_m", bool((self.ranges_m >= 0).all()), "must be >= 0 or inf")


@_message
class MapPatch(Message):
    """The window ``[row0:row0+h, col0:col0+w]`` of the ternary grid that scan ``seq`` changed."""

    TYPE: ClassVar[str] = "sw.MapPatch/1"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {"cells": ("int8", 2)}

    seq: int
    version: int
    row0: int
    col0: int
    cells: np.ndarray
    rows: int
    cols: int
    resolution_m: float
    origin_xy_m: tuple[float, float]

    def _validate(self) -> None:
        self._non_negative("seq", "version", "row0", "col0")
        self._positive("rows", "cols", "resolution_m")
        h, w = self.cells.shape
        self._require("cells", self.row0 + h <= self.rows and self.col0 + w <= self.cols,
                      f"window at ({self.row0}, {self.col0}) of shape {self.cells.shape} "
                      f"exceeds grid shape ({self.rows}, {self.cols})")
        self._ternary("cells")


@_message
class MapSnapshot(Message):
    """The whole ternary grid at map ``version``; row 0 is the bottom row (y = origin y)."""

    TYPE: ClassVar[str] = "sw.MapSnapshot/1"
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

    TYPE: ClassVar[str] = "sw.ScoutGoal/1"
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
    """The scout graph G_S after iteration ``seq``; ``request`` asks the validator for work."""

    TYPE: ClassVar[str] = "sw.ScoutGraph/1"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {
        "node_ids": ("int64", 1), "poses": ("float64", 2), "visited": ("bool", 1),
        "gains": ("float64", 1), "edges": ("int64", 2)}
    ARRAY_COLUMNS: ClassVar[Mapping[str, int]] = {"poses": 3, "edges": 2}
    REQUESTS: ClassVar[tuple[str, ...]] = ("", "components", "final")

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

    def _validate(self) -> None:
        self._non_negative("seq", "map_version")
        self._one_of("phase", (1, 2))
        self._one_of("request", self.REQUESTS)
        self._same_length("node_ids", "poses", "visited", "gains")
        self._finite("poses")
        self._require("node_ids", len(np.unique(self.node_ids)) == len(self.node_ids),
                      "ids must be unique")
        unknown = np.setdiff1d(self.edges, self.node_ids)
        self._require("edges", unknown.size == 0, f"refer to unknown node ids {unknown[:5]}")


@_message
class WorkerComponents(Message):
    """Components of the worker graph G_W; goal vertex i has id ``-1 - i`` in ``edges``."""

    TYPE: ClassVar[str] = "sw.WorkerComponents/1"
    ARRAYS: ClassVar[Mapping[str, tuple[str, int]]] = {
        "node_ids": ("int64", 1), "labels": ("int64", 1), "goal_labels": ("int64", 1),
        "edges": ("int64", 2)}
    ARRAY_COLUMNS: ClassVar[Mapping[str, int]] = {"edges": 2}

    seq: int
    map_version: int
    node_ids: np.ndarray
    labels: np.ndarray
    goal_labels: np.ndarray
    edges: np.ndarray
    bridges: int
    all_connected: bool

    def _validate(self) -> None:
        self._non_negative("seq", "map_version", "bridges")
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

    TYPE: ClassVar[str] = "sw.RouteStatus/1"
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

    TYPE: ClassVar[str] = "sw.MissionStatus/1"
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

    TYPE: ClassVar[str] = "sw.NodeState/1"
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
