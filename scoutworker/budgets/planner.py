"""Speed and memory budgets of the core (issue budgets), measured on this machine and printed.

    python -m scoutworker.budgets.planner [--scenarios indoor urban_large single_passage] [--seed 0] [--parts]

Each scenario runs in its own subprocess so that its peak memory (ru_maxrss) is its own. Figures printed:
planner decision time (observe: clearance + frontiers + G_S update + visibility; decide: gains + selection)
p50/p95, mapper scan integration p50/p95, their sum per iteration p95, mission wall time and peak RSS.
``--parts`` also times the parts of the planner's decisions (the calls made while the planner observes or
decides, not the validator's): calls, mean and p95 per call, and the mean per decision. Timers add a little.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

from scoutworker.sim.scenario import SHIPPED_SCENARIOS

SCENARIOS = SHIPPED_SCENARIOS


#: The parts of a planning decision that ``--parts`` times: (label, module, attribute path).
PARTS = (("clearance", "scoutworker.recon.traversability", "ClearanceField.update"),
         ("frontier", "scoutworker.recon.planner", "ScoutPlanner._fix_frontier_border"),
         ("sampling", "scoutworker.recon.scout_graph", "ScoutGraph._sample_candidates"),
         ("edges", "scoutworker.recon.scout_graph", "ScoutGraph._connect"),
         ("Vis refresh", "scoutworker.recon.vis_sets", "VisSets.refresh"),
         ("Vis matrix", "scoutworker.recon.vis_sets", "VisSets.matrix"),
         ("gains", "scoutworker.recon.planner", "viewpoint_gains"),
         ("shortest paths", "scoutworker.recon.scout_graph", "ScoutGraph.distances_from"),
         ("detour corridor", "scoutworker.recon.planner", "ScoutPlanner._detour_targets"))


class _PartTimers:
    """Wall time of each part, counted only inside ScoutPlanner.observe / decide (the validator shares code)."""

    def __init__(self) -> None:
        import importlib

        from scoutworker.recon.planner import ScoutPlanner
        self.spent: dict[str, list[float]] = {label: [] for label, _, _ in PARTS}
        self._inside = 0
        for label, module, path in PARTS:
            owner = importlib.import_module(module)
            *outer, attr = path.split(".")
            for name in outer:
                owner = getattr(owner, name)
            setattr(owner, attr, self._timed(getattr(owner, attr), label))
        for name in ("observe", "decide"):
            setattr(ScoutPlanner, name, self._planner_call(getattr(ScoutPlanner, name)))

    def _timed(self, real, label: str):
        def timed(*args, **kwargs):
            if not self._inside:
                return real(*args, **kwargs)
            t0 = time.perf_counter()
            try:
                return real(*args, **kwargs)
            finally:
                self.spent[label].append((time.perf_counter() - t0) * 1e3)
        return timed

    def _planner_call(self, real):
        def call(*args, **kwargs):
            self._inside += 1
            try:
                return real(*args, **kwargs)
            finally:
                self._inside -= 1
        return call


def _one(name: str, seed: int, parts: bool = False) -> dict:
    import numpy as np

    import scoutworker.services.mapper.node as mapper_node
    from scoutworker.mission import run_mission
    from scoutworker.sim.scenario import load_scenario

    spent: list[float] = []
    real = mapper_node.integrate_scan

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return real(*args, **kwargs)
        finally:
            spent.append((time.perf_counter() - t0) * 1e3)

    mapper_node.integrate_scan = timed
    timers = _PartTimers() if parts else None
    sc = load_scenario(Path(name) if name.endswith((".yaml", ".yml")) else SCENARIOS / f"{name}.yaml")
    t0 = time.perf_counter()
    run = run_mission(sc, seed=seed)
    wall = time.perf_counter() - t0
    dec = np.array(run.collector.decision_ms or [0.0])
    mp = np.array(spent or [0.0])
    n = min(len(dec), len(mp))
    both = dec[:n] + mp[:n]
    r = run.result
    return {"scenario": sc.name, "status": r["status"], "iterations": r["iterations"],
            "scout_distance_m": r["scout_distance_m"], "decision_p50_ms": float(np.percentile(dec, 50)),
            "decision_p95_ms": float(np.percentile(dec, 95)), "mapper_p50_ms": float(np.percentile(mp, 50)),
            "mapper_p95_ms": float(np.percentile(mp, 95)), "iteration_p95_ms": float(np.percentile(both, 95)),
            "wall_s": wall, "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "parts": {label: [len(v), float(np.mean(v)) if v else 0.0, float(np.percentile(v, 95)) if v else 0.0,
                              float(np.sum(v)) / max(1, len(dec))]
                      for label, v in timers.spent.items()} if timers else {}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["single_passage", "indoor", "urban_large"],
                    help="shipped scenario names or scenario YAML paths")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--parts", action="store_true", help="also time the parts of the planner's decisions")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_one(args.child, args.seed, args.parts)))
        return 0
    rows = []
    for name in args.scenarios:
        cmd = [sys.executable, "-m", "scoutworker.budgets.planner", "--child", name, "--seed", str(args.seed)]
        out = subprocess.run(cmd + (["--parts"] if args.parts else []), capture_output=True, text=True, check=True)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    head = ("scenario", "status", "iter", "D_term m", "decide p50", "decide p95", "mapper p95", "iter p95",
            "wall s", "peak MiB")
    print(" | ".join(head))
    for r in rows:
        print(" | ".join([r["scenario"], r["status"], str(r["iterations"]), f"{r['scout_distance_m']:.1f}",
                          f"{r['decision_p50_ms']:.1f}", f"{r['decision_p95_ms']:.1f}", f"{r['mapper_p95_ms']:.1f}",
                          f"{r['iteration_p95_ms']:.1f}", f"{r['wall_s']:.1f}", f"{r['peak_rss_mib']:.0f}"]))
    for r in rows:
        if r["parts"]:
            print(f"\n{r['scenario']}: part | calls | mean ms | p95 ms | ms per decision")
            for label, (calls, mean, p95, per) in r["parts"].items():
                print(f"{label} | {calls} | {mean:.2f} | {p95:.2f} | {per:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
