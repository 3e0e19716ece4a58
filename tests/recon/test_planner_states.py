"""ScoutPlanner.decide as a state machine, on hand-built maps: its phases, the transition, and every termination
reason (scoutworker.recon.planner.Termination), each reached for the reason it names."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from scoutworker.recon.footprint import Disk, Rectangle
from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec
from scoutworker.recon.planner import (
    REASONS,
    Components,
    Decision,
    DecisionKind,
    PlannerConfig,
    ScoutPlanner,
    Termination,
)
from scoutworker.recon.policies import CostWeightedPolicy
from scoutworker.recon.scout_graph import SensorModel

SPEC = GridSpec(50, 80, 0.2)                        # 16 x 10 m
START, GOAL = (2.0, 5.0), (7.0, 5.0)              # 5 m apart: within the validator's reach (2 x 3 m sensor range)
CONFIG = PlannerConfig(planning_beams=90)


def _planner(config: PlannerConfig = CONFIG, goals=(GOAL,)) -> ScoutPlanner:
    return ScoutPlanner(SPEC, Disk(0.3), SensorModel(3.0, 2 * math.pi, 90), Rectangle(1.0, 0.6), START, list(goals),
                        (*START, 0.0), config, CostWeightedPolicy(), seed=0)


def _known(p: ScoutPlanner, grid: np.ndarray) -> None:
    """Hand the planner the whole map ``grid`` as one patch."""
    p.observe(p.apply_patch(0, 0, grid.astype(np.int8)))


def _free() -> np.ndarray:
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)
    grid[[0, -1], :] = OCCUPIED
    grid[:, [0, -1]] = OCCUPIED
    return grid


def _apart() -> Components:
    """The validator's verdict: the worker start (with the scout's start node) and the goal in two components."""
    return Components(node_ids=np.array([0]), labels=np.array([0]), goal_labels=np.array([0, 1]),
                      all_connected=False)


def _in_phase_2(config: PlannerConfig = CONFIG, grid: np.ndarray | None = None) -> ScoutPlanner:
    p = _planner(config)
    _known(p, _free() if grid is None else grid)
    assert p.decide().kind is DecisionKind.COMPONENTS and p.phase == 2
    return p


def test_decisions_are_typed_and_checked():
    assert Decision("components").kind is DecisionKind.COMPONENTS == "components"
    assert Decision("finish", reason="validated").reason is Termination.VALIDATED
    assert REASONS == {"validated": 0, "no_positive_gain_viewpoint": 1, "reconnection_attempts_exhausted": 2,
                       "iteration_cap": 3, "infeasible_proven": 4}
    with pytest.raises(ValueError):
        Decision("finish")                                     # a finish names its reason
    with pytest.raises(ValueError):
        Decision("finish", reason="bored")
    with pytest.raises(ValueError):
        Decision("goal")                                       # a goal names its node and path
    with pytest.raises(ValueError):
        Decision("components", reason="validated")


def test_phase_1_drives_towards_the_route_while_its_corridor_is_unseen():
    p = _planner()
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    grid[15:35, 5:15] = FREE                                  # the start's surroundings only
    _known(p, grid)
    d = p.decide()
    assert d.kind is DecisionKind.GOAL and p.phase == 1 and 0.0 < p.coverage < CONFIG.coverage_threshold
    assert d.node_id != p.current and np.allclose(d.path[-1], p.graph.poses[d.node_id])
    x, y = d.path[-1, :2]
    assert x > START[0]                                        # towards the goal, along the straight segment


def test_a_seen_corridor_ends_phase_1_and_phase_2_first_asks_for_the_components():
    p = _planner()
    _known(p, _free())
    assert p.coverage == 0.0
    d = p.decide()
    assert d.kind is DecisionKind.COMPONENTS and p.phase == 2 and p.coverage == 1.0
    assert p.decide().kind is DecisionKind.COMPONENTS             # no components handed over: asks again
    assert p.decide(None).kind is DecisionKind.COMPONENTS


def test_joined_goals_end_validated():
    p = _in_phase_2()
    joined = dataclasses.replace(_apart(), goal_labels=np.array([0, 0]), all_connected=True)
    d = p.decide(joined)
    assert (d.kind, d.reason) == (DecisionKind.FINISH, Termination.VALIDATED)


def test_a_wall_across_the_map_ends_infeasible_proven():
    wall = _free()
    wall[:, 22] = OCCUPIED                                     # x = 4.4 m: between the start and the goal
    p = _planner()
    _known(p, wall)
    p.phase = 2                                                # the segment is refuted; Phase 2 decides
    d = p.decide(_apart())
    assert (d.kind, d.reason) == (DecisionKind.FINISH, Termination.INFEASIBLE_PROVEN)
    assert p.proven_pairs == [(0, 1)]
    (r0, c0), (r1, c1) = SPEC.cell_of(*START), SPEC.cell_of(*GOAL)
    assert p.proof_labels[r0, c0] != p.proof_labels[r1, c1] and p.proof_labels[r0, c0] > 0


def test_nothing_left_to_observe_ends_without_a_positive_gain_viewpoint():
    p = _in_phase_2()
    d = p.decide(_apart())                                     # the map is known: no viewpoint sees anything new
    assert (d.kind, d.reason) == (DecisionKind.FINISH, Termination.NO_POSITIVE_GAIN_VIEWPOINT)


def test_phase_2_off_ends_at_the_transition_without_a_positive_gain_viewpoint():
    p = _in_phase_2(dataclasses.replace(CONFIG, phase2=False))
    d = p.decide(_apart())
    assert (d.kind, d.reason) == (DecisionKind.FINISH, Termination.NO_POSITIVE_GAIN_VIEWPOINT)


@pytest.mark.parametrize("progress_attempts", [True, False])
def test_observations_without_progress_within_reach_exhaust_the_attempts(progress_attempts):
    """Both attempt rules: the components within bridging reach, the same verdict again and nothing observed
    count one failed attempt per decision; the budget spent, the validator's final build is asked for once
    (``thorough_before_giving_up``), and the same verdict again ends the mission."""
    config = dataclasses.replace(CONFIG, max_reconnect_attempts=2, progress_attempts=progress_attempts)
    p = _in_phase_2(config)
    decisions = [p.decide(_apart()) for _ in range(5)]
    reasons = [d.reason for d in decisions]
    assert Termination.RECONNECTION_ATTEMPTS_EXHAUSTED in reasons
    first = reasons.index(Termination.RECONNECTION_ATTEMPTS_EXHAUSTED)
    assert p._p2.failed_attempts >= config.max_reconnect_attempts
    assert [d.kind for d in decisions[:first]].count(DecisionKind.THOROUGH) == 1
    assert all(d.reason is Termination.NO_POSITIVE_GAIN_VIEWPOINT for d in decisions[:first]
               if d.kind is not DecisionKind.THOROUGH)


def test_components_farther_apart_than_the_reach_count_no_attempt():
    """Beyond the validator's bridging reach the scout is still searching for a detour: no attempt counts."""
    config = dataclasses.replace(CONFIG, max_reconnect_attempts=1)
    p = _planner(config, goals=((14.0, 5.0),))                 # 12 m from the start: beyond 2 x 3 m
    _known(p, _free())
    assert p.decide().kind is DecisionKind.COMPONENTS
    reasons = {p.decide(_apart()).reason for _ in range(4)}
    assert reasons == {Termination.NO_POSITIVE_GAIN_VIEWPOINT} and p._p2.failed_attempts == 0


def test_the_decision_budget_ends_the_mission_in_any_phase():
    config = dataclasses.replace(CONFIG, max_iterations=2)
    p = _planner(config)
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    grid[15:35, 5:15] = FREE
    _known(p, grid)
    for _ in range(2):
        d = p.decide()
        assert d.kind is DecisionKind.GOAL
        p.arrive(d.node_id)
    d = p.decide()
    assert (d.kind, d.reason) == (DecisionKind.FINISH, Termination.ITERATION_CAP) and p.phase == 1
    assert p.iterations == p.cap == 2


def test_a_refused_motion_counts_as_a_decision_and_its_node_is_not_chosen_again():
    p = _planner()
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    grid[15:35, 5:15] = FREE
    _known(p, grid)
    d = p.decide()
    p.refuse(d.node_id)
    assert p.iterations == 1 and p.current == 0 and p.graph.visited[d.node_id]
    assert p.decide().node_id != d.node_id


def test_the_default_budget_scales_with_the_map():
    from scoutworker.recon.planner import decision_budget
    assert decision_budget(SPEC, 3.0, 1.0) == 300                             # a small map: the floor
    big = GridSpec(2000, 2000, 0.5)                                           # 1 km x 1 km
    assert decision_budget(big, 5.0, 1.0) == math.ceil(1000 * 1000 / 5.0)


@pytest.mark.parametrize("ends", [True, False])
def test_a_refuted_segment_ends_phase_1_unless_told_to_cover_the_others(ends):
    """Two segments: the first crosses an observed wall (refuted), the second's corridor is unseen. With
    ``phase1_ends_at_refutation`` Phase 2 takes over at once; without it Phase 1 goes to look at the second."""
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    grid[5:45, 2:40] = FREE                                   # the start's side, 0.4-8 m
    grid[20:30, 30] = OCCUPIED                                # a wall across the first segment, at x = 6 m
    p = _planner(dataclasses.replace(CONFIG, phase1_ends_at_refutation=ends), goals=(GOAL, (14.0, 5.0)))
    _known(p, grid)
    assert p.corridor.refuted(p.grid).tolist() == [True, False]
    d = p.decide()
    if ends:
        assert d.kind is DecisionKind.COMPONENTS and p.phase == 2
    else:
        assert d.kind is DecisionKind.GOAL and p.phase == 1 and p.coverage < CONFIG.coverage_threshold
