"""The methods of the benchmarks by name: plain data, imported by the command line without the planner."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Method:
    """What a method of the benchmarks is, in one place: its viewpoint policy
    (:func:`scoutworker.recon.baselines.make_policy`), whether the explorer is the worker itself (worker-as-scout:
    the planner plans and the simulator drives the worker's footprint), whether it follows the paper's words
    literally (the planner's ``PAPER_VARIANT``), and whether it explores everything instead of validating the
    route (``full``)."""

    name: str
    policy: str                         # "ours" (J = d* / (1 + eta psi)), "greedy", "nsga2" or "full"
    worker_explores: bool = False
    paper_variant: bool = False

    @property
    def explore_all(self) -> bool:
        """Full exploration: the planner supplies the exploration gains and skips the route phases."""
        return self.policy == "full"


#: Every method, by name (the ``method`` field of a result).
METHOD_TABLE: dict[str, Method] = {m.name: m for m in (
    Method("ours", "ours"),
    Method("greedy", "greedy"),
    Method("nsga2", "nsga2"),
    Method("worker-as-scout", "ours", worker_explores=True),
    Method("worker-as-scout-paper", "ours", worker_explores=True, paper_variant=True),
    Method("full", "full"),
)}

#: Method names accepted by :func:`make_policy` (the ``method`` field of a result).
METHODS = tuple(METHOD_TABLE)
