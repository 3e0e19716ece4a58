"""The streaming budget's figures from hand-built samples: a frame no patch integrates is a dropped scan, and the
scan period and arrival -> goal times are measured as the module says."""

import dataclasses

import pytest

from scoutworker.budgets.streaming import streaming_figures

from .test_wire import MS, goal, patch, sample, scan, status


def test_a_frame_without_its_patch_is_dropped_and_the_periods_are_measured():
    samples = []
    for f in range(6):                                      # frames 0..5 at 100 ms; frame 3 is never mapped
        s = dataclasses.replace(scan(f // 3, f * 100 * MS), frame=f, arrived=f in (0, 3))
        samples.append(sample("scout/scan", s, 0))
        if f != 3:
            samples.append(sample("map/patch", dataclasses.replace(patch(f // 3, 0), frame=f), 0))
    samples += [sample("scout/goal", goal(0, 30 * MS), 0), sample("scout/goal", goal(1, 340 * MS), 0),
                sample("mission/status", status(1, 0, 12.5), 0)]
    got = streaming_figures(samples)
    assert (got["scans"], got["patches"], got["dropped"]) == (6, 5, [3])
    assert got["scan_period_ms"]["n"] == 5 and got["scan_period_ms"]["p50"] == pytest.approx(100.0)
    assert sorted([got["arrival_to_goal_ms"]["p50"], got["arrival_to_goal_ms"]["max"]]) == pytest.approx([35.0, 40.0])
    assert got["decision_ms"]["max"] == 12.5
