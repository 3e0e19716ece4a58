"""The wire budget figures from hand-built samples: bytes per key per iteration and the latency definitions."""

import math

import numpy as np
import pytest

from scoutworker.budgets.wire import (
    BUDGET_LATENCY,
    WARM_ITERATIONS,
    Sample,
    WireReport,
    format_report,
    latencies,
    traffic,
)
from scoutworker.protocol.codec import encode
from scoutworker.protocol.messages import MapPatch, MissionStatus, ScoutGoal, ScoutGraph, ScoutScan

MS = 1_000_000                                          # ns per ms


def scan(seq, stamp_ns):
    return ScoutScan(mission="m", stamp_ns=stamp_ns, seq=seq, pose=(0.0, 0.0, 0.0), angles_rad=[0.0],
                     ranges_m=[1.0], range_max_m=5.0, scout_distance_m=0.0, motion_ok=True, error="")


def patch(seq, stamp_ns):
    return MapPatch(mission="m", stamp_ns=stamp_ns, seq=seq, version=seq + 1, row0=0, col0=0,
                    cells=np.zeros((1, 1), np.int8), rows=2, cols=2, resolution_m=0.2, origin_xy_m=(0.0, 0.0))


def goal(seq, stamp_ns):
    return ScoutGoal(mission="m", stamp_ns=stamp_ns, seq=seq, node_id=1, path=np.zeros((1, 3)))


def status(seq, stamp_ns, decision_ms):
    return MissionStatus(mission="m", stamp_ns=stamp_ns, seq=seq, phase=1, state="running", reason="", error_code=0,
                         error_msg="", coverage=0.5, scout_distance_m=0.0, phase1_distance_m=0.0, iterations=seq,
                         decision_ms=decision_ms, scout_path=np.zeros((0, 2)))


def graph(seq, request):
    return ScoutGraph(mission="m", stamp_ns=1, seq=seq, map_version=0, phase=2, node_ids=[0], poses=[[0, 0, 0]],
                      visited=[True], gains=[0.0], edges=np.zeros((0, 2)), request=request, scout_pose=(0, 0, 0))


def sample(key, msg, receive_ns):
    data = encode(msg)
    return Sample(f"sw/m/{key}", len(data), receive_ns, data)


def test_traffic_counts_payload_bytes_per_key_and_iteration():
    samples = [Sample("sw/m/scout/scan", 100, 0, b""), Sample("sw/m/scout/scan", 50, 0, b""),
               Sample("sw/m/map/patch", 400, 0, b"")]
    assert traffic(samples, "sw/m", 3) == {
        "map/patch": {"messages": 1, "bytes": 400, "bytes_per_iteration": 400 / 3},
        "scout/scan": {"messages": 2, "bytes": 150, "bytes_per_iteration": 50.0}}


def test_latencies_follow_their_definitions():
    t = 1_700_000_000 * 10**9
    samples = [
        # seq 0: scan sent at t, patch sent at t+2 ms and received at t+3 ms, goal at t+10 ms after 6 ms deciding.
        sample("scout/scan", scan(0, t), t + MS), sample("map/patch", patch(0, t + 2 * MS), t + 3 * MS),
        sample("scout/goal", goal(0, t + 10 * MS), t + 11 * MS), sample("mission/status", status(0, t, 6.0), t),
        # seq 1: the goal waited for the validator (a components request), so it is reported apart.
        sample("scout/scan", scan(1, t), t), sample("map/patch", patch(1, t + 1 * MS), t + 5 * MS),
        sample("scout/graph", graph(1, "components"), t), sample("scout/goal", goal(1, t + 30 * MS), t),
        sample("mission/status", status(1, t, 10.0), t), sample("scout/graph", graph(1, ""), t),
    ]
    got = latencies(samples)
    warm = f"{BUDGET_LATENCY}, iterations >= {WARM_ITERATIONS}"
    assert list(got) == [BUDGET_LATENCY, warm, "scan -> patch sent", "patch hop", "scan -> goal less decision",
                         "scan -> goal less decision with validator round trip"]
    assert got[warm]["n"] == 0                                     # both samples are of the first iterations
    assert got[BUDGET_LATENCY] == pytest.approx({"n": 2, "p50": 4.0, "p99": 4.98, "max": 5.0})
    assert got["scan -> patch sent"] == pytest.approx({"n": 2, "p50": 1.5, "p99": 1.99, "max": 2.0})
    assert got["patch hop"] == pytest.approx({"n": 2, "p50": 2.5, "p99": 3.97, "max": 4.0})
    assert got["scan -> goal less decision"] == {"n": 1, "p50": 4.0, "p99": 4.0, "max": 4.0}
    assert got["scan -> goal less decision with validator round trip"] == {"n": 1, "p50": 20.0, "p99": 20.0,
                                                                            "max": 20.0}


def test_budgets_and_report():
    lat = {BUDGET_LATENCY: {"n": 1, "p50": 4.0, "p99": 9.0, "max": 9.0}}
    report = WireReport("s", 10, True, 2.0, 2.9, {"scout/scan": {"messages": 10, "bytes": 1000,
                                                                 "bytes_per_iteration": 100.0}}, lat, 2, 0.5)
    assert math.isclose(report.wall_ratio, 1.45) and report.over_budget() == []
    text = format_report(report)
    assert "ratio 1.45 (budget <= 1.5: ok)" in text
    assert "scout/scan                  10        1000              100" in text
    assert text.endswith(f"{BUDGET_LATENCY} p99 budget < 10 ms: ok")
    slow = WireReport("s", 10, False, 2.0, 3.2, {}, {BUDGET_LATENCY: {"n": 1, "p50": 9.0, "p99": 12.5, "max": 13.0}})
    assert slow.over_budget() == ["wall ratio 1.60 > 1.5", f"{BUDGET_LATENCY} p99 12.50 ms, budget < 10.0 ms",
                                  "the Zenoh mission's result differs from the in-process one"]
