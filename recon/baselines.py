"""The paper's baseline viewpoint policies: NSGA-II tours, full (coverage) exploration, and the method registry."""

from __future__ import annotations

import logging
import random

import numpy as np

from .errors import ReconError
from .grid import UNKNOWN
from .methods import METHOD_TABLE, METHODS, Method  # noqa: F401  (re-exported: the one list of methods)
from .policies import Candidates, CostWeightedPolicy, GreedyPolicy, ViewpointPolicy

logger = logging.getLogger(__name__)



#: Probability that a pair of offspring undergoes ordered crossover (Deb et al. 2002 use 0.9).
CROSSOVER_PROB = 0.9

def _deap():
    """DEAP's ``creator`` and ``tools`` for the NSGA-II baseline, imported when it is first used (the ``bench``
    extra; a robot that runs the other methods does without it). DEAP registers fitness and individual classes
    globally in ``creator``; re-creating them warns, so guard."""
    try:
        from deap import base, creator, tools
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError("the nsga2 method needs DEAP: pip install 'scoutworker[bench]'",
                                  name="deap") from exc
    if not hasattr(creator, "ScoutTourFitness"):
        creator.create("ScoutTourFitness", base.Fitness, weights=(1.0, -1.0))     # maximise gain, minimise metres
    if not hasattr(creator, "ScoutTour"):
        creator.create("ScoutTour", list, fitness=creator.ScoutTourFitness)
    return creator, tools


def _deap_random_users() -> list:
    """The DEAP modules whose operators the baseline uses, each of which draws from its ``random`` name."""
    from deap.tools import crossover, emo, mutation, selection
    return [crossover, emo, mutation, selection]


class InvalidPairwiseDistances(ReconError):
    """The candidates' pairwise G_S distance matrix is missing or malformed."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(f"pairwise G_S distances: {reason}")


class UnknownMethod(ReconError, ValueError):
    """A method name that is not one of :data:`METHODS`."""

    def __init__(self, method: str):
        self.method = method
        super().__init__(f"unknown method {method!r}; valid methods: {', '.join(METHODS)}")


def tour_objectives(pairwise_m: np.ndarray, gains: np.ndarray, tours: np.ndarray,
                    budget_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode tours and evaluate both objectives for a whole population at once.

    ``pairwise_m`` is the (K+1, K+1) G_S distance matrix [m] with index 0 the scout's node, ``gains`` (K,) psi of
    the candidates, ``tours`` (P, K) permutations of 0..K-1. A tour starts at the scout's node and visits the
    candidates in order; it is cut after the longest prefix whose cumulative travel stays within ``budget_m``
    (never shorter than one viewpoint). Returns (accumulated gain (P,), travel [m] (P,), prefix length (P,)).
    """
    tours = np.asarray(tours, dtype=np.int64).reshape(len(tours), -1)
    stops = tours + 1                                              # candidate k is row/column k + 1
    prev = np.concatenate([np.zeros((stops.shape[0], 1), dtype=np.int64), stops[:, :-1]], axis=1)
    legs = pairwise_m[prev, stops]
    cumulative = np.cumsum(legs, axis=1)
    keep = cumulative <= budget_m * (1.0 + 1e-12) + 1e-12          # legs >= 0, so ``keep`` is a prefix mask
    keep[:, 0] = True
    gain = np.where(keep, gains[tours], 0.0).sum(axis=1)
    travel = np.where(keep, legs, 0.0).sum(axis=1)
    return gain, travel, keep.sum(axis=1)


class NSGA2Policy:
    """NSGA-II baseline (Deb et al. 2002, with DEAP) over a fixed-start open travelling-salesman problem.

    Each decision takes the ``max_candidates`` best candidates by gain (ties to the lowest node id); an individual
    is a permutation of them, decoded by :func:`tour_objectives`: the tour from the scout's node stops at the
    longest prefix whose G_S travel stays within the budget ``budget_factor * max_k d*(k)``, i.e. as far as the
    costliest direct trip to one of the K candidates. (With the full permutation the accumulated gain would be the
    same for every tour and the gain objective would be void.) Objectives: maximise the sum of psi over the prefix
    (overlapping views are counted twice: the gain model is per viewpoint), minimise its travel [m].

    Variation is ordered crossover (probability 0.9) and shuffle-index mutation (per-position probability 1/K);
    parents come from DCD tournaments and survivors from ``tools.selNSGA2``, as in DEAP's NSGA-II example.

    Executed solution: of the final first front, the tour with the largest gain per metre (zero travel with
    positive gain ranks first; ties go to the larger gain, then the shorter travel, then the lexicographically
    smallest tour); the scout drives to its FIRST viewpoint and the planner asks again after the observation.

    A decision is a pure function of the candidates and ``seed``: DEAP draws from a generator of the run's own,
    seeded with ``seed`` (:meth:`_evolve`), so other users of the global ``random`` do not change it; two NSGA-II
    decisions must not run at once in one process. Needs ``Candidates.pairwise_m`` whenever K >= 2.
    """

    name = "nsga2"

    def __init__(self, *, population: int = 40, generations: int = 30, seed: int = 0, max_candidates: int = 30,
                 budget_factor: float = 1.0):
        if population < 4 or population % 4:
            raise ValueError(f"population must be a positive multiple of 4 (DCD tournaments), got {population}")
        if generations < 0:
            raise ValueError(f"generations must be >= 0, got {generations}")
        if max_candidates < 1:
            raise ValueError(f"max_candidates must be >= 1, got {max_candidates}")
        if not budget_factor >= 1.0:
            raise ValueError(f"budget_factor must be >= 1 so every first hop fits, got {budget_factor}")
        self.population = int(population)
        self.generations = int(generations)
        self.seed = int(seed)
        self.max_candidates = int(max_candidates)
        self.budget_factor = float(budget_factor)

    def select(self, candidates: Candidates) -> int | None:
        """Index of the first viewpoint of the executed Pareto tour, or None without candidates."""
        if len(candidates) == 0:
            return None
        if len(candidates) == 1:
            return 0
        front = self.pareto_front(candidates)
        gain = np.array([f[0] for f in front])
        travel = np.array([f[1] for f in front])
        rate = np.where(travel > 0, gain / np.where(travel > 0, travel, 1.0), np.where(gain > 0, np.inf, 0.0))
        # ``front`` is sorted by (travel, -gain, tour), so the first maximum of (rate, gain) breaks ties as documented
        best = max(range(len(front)), key=lambda i: (rate[i], gain[i], -i))
        logger.debug("nsga2: front of %d tours, executing %s (gain %.3f, %.2f m)", len(front), front[best][2],
                     gain[best], travel[best])
        return int(front[best][2][0])

    def pareto_front(self, candidates: Candidates) -> list[tuple[float, float, tuple[int, ...]]]:
        """The first non-dominated front of the final population as (gain, travel [m], tour) triples.

        ``tour`` is the executed prefix as indices into ``candidates``; duplicates of one prefix appear once; the
        list is sorted by travel, then by decreasing gain, then by tour.
        """
        k_all = len(candidates)
        if k_all == 0:
            return []
        subset = np.lexsort((candidates.ids, -candidates.gains))[:self.max_candidates]
        gains = np.asarray(candidates.gains, dtype=float)[subset]
        if subset.size == 1:                                       # one viewpoint: the only tour, no search
            return [(float(gains[0]), float(candidates.distances_m[subset[0]]), (int(subset[0]),))]
        matrix = self._pairwise(candidates)[np.ix_(np.r_[0, subset + 1], np.r_[0, subset + 1])]
        budget_m = self.budget_factor * float(matrix[0, 1:].max())
        final = self._evolve(matrix, gains, budget_m)
        _, tools = _deap()
        first = tools.sortNondominated(final, len(final), first_front_only=True)[0]
        _, _, length = tour_objectives(matrix, gains, np.array(first), budget_m)
        unique: dict[tuple[int, ...], tuple[float, float]] = {}
        for ind, n in zip(first, length):
            unique[tuple(int(subset[i]) for i in ind[:n])] = ind.fitness.values
        return sorted(((g, t, tour) for tour, (g, t) in unique.items()), key=lambda f: (f[1], -f[0], f[2]))

    # -- internals ---------------------------------------------------------------------------------------------
    @staticmethod
    def _pairwise(candidates: Candidates) -> np.ndarray:
        if not callable(candidates.pairwise_m):
            raise InvalidPairwiseDistances("Candidates.pairwise_m is not provided (the nsga2 policy plans tours)")
        matrix = np.asarray(candidates.pairwise_m(), dtype=float)
        expected = (len(candidates) + 1, len(candidates) + 1)
        if matrix.shape != expected:
            raise InvalidPairwiseDistances(f"expected shape {expected}, got {matrix.shape}")
        if not np.isfinite(matrix).all() or (matrix < 0).any():
            raise InvalidPairwiseDistances("entries must be finite and non-negative (all candidates are reachable)")
        return matrix

    def _evolve(self, matrix: np.ndarray, gains: np.ndarray, budget_m: float) -> list:
        """Run NSGA-II on a generator of its own, seeded for the run; returns the final population.

        DEAP's operators draw from the ``random`` their modules imported; for the run those names point at this
        generator, so another thread drawing from the global ``random`` meanwhile (a Dask worker's event loop)
        cannot change the tours, and the global stream is left as it was."""
        creator, tools = _deap()
        k = gains.shape[0]
        rng = random.Random(self.seed)
        modules = _deap_random_users()
        saved = [m.random for m in modules]
        for m in modules:
            m.random = rng
        try:
            pop = [creator.ScoutTour(rng.sample(range(k), k)) for _ in range(self.population)]
            self._evaluate(pop, matrix, gains, budget_m)
            pop = tools.selNSGA2(pop, self.population)             # assigns the crowding distances
            for _ in range(self.generations):
                offspring = [creator.ScoutTour(ind) for ind in tools.selTournamentDCD(pop, self.population)]
                for a, b in zip(offspring[::2], offspring[1::2]):
                    if rng.random() <= CROSSOVER_PROB:
                        tools.cxOrdered(a, b)
                    tools.mutShuffleIndexes(a, indpb=1.0 / k)
                    tools.mutShuffleIndexes(b, indpb=1.0 / k)
                self._evaluate(offspring, matrix, gains, budget_m)
                pop = tools.selNSGA2(pop + offspring, self.population)
        finally:
            for m, before in zip(modules, saved):
                m.random = before
        return pop

    @staticmethod
    def _evaluate(individuals: list, matrix: np.ndarray, gains: np.ndarray, budget_m: float) -> None:
        gain, travel, _ = tour_objectives(matrix, gains, np.array(individuals), budget_m)
        for ind, g, t in zip(individuals, gain.tolist(), travel.tolist()):
            ind.fitness.values = (g, t)


def exploration_gains(grid: np.ndarray, vis_cells: np.ndarray, vis_owner: np.ndarray, n_nodes: int) -> np.ndarray:
    """APN-style coverage gain |Vis(v) ∩ unknown| [cells] of every node, with one bincount.

    ``vis_cells``/``vis_owner`` are every Vis(v) concatenated (flat cell indices into ``grid``) with the owning
    node id, as :meth:`ScoutGraph.vis_index` returns them. Returns (n_nodes,) float counts.
    """
    vis_cells = np.asarray(vis_cells, dtype=np.int64)
    vis_owner = np.asarray(vis_owner, dtype=np.int64)
    if vis_cells.shape != vis_owner.shape:
        raise ValueError(f"vis_cells {vis_cells.shape} and vis_owner {vis_owner.shape} must have the same shape")
    unknown = np.asarray(grid).reshape(-1)[vis_cells] == UNKNOWN
    return np.bincount(vis_owner, weights=unknown.astype(float), minlength=n_nodes)[:n_nodes]


class FullExplorationPolicy(CostWeightedPolicy):
    """Full-exploration baseline (APN-style, Vutetakis et al. 2025): coverage-driven frontier exploration.

    The difference from ours is the objective, not the selection rule: the planner feeds it
    :func:`exploration_gains` (unknown cells each viewpoint would observe, the same unit as the coverage tier
    psi_C) instead of the task-aware gains, and it keeps selecting argmin d*(v) / (1 + eta psi_v) until no
    reachable viewpoint observes an unknown cell. Keeping our cost-weighted rule is our reading of "APN-style":
    APN likewise trades information against the graph travel cost, and it isolates the effect of the gain.
    """

    name = "full"


def check_method(method: str) -> None:
    """Raise ModuleNotFoundError (``name`` the module) when the method needs a package this installation left
    out: the nsga2 baseline needs DEAP (the ``bench`` extra)."""
    if method == "nsga2":
        _deap()


def method_of(name: str) -> Method:
    """The :class:`Method` of a name of :data:`METHODS`; :class:`UnknownMethod` otherwise."""
    try:
        return METHOD_TABLE[name]
    except KeyError:
        raise UnknownMethod(name) from None


def make_policy(method: str, *, eta: float, seed: int) -> ViewpointPolicy:
    """The viewpoint policy of a method of :data:`METHODS`.

    "worker-as-scout" uses our policy (its difference, the scout footprint, is set by the mission), so its
    policy's ``name`` is "ours"; "full" needs the planner to supply :func:`exploration_gains`.
    """
    policy = method_of(method).policy
    if policy == "ours":
        return CostWeightedPolicy(eta=eta)
    if policy == "greedy":
        return GreedyPolicy()
    if policy == "nsga2":
        check_method(method)                          # here, not mid-mission
        return NSGA2Policy(seed=seed)
    if policy == "full":
        return FullExplorationPolicy(eta=eta)
    raise ValueError(f"method {method!r}: no policy {policy!r}")
