"""Tests of scoutworker.recon.policies: J(v) = d*(v) / (1 + eta psi_v) and the greedy baseline, ties included."""

from __future__ import annotations

import numpy as np

from scoutworker.recon.policies import Candidates, CostWeightedPolicy, GreedyPolicy


def _candidates(ids, gains, distances) -> Candidates:
    ids = np.asarray(ids, dtype=np.int64)
    return Candidates(ids, np.asarray(gains, dtype=float), np.asarray(distances, dtype=float),
                      np.zeros((ids.shape[0], 3)))


def test_candidates_length():
    assert len(_candidates([4, 9], [1.0, 2.0], [1.0, 1.0])) == 2
    assert len(_candidates([], [], [])) == 0


def test_cost_weighted_policy_picks_the_argmin_of_j():
    # J = 4 / (1 + 5 * 1) = 0.667, 2 / (1 + 5 * 0.1) = 1.333, 10 / (1 + 5 * 3) = 0.625
    c = _candidates([7, 3, 12], [1.0, 0.1, 3.0], [4.0, 2.0, 10.0])
    assert CostWeightedPolicy(eta=5.0).select(c) == 2
    # eta = 0: distance alone decides
    assert CostWeightedPolicy(eta=0.0).select(c) == 1
    # eta = 1: J = 2.0, 1.818, 2.5
    assert CostWeightedPolicy(eta=1.0).select(c) == 1


def test_cost_weighted_policy_prefers_a_far_high_gain_viewpoint():
    # J = 1 / (1 + 5 * 0.01) = 0.952 near, 20 / (1 + 5 * 10) = 0.392 far
    c = _candidates([0, 1], [0.01, 10.0], [1.0, 20.0])
    assert CostWeightedPolicy(eta=5.0).select(c) == 1
    assert CostWeightedPolicy(eta=0.5).select(c) == 0        # 0.995 vs 3.333


def test_cost_weighted_policy_ties_go_to_the_lowest_node_id():
    # J = 3 / 3 = 2 / 2 = 5 / 5 = 1 exactly (eta 4, gains 0.5, 0.25, 1.0)
    c = _candidates([8, 5, 6], [0.5, 0.25, 1.0], [3.0, 2.0, 5.0])
    np.testing.assert_array_equal(c.distances_m / (1 + 4.0 * c.gains), [1.0, 1.0, 1.0])
    assert CostWeightedPolicy(eta=4.0).select(c) == 1        # node 5
    c = _candidates([8, 6, 5], [0.5, 0.25, 1.0], [3.0, 2.0, 5.0])
    assert CostWeightedPolicy(eta=4.0).select(c) == 2        # node 5 again, now last


def test_cost_weighted_policy_declines_without_candidates():
    assert CostWeightedPolicy().select(_candidates([], [], [])) is None
    assert CostWeightedPolicy().eta == 5.0 and CostWeightedPolicy().name == "ours"


def test_greedy_policy_picks_the_largest_gain():
    c = _candidates([7, 3, 12], [1.0, 0.1, 3.0], [0.5, 0.2, 30.0])
    assert GreedyPolicy().select(c) == 2
    assert GreedyPolicy().name == "greedy"


def test_greedy_policy_ties_go_to_the_nearer_then_the_lowest_id():
    c = _candidates([4, 2, 9, 1], [2.0, 2.0, 2.0, 1.0], [3.0, 5.0, 3.0, 0.1])
    assert GreedyPolicy().select(c) == 0                     # node 4 and 9 tie at 3 m: id 4
    c = _candidates([4, 2, 9], [2.0, 2.0, 2.0], [3.0, 1.0, 3.0])
    assert GreedyPolicy().select(c) == 1                     # the nearest
    assert GreedyPolicy().select(_candidates([], [], [])) is None
