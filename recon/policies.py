"""Viewpoint-selection policies: the planner hands them the candidates, they pick the next best view."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class Candidates:
    """The NBV candidates N = {v : not visited, psi_v > 0, reachable} of one decision.

    ``ids`` node ids, ``gains`` psi_v, ``distances_m`` d*(v) through G_S from the scout's node, ``poses`` (K, 3).
    ``pairwise_m`` (optional, lazily provided) returns the (K+1, K+1) G_S distance matrix between the scout's node
    (index 0) and the candidates, for policies that plan tours.
    """

    ids: np.ndarray
    gains: np.ndarray
    distances_m: np.ndarray
    poses: np.ndarray
    pairwise_m: object = field(default=None, compare=False)

    def __len__(self) -> int:
        return int(self.ids.shape[0])


class ViewpointPolicy(Protocol):
    """Chooses one candidate index, or None to decline (no viewpoint worth visiting)."""

    name: str

    def select(self, candidates: Candidates) -> int | None: ...


class CostWeightedPolicy:
    """Ours: v* = argmin_v J(v) = d*(v) / (1 + eta psi_v) (eq. planner). Ties go to the lowest node id."""

    name = "ours"

    def __init__(self, eta: float = 5.0):
        self.eta = float(eta)

    def select(self, candidates: Candidates) -> int | None:
        if len(candidates) == 0:
            return None
        cost = candidates.distances_m / (1.0 + self.eta * candidates.gains)
        order = np.lexsort((candidates.ids, cost))
        return int(order[0])


class GreedyPolicy:
    """Greedy baseline: the reachable viewpoint with the largest immediate gain; travel is ignored.

    Ties go to the nearer candidate, then the lowest id, so the choice is deterministic.
    """

    name = "greedy"

    def select(self, candidates: Candidates) -> int | None:
        if len(candidates) == 0:
            return None
        order = np.lexsort((candidates.ids, candidates.distances_m, -candidates.gains))
        return int(order[0])
