"""Streaming budget: a whole mission over Zenoh processes with the bridge scanning at its own rate.

    python -m scoutworker.budgets.streaming [--scenario S.yaml] [--seed 0] [--method ours] [--robot sim|ros2]
                                            [--scan-rate-hz 10] [--speed-m-s 1.0] [--json FILE] [--check]

The router and the four mission services of ``deploy/local.yaml`` run as processes on a free loopback port, the
bridge with ``scan_mode: streaming``: SimpleSim scans at ``--scan-rate-hz`` while the scout drives its path at
``--speed-m-s`` and while it waits for a goal; the planner decides on the scan where the scout arrived. With
``--robot ros2`` the bridge is the ros2 one and the scout the stand-in ROS 2 robot (``scoutworker.ros2_robot``,
a process of its own on the same router, at the same rate and speed). A probe
process subscribed to ``sw/<mission>/**`` keeps every payload with its receive time (scoutworker.budgets.wire).
Every stamp is this machine's wall clock. What is printed:

``scans``
    Scans the bridge sent (frames 0..n-1 as the probe received them), patches the mapper sent for them, and the
    frames no patch integrates: a scan dropped anywhere between bridge and mapper. Budget: none dropped.
``scan period``
    ``ScoutScan[f+1].stamp_ns - ScoutScan[f].stamp_ns`` [ms]: the rate the bridge kept while the mission's other
    services worked (the bridge never waits for them).
``arrival -> goal``
    ``ScoutGoal[k].stamp_ns`` minus the stamp of the arrived scan of iteration k: how long the scout stood
    before its next goal was sent (transport, mapping of the scan, decision; with the validator's round trip in
    Phase 2), and ``decision`` the planner's own ``decision_ms``.
``wall``
    From publishing the MissionSpec to the final route, start-up excluded.

``--check`` exits 1 when a scan was dropped (no test asserts timings: machines are noisy).
"""

from __future__ import annotations

import argparse
import io
import json
import logging
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from scoutworker.budgets.wire import DEFAULT_SCENARIO, LOCAL_MANIFEST, Sample, zenoh_mission
from scoutworker.protocol.session import free_tcp_endpoint

__all__ = ["StreamingReport", "format_report", "main", "measure", "streaming_figures"]

log = logging.getLogger(__name__)

MISSION = "streambudget"


@dataclass
class StreamingReport:
    """The figures of one run (see the module docstring)."""

    scenario: str
    robot: str
    scan_rate_hz: float
    speed_m_s: float
    status: str
    scout_distance_m: float
    iterations: int
    scans: int                       # frames the probe received
    patches: int                     # of them, frames a patch integrated
    dropped: list[int]               # frames sent (between the first and the last) that no patch integrates
    scan_period_ms: dict[str, float]
    arrival_to_goal_ms: dict[str, float]
    decision_ms: dict[str, float]
    wall_s: float
    cpus: int = 0
    load_1min: float = 0.0

    def over_budget(self) -> list[str]:
        return [f"{len(self.dropped)} scans dropped: frames {self.dropped[:10]}"] if self.dropped else []


def _stats(values: Sequence[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"n": 0, "p50": float("nan"), "p95": float("nan"), "max": float("nan")}
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)), "p95": float(np.percentile(a, 95)),
            "max": float(a.max())}


def streaming_figures(samples: Sequence[Sample]) -> dict:
    """Scans, patches, dropped frames, scan period, arrival -> goal and decision times from one mission's
    samples."""
    from scoutworker.protocol.codec import decode
    from scoutworker.protocol.messages import MapPatch, MissionStatus, ScoutGoal, ScoutScan

    frames: dict[int, int] = {}                      # frame -> stamp_ns
    arrived: dict[int, int] = {}                     # seq -> stamp_ns of its arrived scan (the first one sent)
    integrated: set[int] = set()
    goals: dict[int, int] = {}
    decision: list[float] = []
    for s in samples:
        msg = decode(s.data)
        if isinstance(msg, ScoutScan) and msg.frame >= 0:
            frames.setdefault(msg.frame, msg.stamp_ns)
            if msg.arrived:
                arrived.setdefault(msg.seq, msg.stamp_ns)
        elif isinstance(msg, MapPatch) and msg.frame >= 0:
            integrated.add(msg.frame)
        elif isinstance(msg, ScoutGoal):
            goals.setdefault(msg.seq, msg.stamp_ns)
        elif isinstance(msg, MissionStatus) and msg.state == "running" and msg.seq > 0:
            decision.append(msg.decision_ms)
    order = sorted(frames)
    sent = range(order[0], order[-1] + 1) if order else range(0)
    stamps = np.array([frames[f] for f in order], dtype=np.int64)
    return {"scans": len(frames), "patches": len(integrated & set(frames)),
            "dropped": [f for f in sent if f not in integrated],
            "scan_period_ms": _stats(np.diff(stamps) / 1e6),
            "arrival_to_goal_ms": _stats([(goals[k] - arrived[k]) / 1e6 for k in goals if k in arrived]),
            "decision_ms": _stats(decision)}


def measure(scenario_path: str | Path = DEFAULT_SCENARIO, *, method: str = "ours", seed: int = 0,
            scan_rate_hz: float = 10.0, speed_m_s: float = 1.0, endpoint: str | None = None,
            logs: io.StringIO | None = None, robot: str = "sim") -> StreamingReport:
    """Run the mission over Zenoh processes on ``endpoint`` (default: a free loopback port), streaming."""
    from scoutworker.launch.manifest import load_manifest, with_parameters
    from scoutworker.sim.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    endpoint = endpoint or free_tcp_endpoint()
    params = ["bridge.robot=ros2"] if robot == "ros2" else ["bridge.scan_mode=streaming",
                                                           f"bridge.scan_rate_hz={scan_rate_hz}",
                                                           f"bridge.speed_m_s={speed_m_s}"]
    stand_in = [sys.executable, "-m", "scoutworker.ros2_robot", str(scenario_path), "--connect", endpoint,
                "--rate-hz", str(scan_rate_hz), "--speed-m-s", str(speed_m_s)] if robot == "ros2" else []
    result, samples = zenoh_mission(scenario, method=method, seed=seed, endpoint=endpoint,
                                    logs=logs if logs is not None else io.StringIO(),
                                    manifest=with_parameters(load_manifest(LOCAL_MANIFEST), params),
                                    mission=MISSION, timeout_s=900.0, beside=stand_in)
    figures = streaming_figures(samples)
    return StreamingReport(scenario=scenario.name, robot=robot, scan_rate_hz=scan_rate_hz, speed_m_s=speed_m_s,
                           status=result["status"], scout_distance_m=result["scout_distance_m"],
                           iterations=int(result["iterations"]), wall_s=result["timing_ms"]["total_wall"] / 1e3,
                           cpus=os.cpu_count() or 0, load_1min=os.getloadavg()[0], **figures)


def format_report(r: StreamingReport) -> str:
    """The report as printed by ``python -m scoutworker.budgets.streaming``."""
    def row(name: str, s: dict) -> str:
        return f"  {name:<18} n {s['n']:>4}  p50 {s['p50']:8.1f}  p95 {s['p95']:8.1f}  max {s['max']:8.1f} ms"

    lines = [f"{r.scenario}: {r.status}, scout {r.scout_distance_m:.1f} m, {r.iterations} iterations, "
             f"wall {r.wall_s:.1f} s; {r.robot} robot streaming at {r.scan_rate_hz:g} Hz, {r.speed_m_s:g} m/s "
             f"({r.cpus} CPUs, load {r.load_1min:.2f})",
             f"  scans {r.scans}, integrated {r.patches}, dropped {len(r.dropped)}: "
             f"{'ok' if not r.dropped else 'OVER BUDGET'}",
             row("scan period", r.scan_period_ms), row("arrival -> goal", r.arrival_to_goal_ms),
             row("decision", r.decision_ms)]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m scoutworker.budgets.streaming", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
    p.add_argument("--method", default="ours")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--robot", choices=("sim", "ros2"), default="sim",
                   help="sim: the bridge's streaming SimpleSim; ros2: the ros2 bridge and the stand-in ROS 2 robot")
    p.add_argument("--scan-rate-hz", type=float, default=10.0)
    p.add_argument("--speed-m-s", type=float, default=1.0)
    p.add_argument("--json", help="also write the figures here")
    p.add_argument("--check", action="store_true", help="exit 1 when a scan was dropped")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    r = measure(args.scenario, method=args.method, seed=args.seed, scan_rate_hz=args.scan_rate_hz,
                speed_m_s=args.speed_m_s, robot=args.robot)
    print(format_report(r))
    if args.json:
        Path(args.json).write_text(json.dumps(asdict(r), indent=1) + "\n")
    return 1 if args.check and r.over_budget() else 0


if __name__ == "__main__":
    sys.exit(main())
