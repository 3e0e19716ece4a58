"""Wire budget of a mission over Zenoh processes: wall time against one process, bytes per key, pipeline latency.

    python -m scoutworker.budgets.wire [--scenario S.yaml] [--seed 0] [--method ours] [--json FILE] [--check]

One run measures the same mission twice on this machine: first in one process (``scoutworker.mission.run_mission``),
then over Zenoh, with the router and the four mission services of ``deploy/local.yaml`` as processes on a free
loopback port. Every stamp is wall-clock time (``time.time_ns()``, ns since the epoch) taken on this machine, so
stamps of different processes compare directly. What is printed:

``wall``
    Mission wall time from publishing the MissionSpec to the final route: ``run_mission``'s in process, and
    ``run_zenoh_mission``'s with every process already up (start-up excluded on both sides). Budget: the Zenoh
    time is at most 1.5 x the in-process time.
``bytes``
    msgpack payload bytes received per key by a probe subscriber on ``sw/<mission>/**`` (Zenoh framing and TCP/IP
    headers excluded), total and per mission iteration, with message counts. The probe is a process of its own
    that only stamps and keeps what it receives.
``scan -> patch at planner`` (the latency budget: p99 < 10 ms)
    Receive time of ``MapPatch[k]`` at the probe minus ``ScoutScan[k].stamp_ns``: the bridge sends scan k, it
    crosses the router to the mapper, the mapper integrates it and sends patch k, which crosses the router to a
    subscriber. The probe stands in for the planner: it is a client of the same router, so the patch takes the
    planner's path (mapper -> router -> subscriber). Includes the mapper's scan integration.
``scan -> patch at planner, iterations >= 4``
    The same without the first four iterations (the start of every process's traffic); for information, the
    budget applies to the line above.
``scan -> patch sent``
    ``MapPatch[k].stamp_ns - ScoutScan[k].stamp_ns``: scan transit to the mapper plus its integration.
``patch hop``
    Receive time at the probe minus ``MapPatch[k].stamp_ns``: the last hop alone.
``scan -> goal less decision``
    ``ScoutGoal[k].stamp_ns - ScoutScan[k].stamp_ns - MissionStatus[k].decision_ms``: from the bridge sending
    scan k until the planner sends goal k, less the planner's decision time (observe + decide). Besides the
    transport and the mapping this holds planner work outside ``decision_ms`` (applying the patch, arrival
    bookkeeping). Iterations whose goal also waited for the validator (a ScoutGraph k with ``request ==
    "components"``) are reported apart, as ``... with validator round trip``.

The probe makes the router forward every message once more than a mission alone needs; the figures include
that small extra load. ``--check`` exits 1 when a budget is exceeded (no test asserts timings).
"""

from __future__ import annotations

import argparse
import io
import json
import logging
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from scoutworker.launch.manifest import SHIPPED_MANIFESTS
from scoutworker.protocol.keys import MissionKeys
from scoutworker.protocol.session import free_tcp_endpoint
from scoutworker.sim.scenario import SHIPPED_SCENARIOS

__all__ = ["BUDGET_LATENCY", "LATENCY_BUDGET_P99_MS", "WARM_ITERATIONS", "WALL_BUDGET_RATIO", "Sample",
           "WireReport", "format_report", "latencies", "main", "measure", "traffic", "zenoh_mission"]

log = logging.getLogger(__name__)

DEFAULT_SCENARIO = SHIPPED_SCENARIOS / "single_passage.yaml"
LOCAL_MANIFEST = SHIPPED_MANIFESTS / "local.yaml"
#: Zenoh mission wall time / in-process wall time may be at most this.
WALL_BUDGET_RATIO = 1.5
#: p99 of the scan -> planner latency [ms] may be at most this.
LATENCY_BUDGET_P99_MS = 10.0
#: The latency figure the budget applies to.
BUDGET_LATENCY = "scan -> patch at planner"
MISSION = "wirebudget"
#: Also reported apart (not a budget): the latency once the first iterations' one-off costs are paid.
WARM_ITERATIONS = 4


@dataclass(frozen=True)
class Sample:
    """One payload seen by the probe: its key, size [bytes], receive time [ns] and bytes."""

    key: str
    size: int
    receive_ns: int
    data: bytes = field(repr=False)


@dataclass
class WireReport:
    """The figures of one run (see the module docstring for what each one measures)."""

    scenario: str
    iterations: int
    same_result: bool
    in_process_wall_s: float
    zenoh_wall_s: float
    traffic: dict[str, dict[str, float]]                 # key suffix -> messages, bytes, bytes_per_iteration
    latency_ms: dict[str, dict[str, float]]              # figure -> n, p50, p99, max
    cpus: int = 0                                        # os.cpu_count() of this machine
    load_1min: float = 0.0                               # os.getloadavg()[0] at the end of the run

    @property
    def wall_ratio(self) -> float:
        return self.zenoh_wall_s / self.in_process_wall_s

    def over_budget(self) -> list[str]:
        """The budgets this run exceeded, as readable lines (empty: within budget)."""
        over = []
        if self.wall_ratio > WALL_BUDGET_RATIO:
            over.append(f"wall ratio {self.wall_ratio:.2f} > {WALL_BUDGET_RATIO}")
        p99 = self.latency_ms[BUDGET_LATENCY]["p99"]
        if not p99 < LATENCY_BUDGET_P99_MS:
            over.append(f"{BUDGET_LATENCY} p99 {p99:.2f} ms, budget < {LATENCY_BUDGET_P99_MS} ms")
        if not self.same_result:
            over.append("the Zenoh mission's result differs from the in-process one")
        return over


def traffic(samples: Sequence[Sample], prefix: str, iterations: int) -> dict[str, dict[str, float]]:
    """Messages, payload bytes and bytes per iteration of each key (suffix after ``prefix/``), largest first."""
    per: dict[str, list[int]] = {}
    for s in samples:
        per.setdefault(s.key.removeprefix(prefix + "/"), []).append(s.size)
    rows = {k: {"messages": len(v), "bytes": int(sum(v)), "bytes_per_iteration": sum(v) / max(iterations, 1)}
            for k, v in per.items()}
    return dict(sorted(rows.items(), key=lambda kv: -kv[1]["bytes"]))


def _stats(values_ms: Sequence[float]) -> dict[str, float]:
    a = np.asarray(values_ms, dtype=float)
    if a.size == 0:
        return {"n": 0, "p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def latencies(samples: Sequence[Sample]) -> dict[str, dict[str, float]]:
    """The latency figures [ms] of the module docstring, from the decoded samples of one mission."""
    from scoutworker.protocol.codec import decode
    from scoutworker.protocol.messages import MapPatch, MissionStatus, ScoutGoal, ScoutGraph, ScoutScan

    scans: dict[int, int] = {}
    patches: dict[int, tuple[int, int]] = {}             # seq -> (stamp_ns, receive_ns)
    goals: dict[int, int] = {}
    decision_ms: dict[int, float] = {}
    waited: set[int] = set()
    for s in samples:
        msg = decode(s.data)
        if isinstance(msg, ScoutScan):
            scans[msg.seq] = msg.stamp_ns
        elif isinstance(msg, MapPatch):
            patches[msg.seq] = (msg.stamp_ns, s.receive_ns)
        elif isinstance(msg, ScoutGoal):
            goals[msg.seq] = msg.stamp_ns
        elif isinstance(msg, MissionStatus) and msg.state == "running":
            decision_ms[msg.seq] = msg.decision_ms
        elif isinstance(msg, ScoutGraph) and msg.request == "components":
            waited.add(msg.seq)
    pipeline = {k: (goals[k] - scans[k]) / 1e6 - decision_ms[k] for k in goals if k in scans and k in decision_ms}
    both = [k for k in patches if k in scans]
    return {
        BUDGET_LATENCY: _stats([(patches[k][1] - scans[k]) / 1e6 for k in both]),
        f"{BUDGET_LATENCY}, iterations >= {WARM_ITERATIONS}": _stats([(patches[k][1] - scans[k]) / 1e6 for k in both
                                                                      if k >= WARM_ITERATIONS]),
        "scan -> patch sent": _stats([(patches[k][0] - scans[k]) / 1e6 for k in both]),
        "patch hop": _stats([(rx - tx) / 1e6 for tx, rx in patches.values()]),
        "scan -> goal less decision": _stats([v for k, v in pipeline.items() if k not in waited]),
        "scan -> goal less decision with validator round trip": _stats([v for k, v in pipeline.items()
                                                                         if k in waited]),
    }




def _probe(endpoint: str, key_expr: str, ready, stop, out) -> None:
    """The stand-in planner: a process of its own that only stamps and keeps what it receives (decoding waits
    until the mission is over), so no other work in the process delays a receive stamp."""
    import zenoh

    from scoutworker.protocol.session import make_config

    got: list[tuple[str, bytes, int]] = []
    with zenoh.open(make_config(mode="client", connect=[endpoint])) as session:
        session.declare_subscriber(key_expr, lambda s: got.append((str(s.key_expr), bytes(s.payload), time.time_ns())))
        ready.set()
        stop.wait()
        time.sleep(0.2)                                   # the last samples still in flight
    out.put(got)


def zenoh_mission(scenario, *, method: str, seed: int, endpoint: str, logs: io.StringIO, manifest=None,
                  mission: str = MISSION, timeout_s: float = 300.0,
                  beside: Sequence[str] = ()) -> tuple[dict, list[Sample]]:
    """Run the mission over the processes of ``manifest`` (default ``deploy/local.yaml``) on ``endpoint``, with
    the probe process subscribed to everything of it, and ``beside`` (a command line: another process on the same
    router, a stand-in robot) running meanwhile; the result and the probe's samples."""
    import multiprocessing as mp
    import subprocess

    import zenoh

    from scoutworker.cli.services import run_zenoh_mission
    from scoutworker.launch.launcher import Launcher
    from scoutworker.launch.manifest import load_manifest
    from scoutworker.protocol.session import make_config
    from scoutworker.protocol.zenoh_bus import ZenohBus

    keys = MissionKeys(mission)
    ctx = mp.get_context("spawn")
    ready, stop, out = ctx.Event(), ctx.Event(), ctx.Queue()
    launcher = Launcher(manifest if manifest is not None else load_manifest(LOCAL_MANIFEST), endpoint=endpoint,
                        mission=mission, output=logs)
    with launcher, zenoh.open(make_config(mode="client", connect=[endpoint])) as session:
        probe = ctx.Process(target=_probe, args=(endpoint, keys.all, ready, stop, out), daemon=True)
        probe.start()
        bus = ZenohBus(session)
        other = subprocess.Popen(list(beside), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) if beside \
            else None
        try:
            if not ready.wait(30):
                raise RuntimeError("the probe process did not start")
            result = run_zenoh_mission(bus, scenario, method=method, seed=seed, mission=mission, wait_s=30.0,
                                       timeout_s=timeout_s)
        finally:
            stop.set()
            got = out.get(timeout=30)
            probe.join(10)
            bus.close()
            if other is not None:
                other.terminate()
                try:
                    other.wait(15)
                except subprocess.TimeoutExpired:
                    other.kill()
    return result, [Sample(key, len(data), rx_ns, data) for key, data, rx_ns in got]


def measure(scenario_path: str | Path = DEFAULT_SCENARIO, *, method: str = "ours", seed: int = 0,
            endpoint: str | None = None, logs: io.StringIO | None = None) -> WireReport:
    """Run the mission in process, then over Zenoh processes on ``endpoint`` (default: a free loopback port)."""
    from scoutworker.mission import run_mission
    from scoutworker.sim.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    t0 = time.perf_counter()
    expected = run_mission(scenario, method=method, seed=seed, mission=MISSION).result
    log.info("in process: %.2f s (%.2f s with setup)", expected["timing_ms"]["total_wall"] / 1e3,
             time.perf_counter() - t0)
    result, samples = zenoh_mission(scenario, method=method, seed=seed, endpoint=endpoint or free_tcp_endpoint(),
                                     logs=logs if logs is not None else io.StringIO())
    same = {k: v for k, v in result.items() if k != "timing_ms"} == \
        {k: v for k, v in expected.items() if k != "timing_ms"}
    return WireReport(scenario=scenario.name, iterations=int(result["iterations"]), same_result=same,
                      in_process_wall_s=expected["timing_ms"]["total_wall"] / 1e3,
                      zenoh_wall_s=result["timing_ms"]["total_wall"] / 1e3,
                      traffic=traffic(samples, MissionKeys(MISSION).prefix, int(result["iterations"])),
                      latency_ms=latencies(samples), cpus=os.cpu_count() or 0, load_1min=os.getloadavg()[0])


def format_report(r: WireReport) -> str:
    """The report as printed by ``python -m scoutworker.budgets.wire``."""
    ok = lambda good: "ok" if good else "OVER BUDGET"          # noqa: E731
    lines = [f"{r.scenario}: {r.iterations} iterations, Zenoh result "
             f"{'equals' if r.same_result else 'DIFFERS FROM'} the in-process result "
             f"({r.cpus} CPUs, 1-min load {r.load_1min:.1f}: other work on the machine inflates the figures)",
             f"wall: in process {r.in_process_wall_s:.2f} s, over Zenoh {r.zenoh_wall_s:.2f} s, ratio "
             f"{r.wall_ratio:.2f} (budget <= {WALL_BUDGET_RATIO}: {ok(r.wall_ratio <= WALL_BUDGET_RATIO)})",
             "", f"{'key':<20} {'messages':>9} {'bytes':>11} {'bytes/iteration':>16}"]
    for key, t in r.traffic.items():
        lines.append(f"{key:<20} {t['messages']:>9d} {t['bytes']:>11d} {t['bytes_per_iteration']:>16.0f}")
    total = sum(t["bytes"] for t in r.traffic.values())
    lines += [f"{'total':<20} {sum(t['messages'] for t in r.traffic.values()):>9d} {total:>11d} "
              f"{total / max(r.iterations, 1):>16.0f}", "", f"{'latency [ms]':<52} {'n':>4} {'p50':>7} {'p99':>7} "
              f"{'max':>7}"]
    for name, s in r.latency_ms.items():
        lines.append(f"{name:<52} {s['n']:>4d} {s['p50']:>7.2f} {s['p99']:>7.2f} {s['max']:>7.2f}")
    p99 = r.latency_ms[BUDGET_LATENCY]["p99"]
    lines.append(f"{BUDGET_LATENCY} p99 budget < {LATENCY_BUDGET_P99_MS:.0f} ms: {ok(p99 < LATENCY_BUDGET_P99_MS)}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Measure and print; 0 done (1 with ``--check`` when over budget, or when the run failed)."""
    ap = argparse.ArgumentParser(prog="python -m scoutworker.budgets.wire", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(DEFAULT_SCENARIO), help="scenario YAML (default: single_passage)")
    ap.add_argument("--method", default="ours")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--endpoint", help="router endpoint (default: a free tcp/127.0.0.1 port)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    ap.add_argument("--check", action="store_true", help="exit 1 when a budget is exceeded")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logs = io.StringIO()
    try:
        report = measure(args.scenario, method=args.method, seed=args.seed, endpoint=args.endpoint, logs=logs)
    except Exception as exc:                             # CLI: show the services' logs with the failure
        print(logs.getvalue()[-4000:], file=sys.stderr)
        print(f"scoutworker.budgets.wire: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    print(format_report(report))
    if args.json:
        Path(args.json).write_text(json.dumps(dict(asdict(report), wall_ratio=report.wall_ratio), indent=1) + "\n")
    over = report.over_budget()
    for line in over:
        print(f"over budget: {line}", file=sys.stderr)
    return 1 if over and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
