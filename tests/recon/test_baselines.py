"""Tests of the baseline viewpoint policies (NSGA-II tours, full exploration) and the method registry."""

from __future__ import annotations

import itertools
import random

import numpy as np
import pytest

from scoutworker.recon.baselines import (
    METHODS,
    FullExplorationPolicy,
    InvalidPairwiseDistances,
    NSGA2Policy,
    UnknownMethod,
    exploration_gains,
    make_policy,
    tour_objectives,
)
from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN
from scoutworker.recon.policies import Candidates, CostWeightedPolicy, GreedyPolicy


def on_a_line(x_m, ids, gains, *, provide_pairwise=True) -> Candidates:
    """Candidates on the x axis with the scout at x = 0; G_S distances are |x_i - x_j| [m]."""
    pts = np.r_[0.0, np.asarray(x_m, dtype=float)]
    matrix = np.abs(pts[:, None] - pts[None, :])
    poses = np.column_stack([pts[1:], np.zeros((len(x_m), 2))])
    return Candidates(np.asarray(ids), np.asarray(gains, dtype=float), matrix[0, 1:], poses,
                      pairwise_m=(lambda: matrix) if provide_pairwise else None)


def scattered(k: int, seed: int) -> Candidates:
    """K candidates scattered in a 20 m square, Euclidean distances (a metric, like G_S shortest paths)."""
    rng = np.random.default_rng(seed)
    pts = np.vstack([[0.0, 0.0], rng.uniform(-10.0, 10.0, size=(k, 2))])
    matrix = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    poses = np.column_stack([pts[1:], np.zeros(k)])
    return Candidates(np.arange(100, 100 + k), rng.uniform(0.1, 3.0, size=k), matrix[0, 1:], poses,
                      pairwise_m=lambda: matrix)


def dominates(a, b) -> bool:
    return a[0] >= b[0] and a[1] <= b[1] and (a[0] > b[0] or a[1] < b[1])


# Line fixture: A at 1 m (gain 1), B at 2 m (1), C at -3 m (2), D at 5 m (0.5); budget = max d* = 5 m.
LINE = dict(x_m=[1.0, 2.0, -3.0, 5.0], ids=[10, 11, 12, 13], gains=[1.0, 1.0, 2.0, 0.5])


def test_tour_objectives_cuts_at_budget():
    c = on_a_line(**LINE)
    tours = np.array([[0, 1, 2, 3],     # A, B (2 m), C would reach 7 m > 5 m
                      [0, 2, 1, 3],     # A, C: 1 + 4 = 5 m fits exactly
                      [3, 0, 1, 2],     # D alone: 5 m
                      [2, 0, 1, 3]])    # C (3 m), A would reach 7 m
    gain, travel, length = tour_objectives(c.pairwise_m(), c.gains, tours, budget_m=5.0)
    np.testing.assert_allclose(gain, [2.0, 3.0, 0.5, 2.0])
    np.testing.assert_allclose(travel, [2.0, 5.0, 5.0, 3.0])
    np.testing.assert_array_equal(length, [2, 2, 1, 1])


def test_tour_objectives_keeps_first_viewpoint_beyond_budget():
    c = on_a_line(**LINE)
    gain, travel, length = tour_objectives(c.pairwise_m(), c.gains, np.array([[3, 0, 1, 2]]), budget_m=1.0)
    assert (gain[0], travel[0], length[0]) == (0.5, 5.0, 1)


def test_pareto_front_is_the_hand_verified_front():
    front = NSGA2Policy(seed=0).pareto_front(on_a_line(**LINE))
    # worked out by hand over all 24 permutations: a tour never stops at A alone (any next stop is within 5 m),
    # so A-B (2, 2 m) and A-C (3, 5 m) dominate every other decoded tour
    assert front == [(2.0, 2.0, (0, 1)), (3.0, 5.0, (0, 2))]
    tours = [f[2] for f in front]
    assert (2,) not in tours            # C alone: (2, 3 m), dominated by A-B (2, 2 m)
    assert (0, 1, 3) not in tours       # A-B-D: (2.5, 5 m), dominated by A-C (3, 5 m)
    assert (1, 0) not in tours          # B-A: (2, 3 m), dominated by A-B


def test_pareto_front_is_non_dominated_and_consistent():
    c = scattered(10, seed=3)
    matrix = c.pairwise_m()
    front = NSGA2Policy(seed=1).pareto_front(c)
    assert len(front) >= 2
    for i, a in enumerate(front):
        assert not any(dominates(b, a) for j, b in enumerate(front) if j != i)
        stops = np.r_[0, np.asarray(a[2]) + 1]
        assert a[1] == pytest.approx(matrix[stops[:-1], stops[1:]].sum())
        assert a[0] == pytest.approx(c.gains[list(a[2])].sum())
        assert a[1] <= matrix[0, 1:].max() + 1e-9 or len(a[2]) == 1
    assert len({f[2] for f in front}) == len(front)


def test_pareto_front_matches_brute_force_on_seven_candidates():
    c = scattered(7, seed=5)
    matrix = c.pairwise_m()
    perms = np.array(list(itertools.permutations(range(7))))         # 5040 tours, decoded at once
    gain, travel, length = tour_objectives(matrix, c.gains, perms, budget_m=matrix[0, 1:].max())
    decoded = {tuple(p[:n].tolist()): (g, t) for p, g, t, n in zip(perms, gain, travel, length)}
    best = {tour for tour, ob in decoded.items() if not any(dominates(other, ob) for other in decoded.values())}
    front = NSGA2Policy(seed=0).pareto_front(c)
    assert {f[2] for f in front} == best
    for g, t, tour in front:
        assert (g, t) == pytest.approx(decoded[tour])


def test_pareto_front_uses_only_the_best_candidates_by_gain():
    # max_candidates=2 keeps C (gain 2) and, of the tie A/B at gain 1, B (lower node id 10)
    c = on_a_line(x_m=LINE["x_m"], ids=[11, 10, 12, 13], gains=LINE["gains"])
    front = NSGA2Policy(seed=0, max_candidates=2).pareto_front(c)
    assert front == [(1.0, 2.0, (1,)), (2.0, 3.0, (2,))]       # budget 3 m: neither pair fits


def test_select_executes_first_viewpoint_of_max_gain_per_metre_tour():
    # A at 1 m (gain 2); B at -2 m and C at -2.5 m (gain 3 each); budget 2.5 m.
    # Front: A (2, 1 m) rate 2; B (3, 2 m) rate 1.5; B-C (6, 2.5 m) rate 2.4 -> drive to B.
    c = on_a_line(x_m=[1.0, -2.0, -2.5], ids=[0, 1, 2], gains=[2.0, 3.0, 3.0])
    policy = NSGA2Policy(seed=0)
    assert policy.pareto_front(c) == [(2.0, 1.0, (0,)), (3.0, 2.0, (1,)), (6.0, 2.5, (1, 2))]
    assert policy.select(c) == 1
    assert CostWeightedPolicy(eta=5.0).select(c) == 0          # ours: 1/11 < 2/16, so the rules really differ


def test_select_is_deterministic_for_a_seed_and_leaves_global_random_alone():
    c = scattered(12, seed=5)
    random.seed(1234)
    state = random.getstate()
    a, b = NSGA2Policy(seed=7), NSGA2Policy(seed=7)
    front_a, pick_a = a.pareto_front(c), a.select(c)
    assert random.getstate() == state
    assert b.pareto_front(c) == front_a
    assert b.select(c) == pick_a
    assert isinstance(pick_a, int) and 0 <= pick_a < len(c)
    assert pick_a in {f[2][0] for f in front_a}


def test_select_trivial_cases_need_no_tour_search():
    assert NSGA2Policy().select(on_a_line([], [], [])) is None
    assert NSGA2Policy().select(on_a_line([4.0], [9], [1.0], provide_pairwise=False)) == 0


def test_missing_or_malformed_pairwise_distances_raise():
    with pytest.raises(InvalidPairwiseDistances, match="not provided"):
        NSGA2Policy().select(on_a_line(**LINE, provide_pairwise=False))
    c = on_a_line(**LINE)
    bad = Candidates(c.ids, c.gains, c.distances_m, c.poses, pairwise_m=lambda: np.zeros((3, 3)))
    with pytest.raises(InvalidPairwiseDistances, match=r"expected shape \(5, 5\)"):
        NSGA2Policy().select(bad)
    inf = c.pairwise_m().copy()
    inf[1, 2] = np.inf
    with pytest.raises(InvalidPairwiseDistances, match="finite"):
        NSGA2Policy().select(Candidates(c.ids, c.gains, c.distances_m, c.poses, pairwise_m=lambda: inf))


@pytest.mark.parametrize("kwargs", [dict(population=10), dict(population=0), dict(generations=-1),
                                    dict(max_candidates=0), dict(budget_factor=0.5)])
def test_nsga2_rejects_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        NSGA2Policy(**kwargs)


def test_exploration_gains_counts_unknown_cells_seen():
    grid = np.array([[UNKNOWN, FREE, UNKNOWN],
                     [OCCUPIED, UNKNOWN, FREE]], dtype=np.int8)        # flat 0, 2, 4 unknown
    cells = np.array([0, 1, 2, 3, 4, 5, 1, 0, 4])
    owner = np.array([0, 0, 0, 0, 1, 1, 1, 3, 3])                      # node 2 sees nothing
    gains = exploration_gains(grid, cells, owner, n_nodes=5)
    np.testing.assert_array_equal(gains, [2.0, 1.0, 0.0, 2.0, 0.0])
    assert exploration_gains(grid, np.empty(0, int), np.empty(0, int), 3).tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="same shape"):
        exploration_gains(grid, cells, owner[:-1], n_nodes=5)


def test_full_exploration_trades_unknown_cells_against_travel():
    # 1 m / (1 + 5*10) = 0.0196 beats 6 m / (1 + 5*12) = 0.098, although greedy takes the 12-cell view
    c = Candidates(np.array([4, 7]), np.array([10.0, 12.0]), np.array([1.0, 6.0]), np.zeros((2, 3)))
    assert FullExplorationPolicy(eta=5.0).select(c) == 0
    assert GreedyPolicy().select(c) == 1
    assert FullExplorationPolicy().select(Candidates(np.empty(0), np.empty(0), np.empty(0), np.empty((0, 3)))) \
        is None


def test_make_policy_names_and_parameters():
    names = {m: make_policy(m, eta=2.0, seed=4).name for m in METHODS}
    assert names == {"ours": "ours", "greedy": "greedy", "nsga2": "nsga2", "worker-as-scout": "ours",
                     "worker-as-scout-paper": "ours", "full": "full"}
    assert make_policy("ours", eta=2.0, seed=0).eta == 2.0
    assert make_policy("full", eta=3.0, seed=0).eta == 3.0
    assert make_policy("nsga2", eta=2.0, seed=4).seed == 4
    assert type(make_policy("worker-as-scout", eta=2.0, seed=0)) is CostWeightedPolicy


def test_make_policy_unknown_method_lists_valid_names():
    with pytest.raises(ValueError) as err:
        make_policy("apn", eta=5.0, seed=0)
    assert isinstance(err.value, UnknownMethod)
    assert str(err.value) == ("unknown method 'apn'; valid methods: ours, greedy, nsga2, worker-as-scout, "
                              "worker-as-scout-paper, full")


def test_what_each_method_is_is_said_once():
    from scoutworker.recon.baselines import METHOD_TABLE, METHODS, UnknownMethod, make_policy, method_of
    from scoutworker.recon.policies import CostWeightedPolicy, GreedyPolicy

    assert METHODS == tuple(METHOD_TABLE) and len(set(METHODS)) == len(METHODS)
    assert {m for m in METHODS if method_of(m).worker_explores} == {"worker-as-scout", "worker-as-scout-paper"}
    assert {m for m in METHODS if method_of(m).paper_variant} == {"worker-as-scout-paper"}
    assert {m for m in METHODS if method_of(m).explore_all} == {"full"}
    for name in ("ours", "worker-as-scout", "worker-as-scout-paper"):
        assert type(make_policy(name, eta=1.0, seed=0)) is CostWeightedPolicy
    assert type(make_policy("greedy", eta=1.0, seed=0)) is GreedyPolicy
    with pytest.raises(UnknownMethod, match="unknown method 'nope'"):
        method_of("nope")


def test_the_front_does_not_change_while_another_thread_draws_from_the_global_random():
    """A Dask worker's event loop draws from the global ``random`` while a mission runs: the decision must not
    depend on it (before, DEAP drew from the global generator and the same mission gave other tours there), and
    the global stream is left as it was."""
    import random
    import threading

    c = scattered(14, seed=4)
    policy = dict(seed=2, population=8, generations=3)       # a front far from converged: it shows every draw
    alone = NSGA2Policy(**policy).pareto_front(c)
    stop = threading.Event()

    def draw() -> None:
        while not stop.is_set():
            random.random()

    import sys
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)                             # the threads take turns often: the draws interleave
    other = threading.Thread(target=draw, daemon=True)
    other.start()
    try:
        busy = [NSGA2Policy(**policy).pareto_front(c) for _ in range(20)]
    finally:
        stop.set()
        other.join()
        sys.setswitchinterval(interval)
    assert busy == [alone] * 20
    random.seed(123)
    NSGA2Policy(**policy).pareto_front(c)
    after = random.random()
    random.seed(123)
    assert after == random.random()
