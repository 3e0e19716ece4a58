"""Speed and memory budgets of the core (issue budgets), measured on this machine and printed.

    python -m services.budget [--scenarios indoor urban_large single_passage] [--seed 0]

Each scenario runs in its own subprocess so that its peak memory (ru_maxrss) is its own. Figures printed:
planner decision time (observe: clearance + frontiers + G_S update + visibility; decide: gains + selection)
p50/p95, mapper scan integration p50/p95, their sum per iteration p95, mission wall time and peak RSS.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

SCENARIOS = Path(__file__).resolve().parent.parent / "sim" / "scenarios"


def _one(name: str, seed: int) -> dict:
    import numpy as np

    import services.mapper.node as mapper_node
    from services.mission import run_mission
    from sim.scenario import load_scenario

    spent: list[float] = []
    real = mapper_node.integrate_scan

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return real(*args, **kwargs)
        finally:
            spent.append((time.perf_counter() - t0) * 1e3)

    mapper_node.integrate_scan = timed
    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    t0 = time.perf_counter()
    run = run_mission(sc, seed=seed)
    wall = time.perf_counter() - t0
    dec = np.array(run.collector.decision_ms or [0.0])
    mp = np.array(spent or [0.0])
    n = min(len(dec), len(mp))
    both = dec[:n] + mp[:n]
    r = run.result
    return {"scenario": name, "status": r["status"], "iterations": r["iterations"],
            "scout_distance_m": r["scout_distance_m"], "decision_p50_ms": float(np.percentile(dec, 50)),
            "decision_p95_ms": float(np.percentile(dec, 95)), "mapper_p50_ms": float(np.percentile(mp, 50)),
            "mapper_p95_ms": float(np.percentile(mp, 95)), "iteration_p95_ms": float(np.percentile(both, 95)),
            "wall_s": wall, "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["single_passage", "indoor", "urban_large"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_one(args.child, args.seed)))
        return 0
    rows = []
    for name in args.scenarios:
        out = subprocess.run([sys.executable, "-m", "services.budget", "--child", name, "--seed", str(args.seed)],
                             capture_output=True, text=True, check=True)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    head = ("scenario", "status", "iter", "D_term m", "decide p50", "decide p95", "mapper p95", "iter p95",
            "wall s", "peak MiB")
    print(" | ".join(head))
    for r in rows:
        print(" | ".join([r["scenario"], r["status"], str(r["iterations"]), f"{r['scout_distance_m']:.1f}",
                          f"{r['decision_p50_ms']:.1f}", f"{r['decision_p95_ms']:.1f}", f"{r['mapper_p95_ms']:.1f}",
                          f"{r['iteration_p95_ms']:.1f}", f"{r['wall_s']:.1f}", f"{r['peak_rss_mib']:.0f}"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
