"""Tests of scoutworker.protocol.messages: schemas, coercion, validation and value equality."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from scoutworker.protocol.errors import FieldError, ProtocolError
from scoutworker.protocol.messages import (
    LEGACY_TYPES,
    MESSAGE_TYPES,
    MapPatch,
    MapSnapshot,
    MissionSpec,
    MissionStatus,
    RouteStatus,
    ScoutGoal,
    ScoutGraph,
    ScoutScan,
    WorkerComponents,
    message_fields,
    messages_equal,
)

replace = dataclasses.replace


def test_message_types_maps_every_tag_to_its_class():
    assert sorted(MESSAGE_TYPES) == sorted(f"sw.{name}/2" for name in (
        "MissionSpec", "ScoutScan", "MapPatch", "MapSnapshot", "ScoutGoal", "ScoutGraph",
        "WorkerComponents", "RouteStatus", "MissionStatus", "NodeState"))
    for tag, cls in MESSAGE_TYPES.items():
        assert cls.TYPE == tag
        assert tag == f"sw.{cls.__name__}/2"
    assert sorted(LEGACY_TYPES) == sorted(tag[:-2] + "/1" for tag in MESSAGE_TYPES)


def test_every_message_starts_with_mission_stamp_and_run():
    for cls in MESSAGE_TYPES.values():
        names = [spec.name for spec in message_fields(cls)]
        assert names[:3] == ["mission", "stamp_ns", "run"], cls


def test_schema_of_scout_scan():
    specs = {spec.name: spec for spec in message_fields(ScoutScan)}
    assert [s.name for s in message_fields(ScoutScan)] == [
        "mission", "stamp_ns", "run", "seq", "pose", "angles_rad", "ranges_m", "range_max_m",
        "scout_distance_m", "motion_ok", "error", "frame", "arrived", "sensor_offset"]
    assert specs["pose"].kind == "tuple" and specs["pose"].length == 3
    assert (specs["ranges_m"].kind, specs["ranges_m"].dtype, specs["ranges_m"].ndim) == (
        "array", "float32", 1)
    assert specs["motion_ok"].kind == "bool" and specs["range_max_m"].kind == "float"


def test_every_array_field_is_declared():
    for cls in MESSAGE_TYPES.values():
        arrays = {s.name for s in message_fields(cls) if s.kind == "array"}
        assert arrays == set(cls.ARRAYS), cls
        assert set(cls.ARRAY_COLUMNS) <= arrays, cls


def test_messages_are_frozen_keyword_only_and_unhashable(samples):
    scan = samples[ScoutScan]
    with pytest.raises(dataclasses.FrozenInstanceError):
        scan.seq = 4
    with pytest.raises(TypeError):
        ScoutGoal("m1", 0, 1, 2, np.zeros((0, 3)))
    with pytest.raises(TypeError, match="unhashable"):
        hash(scan)


def test_arrays_are_read_only_views_and_caller_array_stays_writable():
    path = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.5]])
    goal = ScoutGoal(mission="m", stamp_ns=0, seq=0, node_id=1, path=path)
    assert not goal.path.flags.writeable
    assert path.flags.writeable
    with pytest.raises(ValueError):
        goal.path[0, 0] = 5.0


def test_array_coercion_casts_lossless_inputs():
    scan = ScoutScan(mission="m", stamp_ns=0, seq=0, pose=[0, 0, 0], angles_rad=[0.0, 1.0],
                     ranges_m=np.array([2.0, np.inf]), range_max_m=5, scout_distance_m=0,
                     motion_ok=np.bool_(True), error="")
    assert scan.angles_rad.dtype == np.float32 and scan.ranges_m.dtype == np.float32
    assert scan.pose == (0.0, 0.0, 0.0) and type(scan.pose[0]) is float
    assert type(scan.range_max_m) is float and scan.motion_ok is True
    patch = MapPatch(mission="m", stamp_ns=0, seq=np.int64(0), version=1, row0=0, col0=0,
                     cells=[[0, 100]], rows=1, cols=2, resolution_m=0.1, origin_xy_m=(0, 0))
    assert patch.cells.dtype == np.int8 and type(patch.seq) is int
    np.testing.assert_array_equal(patch.cells, [[0, 100]])


def test_empty_inputs_get_declared_width(samples):
    graph = replace(samples[ScoutGraph], node_ids=[], poses=[], visited=[], gains=[], edges=[])
    assert graph.poses.shape == (0, 3) and graph.poses.dtype == np.float64
    assert graph.edges.shape == (0, 2) and graph.edges.dtype == np.int64
    assert graph.visited.shape == (0,) and graph.visited.dtype == np.bool_


@pytest.mark.parametrize("field, value, message", [
    ("angles_rad", np.zeros((3, 1), np.float32),
     "ScoutScan.angles_rad: expected ndarray float32 1-D, got float32 2-D"),
    ("angles_rad", np.array([1j, 0, 1]),
     "ScoutScan.angles_rad: expected ndarray float32 1-D, got complex128 1-D"),
    ("ranges_m", [1.0, 2.0], "ScoutScan.ranges_m: length 2 does not match angles_rad length 3"),
    ("ranges_m", [1.0, -2.0, 3.0], "ScoutScan.ranges_m: must be >= 0 or inf"),
    ("ranges_m", [1.0, np.nan, 3.0], "ScoutScan.ranges_m: must be >= 0 or inf"),
    ("angles_rad", [0.0, np.inf, 1.0], "ScoutScan.angles_rad: must be finite"),
    ("pose", (1.0, 2.0), "ScoutScan.pose: expected 3 floats, got length 2"),
    ("pose", (1.0, 2.0, np.nan), "ScoutScan.pose: must be finite, got (1.0, 2.0, nan)"),
    ("pose", "abc", "ScoutScan.pose: expected 3 floats, got str"),
    ("seq", True, "ScoutScan.seq: expected int, got bool"),
    ("seq", 1.0, "ScoutScan.seq: expected int, got float"),
    ("seq", -1, "ScoutScan.seq: must be >= 0, got -1"),
    ("seq", 2**63, "ScoutScan.seq: 9223372036854775808 does not fit in int64"),
    ("range_max_m", 0.0, "ScoutScan.range_max_m: must be finite and > 0, got 0.0"),
    ("range_max_m", "5", "ScoutScan.range_max_m: expected float, got str"),
    ("scout_distance_m", -0.5, "ScoutScan.scout_distance_m: must be >= 0, got -0.5"),
    ("motion_ok", 1, "ScoutScan.motion_ok: expected bool, got int"),
    ("error", None, "ScoutScan.error: expected str, got None"),
    ("mission", "", "ScoutScan.mission: must be non-empty"),
    ("stamp_ns", -5, "ScoutScan.stamp_ns: must be >= 0, got -5"),
])
def test_scout_scan_validation(samples, field, value, message):
    with pytest.raises(FieldError, match=f"^{re.escape(message)}$") as info:
        replace(samples[ScoutScan], **{field: value})
    assert info.value.field == field
    assert isinstance(info.value, ValueError) and isinstance(info.value, ProtocolError)


@pytest.mark.parametrize("cls, changes, message", [
    (MapPatch, {"cells": np.array([[0, 1]], np.int8)},
     "MapPatch.cells: values must be in (-1, 0, 100) (unknown/free/occupied)"),
    (MapPatch, {"cells": [[0.0, 100.0]]},
     "MapPatch.cells: expected ndarray int8 2-D, got float64 2-D"),
    (MapPatch, {"cells": [[0, 300]]}, "MapPatch.cells: values do not fit in int8"),
    (MapPatch, {"row0": 4}, "MapPatch.cells: window at (4, 2) of shape (2, 3) exceeds grid "
                            "shape (5, 6)"),
    (MapPatch, {"cols": 4}, "MapPatch.cells: window at (1, 2) of shape (2, 3) exceeds grid "
                            "shape (5, 4)"),
    (MapPatch, {"rows": 0}, "MapPatch.rows: must be finite and > 0, got 0"),
    (MapPatch, {"origin_xy_m": (0.0, 0.0, 0.0)},
     "MapPatch.origin_xy_m: expected 2 floats, got length 3"),
    (MapSnapshot, {"resolution_m": float("inf")},
     "MapSnapshot.resolution_m: must be finite and > 0, got inf"),
    (ScoutGoal, {"path": np.zeros((2, 2))}, "ScoutGoal.path: expected shape (n, 3), got (2, 2)"),
    (ScoutGoal, {"path": np.array([[0.0, 0.0, np.nan]])}, "ScoutGoal.path: must be finite"),
    (ScoutGraph, {"phase": 3}, "ScoutGraph.phase: must be one of (1, 2), got 3"),
    (ScoutGraph, {"request": "route"},
     "ScoutGraph.request: must be one of ('', 'components', 'thorough', 'final'), got 'route'"),
    (ScoutGraph, {"gains": [1.0, 2.0]}, "ScoutGraph.gains: length 2 does not match node_ids "
                                        "length 3"),
    (ScoutGraph, {"node_ids": [0, 4, 4], "edges": [[0, 4]]},
     "ScoutGraph.node_ids: ids must be unique"),
    (ScoutGraph, {"edges": [[0, 5]]}, "ScoutGraph.edges: refer to unknown node ids [5]"),
    (ScoutGraph, {"version": 2, "node_ids": [0, 1, 2], "edges": [[9, 0], [-1, 2], [0, 3], [9, 3]]},
     "ScoutGraph.edges: refer to unknown node ids [-1  3  9]"),   # ids 0..n-1: the range check, same words
    (ScoutGraph, {"version": 2, "node_ids": [0, 2, 2], "edges": [[0, 2]]}, "ScoutGraph.node_ids: ids must be unique"),
    (ScoutGraph, {"visited": [1, 0, 1]},
     "ScoutGraph.visited: expected ndarray bool 1-D, got int64 1-D"),
    (WorkerComponents, {"labels": [0]},
     "WorkerComponents.labels: length 1 does not match node_ids length 2"),
    (WorkerComponents, {"edges": [[0, 7]]},
     "WorkerComponents.edges: refer to unknown node ids [7]"),
    (WorkerComponents, {"edges": [[0, -4]]},
     "WorkerComponents.edges: goal vertex ids must be in [-3, -1] for 3 goals"),
    (WorkerComponents, {"goal_labels": [0, -2]}, "WorkerComponents.goal_labels: must be >= -1"),
    (WorkerComponents, {"bridges": -1}, "WorkerComponents.bridges: must be >= 0, got -1"),
    (RouteStatus, {"status": "ok"},
     "RouteStatus.status: must be one of ('validated', 'unresolved', 'pending'), got 'ok'"),
    (RouteStatus, {"unresolved": [[0, 1]]}, "RouteStatus.unresolved: must be empty when "
                                            "validated"),
    (RouteStatus, {"route": [], "goal_indices_on_route": []},
     "RouteStatus.route: must be non-empty when validated"),
    (RouteStatus, {"goal_indices_on_route": [0, 3]},
     "RouteStatus.goal_indices_on_route: must index the 3 route points"),
    (RouteStatus, {"route_length_m": float("nan")},
     "RouteStatus.route_length_m: must be >= 0, got nan"),
    (MissionStatus, {"state": "done"},
     "MissionStatus.state: must be one of ('running', 'finished', 'failed'), got 'done'"),
    (MissionStatus, {"coverage": 1.5}, "MissionStatus.coverage: must be in [0, 1], got 1.5"),
    (MissionStatus, {"phase1_distance_m": -1.0},
     "MissionStatus.phase1_distance_m: must be >= 0, got -1.0"),
    (MissionStatus, {"scout_path": np.zeros(4)},
     "MissionStatus.scout_path: expected ndarray float64 2-D, got float64 1-D"),
    (MissionSpec, {"method": ""}, "MissionSpec.method: must be non-empty"),
    (MissionSpec, {"seed": -1}, "MissionSpec.seed: must be >= 0, got -1"),
    (MissionSpec, {"scenario": [1, 2]}, "MissionSpec.scenario: expected dict, got list"),
    (MissionSpec, {"scenario": {"goals": {1: 2}}},
     "MissionSpec.scenario: key 1 at goals is not a str"),
    (MissionSpec, {"scenario": {"world": {"map": {1, 2}}}},
     "MissionSpec.scenario: value at world.map has unsupported type set "
     "(plain str/int/float/bool/None/list/dict only)"),
    (MissionSpec, {"scenario": {"goals": [[0, 2**64]]}},
     "MissionSpec.scenario: int at goals[0][1] does not fit in int64"),
])
def test_field_validation(samples, cls, changes, message):
    with pytest.raises(FieldError, match=f"^{re.escape(message)}$"):
        replace(samples[cls], **changes)


def test_route_status_without_route(samples):
    status = replace(samples[RouteStatus], status="unresolved", route=[],
                     goal_indices_on_route=[], unresolved=[[1, 2]], route_length_m=float("inf"),
                     final=False)
    assert status.route.shape == (0, 2)
    np.testing.assert_array_equal(status.unresolved, [[1, 2]])


def test_mission_spec_owns_a_plain_copy_of_the_scenario(samples):
    scenario = {"goals": [(1.0, 2.0)], "planner": {"eta": 5}, "note": None}
    spec = replace(samples[MissionSpec], scenario=scenario)
    scenario["planner"]["eta"] = 99
    assert spec.scenario == {"goals": [[1.0, 2.0]], "planner": {"eta": 5}, "note": None}


def test_equality_compares_arrays_by_value(samples):
    scan = samples[ScoutScan]
    same = replace(scan, ranges_m=scan.ranges_m.copy())
    assert scan == same and messages_equal(scan, same)
    other = replace(scan, ranges_m=np.array([1.25, np.inf, 4.0], np.float32))
    assert scan != other
    assert scan != replace(scan, pose=(1.5, -2.0, 0.3))
    assert scan != samples[MapPatch]
    assert scan != "not a message"


def test_equality_treats_nan_as_equal(samples):
    graph = replace(samples[ScoutGraph], gains=[np.nan, 1.0, 2.0])
    assert graph == replace(samples[ScoutGraph], gains=[np.nan, 1.0, 2.0])
    route = replace(samples[RouteStatus], status="pending", route_length_m=float("inf"))
    assert route == replace(route)


def test_equality_distinguishes_shapes_of_empty_arrays(samples):
    a = replace(samples[MapSnapshot], cells=np.zeros((0, 3), np.int8))
    b = replace(samples[MapSnapshot], cells=np.zeros((3, 0), np.int8))
    assert a != b
