"""Hand-built, valid sample messages of every protocol type, shared by the protocol tests."""

from __future__ import annotations

import numpy as np
import pytest

from scoutworker.protocol.messages import (
    MapPatch,
    MapSnapshot,
    Message,
    MissionSpec,
    MissionStatus,
    RouteStatus,
    ScoutGoal,
    ScoutGraph,
    ScoutScan,
    WorkerComponents,
)

STAMP_NS = 1_700_000_000_123_456_789


def sample_messages() -> dict[type[Message], Message]:
    """One small, valid message per type (fresh objects on every call)."""
    common = {"mission": "m1", "stamp_ns": STAMP_NS, "run": "0123456789abcdef"}
    samples = [
        MissionSpec(**common, seed=7, method="nbv", scout_start_index=1,
                    scenario={"name": "corridor", "goals": [[1.0, 2.0], [3, 4]],
                              "planner": {"eta": 5.0, "verbose": False}}),
        ScoutScan(**common, seq=3, pose=(1.5, -2.0, 0.25),
                  angles_rad=np.array([-0.5, 0.0, 0.5], np.float32),
                  ranges_m=np.array([1.25, np.inf, 4.5], np.float32), range_max_m=5.0,
                  scout_distance_m=12.5, motion_ok=True, error=""),
        MapPatch(**common, seq=3, version=4, row0=1, col0=2,
                 cells=np.array([[-1, 0, 100], [0, 0, -1]], np.int8), rows=5, cols=6,
                 resolution_m=0.2, origin_xy_m=(-1.0, -0.5)),
        MapSnapshot(**common, version=4, cells=np.array([[0, 100], [-1, 0], [0, 0]], np.int8),
                    resolution_m=0.2, origin_xy_m=(0.0, 0.0)),
        ScoutGoal(**common, seq=3, node_id=11,
                  path=np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.4636]], np.float64)),
        ScoutGraph(**common, seq=3, map_version=4, phase=2,
                   node_ids=np.array([0, 4, 11], np.int64),
                   poses=np.array([[0, 0, 0], [1, 0, 0], [1, 1, 1.57]], np.float64),
                   visited=np.array([True, False, True]),
                   gains=np.array([0.0, 3.5, 1.0]),
                   edges=np.array([[0, 4], [4, 11]], np.int64),
                   request="components", scout_pose=(1.0, 1.0, 1.57)),
        WorkerComponents(**common, seq=3, map_version=4, node_ids=np.array([0, 4], np.int64),
                         labels=np.array([0, 1], np.int64),
                         goal_labels=np.array([0, 1, -1], np.int64),
                         edges=np.array([[-1, 0], [4, -2]], np.int64), bridges=1,
                         all_connected=False),
        RouteStatus(**common, seq=3, status="validated",
                    route=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]]), route_length_m=3.0,
                    goal_indices_on_route=np.array([0, 2], np.int64),
                    unresolved=np.zeros((0, 2), np.int64), final=True),
        MissionStatus(**common, seq=3, phase=1, state="running", reason="", error_code=0,
                      error_msg="", coverage=0.42, scout_distance_m=12.5,
                      phase1_distance_m=12.5, iterations=4, decision_ms=3.25,
                      scout_path=np.array([[0.0, 0.0], [1.5, -2.0]])),
    ]
    return {type(m): m for m in samples}


@pytest.fixture
def samples() -> dict[type[Message], Message]:
    return sample_messages()
