"""Tests of scoutworker.recon.planner.ScoutPlanner: the map state it keeps incrementally and the gains it scores."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoutworker.recon.footprint import Disk, Rectangle
from scoutworker.recon.gains import viewpoint_gains
from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec, frontier_mask
from scoutworker.recon.planner import PlannerConfig, ScoutPlanner
from scoutworker.recon.policies import CostWeightedPolicy
from scoutworker.recon.scout_graph import SensorModel

SPEC = GridSpec(60, 80, 0.2)


def _planner(seed: int = 0, **settings) -> ScoutPlanner:
    return ScoutPlanner(SPEC, Disk(0.3), SensorModel(3.0, 2 * math.pi, 90), Rectangle(1.0, 0.6),
                        (2.0, 2.0), [(14.0, 10.0)], (2.0, 2.0, 0.0), PlannerConfig(planning_beams=90, **settings),
                        CostWeightedPolicy(), seed=seed)


def _world(seed: int, p_occupied: float = 0.08) -> np.ndarray:
    rng = np.random.default_rng(seed)
    world = np.where(rng.random(SPEC.shape) < p_occupied, OCCUPIED, FREE).astype(np.int8)
    world[5:15, 5:15] = FREE
    return world


def _reveal(p: ScoutPlanner, world: np.ndarray, rng: np.random.Generator, p_seen: float = 0.7) -> None:
    """One map patch: a random block of the world becomes known (each cell with probability ``p_seen``)."""
    h, w = rng.integers(3, 25, 2)
    r0, c0 = rng.integers(0, SPEC.rows - h), rng.integers(0, SPEC.cols - w)
    cells = p.grid[r0:r0 + h, c0:c0 + w].copy()
    seen = rng.random(cells.shape) < p_seen
    cells[seen] = world[r0:r0 + h, c0:c0 + w][seen]
    p.observe(p.apply_patch(int(r0), int(c0), cells))


def test_frontier_and_informative_cells_are_kept_exactly_patch_by_patch():
    p, world, rng = _planner(), _world(1), np.random.default_rng(2)
    for _ in range(25):
        _reveal(p, world, rng)
        frontier = frontier_mask(p.grid)
        np.testing.assert_array_equal(p.frontier, frontier)
        np.testing.assert_array_equal(p.frontier_flat, np.flatnonzero(frontier))
        np.testing.assert_array_equal(p.informative, ((p.grid == UNKNOWN) | frontier).reshape(-1).astype(np.float32))


def test_the_informative_node_test_is_recomputed_when_the_map_or_the_graph_changes():
    p, world, rng = _planner(), _world(3), np.random.default_rng(4)
    for _ in range(6):
        _reveal(p, world, rng)
        got = p._informative_nodes()
        assert p._informative_nodes() is got                       # one product per map version and graph
        np.testing.assert_array_equal(got, (p.graph.vis_matrix() @ p.informative) > 0)
    p.graph.add_node((3.0, 3.0, 0.0))                              # a new graph: a new test, one row longer
    assert p._informative_nodes().shape == (len(p.graph),)


def test_gains_scored_on_some_rows_equal_the_whole_graph_scored_at_those_rows():
    p, world, rng = _planner(), _world(5, p_occupied=0.01), np.random.default_rng(6)
    for _ in range(12):
        _reveal(p, world, rng, p_seen=1.0)
    assert len(p.graph) > 10
    targets = p.corridor.targets(p.grid)
    assert targets.size
    m, xy = p.graph.vis_matrix(), p.graph.poses[:, :2]
    kw = dict(beta=1.0, gamma=0.7, coverage_tier=True, with_tier=True, facing_range_m=3.0)
    whole = viewpoint_gains(p.grid, SPEC, m, len(p.graph), xy, p.frontier_flat, targets, **kw)
    rows = np.flatnonzero(rng.random(len(p.graph)) < 0.5)
    part = viewpoint_gains(p.grid, SPEC, m, rows.size, xy[rows], p.frontier_flat, targets, rows=rows,
                           informative=p._informative_nodes(), **kw)
    for a, b in zip(whole, part):
        np.testing.assert_array_equal(a[rows], b)
    assert (whole[0] > 0).any()


def _homes_planner(geodesic: bool) -> ScoutPlanner:
    """A hand-built G_S (the worker start is (2, 2), the goal (14, 10)): a wall along x = 8 m with its only
    door at the top. Nodes 1-3 run left of the wall up to the door, 4-6 right of it from the door down."""
    import dataclasses
    p = _planner()
    p.config = dataclasses.replace(p.config, geodesic_homes=geodesic)
    for x, y in [(4.0, 6.0), (6.0, 10.0), (7.5, 11.5), (9.0, 11.5), (9.2, 6.0), (16.0, 2.0)]:
        p.graph.add_node((x, y, 0.0))
    for u in range(6):
        p.graph.add_edge(u, u + 1)
    return p


def _two_components():
    from scoutworker.recon.planner import Components
    # worker vertices: node 1 in the start's component (label 0), node 6 in the goal's (label 1)
    return Components(node_ids=np.array([1, 6, -1, -2]), labels=np.array([0, 1, 0, 1]),
                      goal_labels=np.array([0, 1]), all_connected=False)


def test_homes_are_nearest_through_the_observed_map_not_through_the_wall():
    comps = _two_components()
    homes = {}
    for geodesic in (True, False):
        p = _homes_planner(geodesic)
        homes[geodesic] = p._homes(comps, p._goal_groups(comps))
    # node 5 (9.2, 6) is 5.2 m from the start's component through the wall (6.25 m from the goal), but 13.6 m
    # from it along G_S, through the door, against 7.9 m from the goal's component
    assert homes[False][5] == 0 and homes[True][5] == 1
    # node 2 (6, 10), left of the wall, is homed on the start's component either way; worker vertices on their own
    assert homes[False][2] == homes[True][2] == 0
    assert homes[True][1] == 0 and homes[True][6] == 1


def test_the_papers_attempt_rule_counts_every_observation_that_joins_no_goal_components():
    import dataclasses

    from scoutworker.recon.planner import Components
    p = _planner()
    p.config = dataclasses.replace(p.config, progress_attempts=False, max_reconnect_attempts=3)
    apart = Components(node_ids=np.array([-1, -2]), labels=np.array([0, 1]), goal_labels=np.array([0, 1]),
                       all_connected=False)
    assert [p._count_attempt(apart) for _ in range(4)] == [False, False, False, True]   # 1st sets the baseline
    p2 = _planner()
    p2.config = dataclasses.replace(p2.config, progress_attempts=False, max_reconnect_attempts=3)
    three = Components(node_ids=np.array([-1, -2, -3]), labels=np.array([0, 1, 2]),
                       goal_labels=np.array([0, 1, 2]), all_connected=False)
    p2.goals_xy = np.vstack([p2.goals_xy, [[10.0, 10.0]]])
    joined = Components(node_ids=np.array([-1, -2, -3]), labels=np.array([0, 1, 1]),
                        goal_labels=np.array([0, 1, 1]), all_connected=False)
    assert [p2._count_attempt(c) for c in (three, three, three, joined, three, three)] == \
        [False, False, False, False, False, False]
    assert p2._p2.failed_attempts == 2          # joining reset the count; the two after it count again


def test_the_default_decision_budget_scales_with_the_map():
    from scoutworker.recon.planner import decision_budget
    assert decision_budget(GridSpec(320, 320, 0.2), 5.0, 1.0) == 820           # a 64 m square, 5 m sensor
    assert decision_budget(GridSpec(1100, 1100, 0.3), 20.0, 4.0) == 1362       # 330 m, 20 m sensor, 4 m spacing
    assert decision_budget(SPEC, 3.0, 1.0) == 300                             # small maps keep 300
    assert _planner().cap == 300


def _first_scan_in_the_open(range_m: float) -> ScoutPlanner:
    """A planner (default settings: 1 m candidate spacing) after its first 360-degree scan of ``range_m`` in an
    open 40 m square, everything else unknown."""
    spec = GridSpec(200, 200, 0.2)
    start = (20.0, 20.0, 0.0)
    p = ScoutPlanner(spec, Disk(0.3), SensorModel(range_m, 2 * math.pi, 120), Rectangle(1.0, 0.6), start[:2],
                     [(38.0, 38.0)], start, PlannerConfig(), CostWeightedPolicy())
    x, y = spec.center_of(*np.indices(spec.shape))
    seen = np.hypot(x - start[0], y - start[1]) <= range_m
    p.observe(p.apply_patch(0, 0, np.where(seen, FREE, UNKNOWN).astype(np.int8)))
    return p


@pytest.mark.parametrize("range_m", [5.0, 10.0, 20.0])
def test_the_start_reaches_its_first_candidates_whatever_the_sensor_range(range_m):
    """Candidates are sampled within half the range of a frontier; edges reach 3 spacings and at least 0.6 x the
    range. A 10 or 20 m scan in the open puts every first candidate beyond 3 spacings (3 m) of the start, which
    edges of 3 spacings alone leave with no way out."""
    p = _first_scan_in_the_open(range_m)
    others = np.hypot(*(p.graph.poses[1:, :2] - p.graph.poses[p.current, :2]).T)
    assert others.size > 0                                           # the scan gave candidates
    assert (others.min() > 3 * p.config.candidate_spacing_m) == (range_m > 5.0)
    reached = np.isfinite(p.graph.distances_from(p.current)[0])
    assert reached.sum() > 1


def test_a_scout_reported_away_from_its_viewpoint_is_placed_where_it_is():
    """A recorded drive follows no goal: an arrival reported far from the goal's viewpoint leaves that viewpoint a
    candidate, and locate() makes a visited node at the reported pose, with edges, the current node. Within
    RELOCATE_M of the viewpoint (a robot inside Nav2's goal tolerance) the scout is at the viewpoint."""
    p = _first_scan_in_the_open(5.0)
    start = p.current
    d, _ = p.graph.distances_from(start)
    goal = int(np.flatnonzero(np.isfinite(d) & ~p.graph.visited)[0])
    gx, gy, _ = p.graph.poses[goal]
    p.arrive(goal, (gx + 0.3, gy, 0.0))                          # inside the tolerance: at the viewpoint
    assert p.current == goal and p.graph.visited[goal]
    assert not p.locate((gx + 0.3, gy, 0.0))
    other = int(np.flatnonzero(~p.graph.visited & (np.hypot(*(p.graph.poses[:, :2] - (gx, gy)).T) > 2.0))[0])
    n = len(p.graph)
    p.arrive(other, (20.0, 21.5, 1.0))                           # a drive elsewhere
    assert p.current == goal and not p.graph.visited[other] and len(p.graph) == n
    assert p.locate((20.0, 21.5, 1.0))
    assert p.current == n and p.graph.visited[n] and tuple(p.graph.poses[n]) == (20.0, 21.5, 1.0)
    assert np.isfinite(p.graph.distances_from(n)[0]).sum() > 1  # joined to G_S
    assert p.iterations == 2
    for off in ((1e6, 1e6, 0.0), (float("nan"), 20.0, 0.0), (20.0, 20.0, float("inf"))):
        assert not p.locate(off) and p.current == n and len(p.graph) == n + 1   # not a pose on the map: ignored
    walled = (39.9, 39.9, 0.0)                                   # unknown all round: no edge can be free
    assert not p.locate(walled) and p.current == n and len(p.graph) == n + 2


def _walled_planner(gap: bool) -> ScoutPlanner:
    """The start (2, 2) and goal (14, 10) either side of a wall along x = 8 m, seen from the left: the wall is
    observed except its top 2.4 m (unknown) when ``gap``; the right half of the map is unknown."""
    p = ScoutPlanner(SPEC, Disk(0.3), SensorModel(3.0, 2 * math.pi, 90), Rectangle(1.0, 0.6), (2.0, 2.0),
                     [(14.0, 10.0)], (2.0, 2.0, 0.0), PlannerConfig(planning_beams=90), CostWeightedPolicy())
    cells = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    cells[:, :40] = FREE
    cells[:, 40] = OCCUPIED
    if gap:
        cells[48:, 40] = UNKNOWN
    p.observe(p.apply_patch(0, 0, cells))
    return p


def _start_and_goal_apart():
    from scoutworker.recon.planner import Components
    return Components(node_ids=np.array([-1, -2]), labels=np.array([0, 1]), goal_labels=np.array([0, 1]),
                      all_connected=False)


def test_phase_2_targets_the_corridor_through_the_unseen_part_of_the_wall():
    p = _walled_planner(gap=True)
    sets, (length, unknown) = p._detour_targets(_start_and_goal_apart())
    assert len(sets) == 2                         # the cells beside the seen wall first, then the whole corridor
    rows, cols = np.divmod(sets[0], SPEC.cols)
    assert (p.grid.reshape(-1)[sets[0]] == UNKNOWN).all()
    assert rows.min() >= 44 and (cols <= 45).all()   # at the top of the wall, where the gap may be (row 48+)
    assert unknown == sets[-1].size and length > math.hypot(12.0, 8.0)
    everything = np.divmod(sets[-1], SPEC.cols)
    assert (everything[1] > 40).any()             # and the whole corridor on to the goal, after it


def test_a_wall_seen_whole_leaves_no_corridor_and_proves_the_goals_apart():
    p = _walled_planner(gap=False)
    assert p._detour_targets(_start_and_goal_apart()) == ([], None)
    assert p._proven_infeasible()


def test_observing_the_corridor_is_progress_for_the_attempt_rule():
    """While each observation shrinks the detour corridor's unknown cells, no failed attempt is counted, even
    with the components within bridging reach; once it stops shrinking they count again. A corridor of another
    length (longer: a stretch closed; shorter: the components grew) starts its own count of unknown cells."""
    import dataclasses

    def counts(bands, limit=2):
        p = _walled_planner(gap=True)
        p.config = dataclasses.replace(p.config, max_reconnect_attempts=limit)
        p._active_within_reach = lambda components, pair: True
        comps = _start_and_goal_apart()
        return [p._count_attempt(comps, band) for band in bands], p._p2.failed_attempts

    assert counts([(20.0, n) for n in (900, 800, 700, 600, 600, 600)]) == ([False] * 5 + [True], 2)
    shorter = [(20.0, 900), (15.0, 500), (15.0, 400), (15.0, 300)]
    assert counts(shorter, limit=1) == ([False] * 4, 0)
    assert counts(shorter + [(15.0, 300)], limit=1) == ([False] * 4 + [True], 1)


def test_components_growing_while_the_corridor_is_seen_whole_are_no_progress():
    """The corridor seen whole (no open unknown cell) and its ends not joined: the active components growing
    elsewhere no longer reset the count (``seen_corridor_attempts``); without the setting each growth does. A
    corridor with unknown cells again is progress either way."""
    import dataclasses

    from scoutworker.recon.planner import Components

    def grown(n: int) -> Components:           # the start's component holds n more worker vertices each time
        ids = np.concatenate([np.arange(n), [-1, -2]])
        return Components(node_ids=ids, labels=np.concatenate([np.zeros(n, dtype=int), [0, 1]]),
                          goal_labels=np.array([0, 1]), all_connected=False)

    def counts(setting: bool, bands):
        p = _walled_planner(gap=True)
        p.config = dataclasses.replace(p.config, max_reconnect_attempts=3, seen_corridor_attempts=setting)
        p._active_within_reach = lambda components, pair: True
        return [p._count_attempt(grown(k), band) for k, band in enumerate(bands)], p._p2.failed_attempts

    seen = [(20.0, 0)] * 5
    assert counts(True, seen) == ([False, False, False, True, True], 4)
    assert counts(False, seen) == ([False] * 5, 0)
    assert counts(True, [(20.0, 0), (20.0, 0), (20.0, 0), (24.0, 50), (24.0, 0)]) == ([False] * 5, 0)


def test_worker_vertices_on_the_seen_corridor_are_progress():
    """With ``seen_corridor_attempts``, a new worker vertex of the active components on the corridor's cells resets
    the count; vertices off it do not."""
    import dataclasses

    from scoutworker.recon.planner import Components
    p = _walled_planner(gap=True)
    p.config = dataclasses.replace(p.config, max_reconnect_attempts=3, seen_corridor_attempts=True)
    p._active_within_reach = lambda components, pair: True
    nodes = p.graph.poses.shape[0]
    assert nodes >= 2
    r, c = p.spec.cell_of(p.graph.poses[1, 0], p.graph.poses[1, 1])
    p._corridor_cells = np.array([int(r) * SPEC.cols + int(c)])     # node 1's cell lies on the corridor

    def comps(ids) -> Components:
        ids = np.asarray(list(ids) + [-1, -2])
        return Components(node_ids=ids, labels=np.concatenate([np.zeros(len(ids) - 2, dtype=int), [0, 1]]),
                          goal_labels=np.array([0, 1]), all_connected=False)

    seen = (20.0, 0)
    assert p._vertices_on_corridor(comps([0, 1]), {0}) == 1 and p._vertices_on_corridor(comps([0]), {0}) == 0
    calls = [p._count_attempt(comps(ids), seen) for ids in ([0], [0], [0], [0, 1], [0, 1])]
    assert calls == [False, False, False, False, False] and p._p2.failed_attempts == 1


def test_the_euclidean_tiers_way_goes_round_the_observed_wall():
    """Targets behind a wall whose only door is at the far end: the viewpoint nearest them in a straight line is
    a dead end, and with ``geodesic_way`` its way to them is the way round through the door."""
    from scoutworker.recon.planner import Scored
    p = _planner(geodesic_way=True)
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    grid[:, :40] = FREE                                            # known free left of x = 8 m
    grid[:, 40] = OCCUPIED
    grid[50:58, 40] = UNKNOWN                                      # the door, y = 10..11.6 m
    p.observe(p.apply_patch(0, 0, grid))
    a = p.graph.add_node((7.5, 1.0, 0.0))                          # beside the wall, 4.5 m from the targets
    b = p.graph.add_node((7.5, 10.8, 0.0))                         # at the door
    targets = np.flatnonzero((np.abs(np.arange(SPEC.rows)[:, None] * 0.2 + 0.1 - 1.0) < 0.5)
                             & (np.abs(np.arange(SPEC.cols)[None, :] * 0.2 + 0.1 - 12.0) < 0.5))
    cand = np.array([a, b])
    straight = np.hypot(p.graph.poses[cand, 0] - 12.0, p.graph.poses[cand, 1] - 1.0)
    scored = Scored(np.ones(len(p.graph)), np.ones(len(p.graph), dtype=np.int64),
                    np.zeros(len(p.graph)) + np.inf, ((cand, targets),))
    scored.d_min_m[cand] = straight
    # the whole search: a goes up to the door (9.8 m) and down to the targets (10.6 m); b about its straight line
    whole = p._scout_ways.distance_to(p._scout_regions, targets, p.graph.poses[cand, :2])
    assert straight[0] < straight[1] and 19.0 < whole[0] < 21.5 and whole[1] == pytest.approx(straight[1], abs=0.8)
    for d_star in ([0.0, 0.0], [6.1, 5.9], [0.0, 9.0]):            # the pick equals the whole search's
        d_star = np.array(d_star)
        way = p._way_m(cand, scored, d_star)
        expected = np.argmin(d_star + np.maximum(whole, straight))
        assert np.argmin(d_star + way) == expected
        assert way[expected] == pytest.approx(max(whole[expected], straight[expected]))
    assert np.argmin(np.array([6.1, 5.9]) + straight) == 0             # the straight line picks the dead end


def test_targets_near_visited_viewpoints_hold_every_target_in_sensor_range_as_viewpoints_are_visited():
    """The mask kept viewpoint by viewpoint holds the targets within range of some visited viewpoint (the check
    after it is exact) and none much farther, as a fresh one would."""
    p, world, rng = _planner(), _world(3), np.random.default_rng(4)
    targets = np.flatnonzero(rng.random(SPEC.rows * SPEC.cols) < 0.3)
    r, c = np.divmod(targets, SPEC.cols)
    centres = np.column_stack(SPEC.center_of(r, c))
    for step in range(12):
        _reveal(p, world, rng)
        for node in rng.choice(len(p.graph), size=min(2, len(p.graph)), replace=False):
            p.graph.mark_visited(int(node))
        visited = p.graph.poses[p.graph.visited, :2]
        d = np.min(np.linalg.norm(centres[:, None, :] - visited[None, :, :], axis=2), axis=1)
        mask = p._targets_near_visited(targets)
        assert mask[d <= p.sensor.range_m].all(), step
        assert not mask[d > p.sensor.range_m * 1.001].any(), step
    other = targets[::2]                                    # another target set starts afresh
    d2 = np.min(np.linalg.norm(centres[::2, None, :] - visited[None, :, :], axis=2), axis=1)
    np.testing.assert_array_equal(p._targets_near_visited(other), d2 <= p.sensor.range_m * (1 + 1e-6) + 1e-9)


def _phase1_goals_before_phase_2(**settings) -> tuple[ScoutPlanner, list[float]]:
    """A planner whose route corridor is partly unknown, driven decision by decision without a scan: the coverage
    never rises. Returns it and the length of each Phase 1 path it sent before Phase 1 ended."""
    p = _planner(**settings)
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    grid[:, :20] = FREE                                            # the left 4 m known free; the goal's side not
    p.observe(p.apply_patch(0, 0, grid))
    sent = []
    for _ in range(200):
        d = p.decide()
        if d.kind != "goal" or p.phase != 1:
            break
        sent.append(float(np.hypot(*np.diff(d.path[:, :2], axis=0).T).sum()))
        p.arrive(d.node_id)
    return p, sent


def test_phase_1_ends_once_the_scout_drove_its_patience_without_the_coverage_rising():
    """``phase1_patience_diagonals``: the scout sent that many map diagonals (here half of 20 m) since the coverage
    last rose ends Phase 1; Phase 2 takes over. With the patience off, the same decisions go on to the last
    candidate."""
    diagonal = math.hypot(*SPEC.size_m)
    p, sent = _phase1_goals_before_phase_2(phase1_patience_diagonals=0.5)
    assert p.phase1_stalled and p.phase == 2
    assert sum(sent[:-1]) <= 0.5 * diagonal < sum(sent)            # the path that crossed the patience was the last
    off, sent_off = _phase1_goals_before_phase_2(phase1_patience_diagonals=0.0)
    assert not off.phase1_stalled and len(sent_off) > len(sent) and sent_off[:len(sent)] == sent


def test_phase_1_patience_starts_again_when_the_coverage_rises():
    p = _planner(phase1_patience_diagonals=0.5)
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    grid[:, :20] = FREE
    p.observe(p.apply_patch(0, 0, grid))
    assert p.decide().kind == "goal"
    p._phase1_flat_m = 0.5 * math.hypot(*SPEC.size_m) - 0.01      # a hair short of the patience
    d = p.decide()
    assert d.kind == "goal" and p._phase1_flat_m > 0.5 * math.hypot(*SPEC.size_m)
    p.arrive(d.node_id)
    p.observe(p.apply_patch(0, 20, np.full((SPEC.rows, 5), FREE, dtype=np.int8)))   # corridor cells seen
    d = p.decide()
    assert d.kind == "goal" and not p.phase1_stalled and p.phase == 1


@pytest.mark.parametrize("thorough", [True, False])
def test_a_spent_attempt_budget_asks_for_the_validators_final_build_once_before_it_ends(thorough, monkeypatch):
    """``thorough_before_giving_up``: the first time the attempt budget is spent, the planner asks for the validator's
    components built as its final check builds them (DecisionKind.THOROUGH); spent again, the mission ends. Off,
    it ends at once."""
    from scoutworker.recon.planner import DecisionKind, Termination
    p = _planner(thorough_before_giving_up=thorough)
    p.phase = 2
    monkeypatch.setattr(ScoutPlanner, "_count_attempt", lambda self, components, band=None: True)
    decisions = [p.decide(_start_and_goal_apart()) for _ in range(2)]
    first = DecisionKind.THOROUGH if thorough else DecisionKind.FINISH
    assert [d.kind for d in decisions] == [first, DecisionKind.FINISH]
    assert decisions[-1].reason == Termination.RECONNECTION_ATTEMPTS_EXHAUSTED


def _groups(*labels: int):
    from scoutworker.recon.planner import Components
    return Components(node_ids=-1 - np.arange(len(labels)), labels=np.array(labels),
                      goal_labels=np.array(labels), all_connected=False)


@pytest.mark.parametrize("joined", [True, False])
def test_the_thorough_answer_is_counted_as_any_other(joined):
    """The attempt rule counts the answer to the thorough request as any other: goals joined (progress) start the
    count again and the search goes on; the same verdict again spends the budget once more, and the mission ends.
    Goals 1 and 2 lie 4 m apart, within the validator's bridging reach, the start joined to goal 1."""
    from scoutworker.recon.planner import DecisionKind, Termination
    p = _planner(max_reconnect_attempts=2)
    p.goals_xy = np.vstack([p.goals_xy, [[10.0, 10.0]]])
    p.phase = 2
    kinds = [p.decide(_groups(0, 0, 1)).kind for _ in range(3)]      # the baseline, then two failed attempts
    assert kinds[-1] is DecisionKind.THOROUGH and DecisionKind.THOROUGH not in kinds[:-1] and p.thorough
    d = p.decide(_groups(0, 0, 0) if joined else _groups(0, 0, 1))
    if joined:
        assert d.reason != Termination.RECONNECTION_ATTEMPTS_EXHAUSTED and p._p2.failed_attempts == 0
    else:
        assert (d.kind, d.reason) == (DecisionKind.FINISH, Termination.RECONNECTION_ATTEMPTS_EXHAUSTED)
