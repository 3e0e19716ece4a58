"""The two-phase scout planner (pure): Phase 1 route-biased, Phase 2 cluster-biased next-best-view selection."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import NamedTuple

import numpy as np
from scipy import ndimage
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .config import PlannerConfig
from .corridor import CorridorTargets, preferred_route, segment_corridors, turning_cells
from .detour import DetourBands
from .footprint import Footprint, FootprintMasks
from .gains import TargetTrees, informative_nodes, viewpoint_gains
from .grid import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    GridSpec,
    Window,
    frontier_mask,
    informative_cells,
    observable_unknown,
    unique_int,
)
from .infeasibility import PossibleRegions, separated_goals
from .policies import Candidates, ViewpointPolicy
from .scout_graph import ScoutGraph, SensorModel
from .traversability import ClearanceField, clearance_cap_m


class Termination(StrEnum):
    """Why a mission ended (equal to its string: the result's ``termination``)."""

    VALIDATED = "validated"
    NO_POSITIVE_GAIN_VIEWPOINT = "no_positive_gain_viewpoint"
    RECONNECTION_ATTEMPTS_EXHAUSTED = "reconnection_attempts_exhausted"
    ITERATION_CAP = "iteration_cap"
    INFEASIBLE_PROVEN = "infeasible_proven"


#: Why a mission ended -> its stable code, in the manner of Nav2's error codes.
REASONS = {reason.value: code for code, reason in enumerate(Termination)}


class DecisionKind(StrEnum):
    """What :meth:`ScoutPlanner.decide` asks of its caller (equal to its string)."""

    GOAL = "goal"                    # drive the path to the node
    COMPONENTS = "components"        # hand over the validator's components of the current map, then ask again
    THOROUGH = "thorough"            # the same, built from now on as the validator's final check builds them
    FINISH = "finish"                # the mission is over, for the reason given


def bridging_reach_m(bridge_radius_m: float, sensor_range_m: float) -> float:
    """How far apart two worker components may be for the validator to try a bridge [m]: ``bridge_radius_m``, or
    2 x the sensor range when it is 0 (the planner block's default)."""
    return bridge_radius_m or 2.0 * sensor_range_m


def decision_budget(spec: GridSpec, range_m: float, spacing_m: float) -> int:
    """The default decision budget: enough to sweep the whole map once with the sensor, a strip of the sensor
    range wide advanced one candidate spacing per decision (area / (range x spacing)), and never below 300."""
    area_m2 = spec.rows * spec.cols * spec.resolution_m ** 2
    return max(300, int(math.ceil(area_m2 / (range_m * spacing_m))))


@dataclass(frozen=True)
class Components:
    """What the planner needs from the validator's components k: worker vertices among G_S nodes and labels."""

    node_ids: np.ndarray
    labels: np.ndarray
    goal_labels: np.ndarray
    all_connected: bool


@dataclass(frozen=True)
class Decision:
    """``kind``: GOAL (drive ``path`` to ``node_id``), COMPONENTS (need the validator's components for the current
    map before deciding), THOROUGH (the same, built as the validator's final check builds them) or FINISH (with
    ``reason``)."""

    kind: DecisionKind
    node_id: int = -1
    path: np.ndarray | None = None
    reason: Termination | str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", DecisionKind(self.kind))
        if self.kind is DecisionKind.FINISH:
            object.__setattr__(self, "reason", Termination(self.reason))
        elif self.reason:
            raise ValueError(f"a {self.kind} decision has no reason, got {self.reason!r}")
        if self.kind is DecisionKind.GOAL and (self.node_id < 0 or self.path is None):
            raise ValueError("a goal decision needs a node and a path")


class Scored(NamedTuple):
    """Every node's gain psi, tier (3 coverage, 2 frontier, 1 Euclidean, 0 none) and straight distance d_min [m]
    to its targets, and the targets each group of nodes was scored for (rows, flat cells): what the Euclidean
    tier's way (:meth:`ScoutPlanner._select`) is measured to."""

    psi: np.ndarray
    tier: np.ndarray
    d_min_m: np.ndarray
    targets: tuple[tuple[np.ndarray, np.ndarray], ...] = ()


@dataclass
class _Phase2State:
    failed_attempts: int = 0
    last_progress: tuple[int] | None = None          # the paper's attempt rule: the fewest goal groups so far
    best: dict | None = None                          # ours: the best of each progress measure, per pair
    thorough: bool = False                            # the validator was asked to build as its final check does


class ScoutPlanner:
    """Scout side of the method: maps T_s, G_S, gains, NBV selection and the phase logic.

    Call :meth:`observe` after every map update and then :meth:`decide`; in Phase 2 (and at the transition)
    ``decide`` first asks for the validator's components of the current map, then is called again with them.
    """

    def __init__(self, spec: GridSpec, scout_footprint: Footprint, sensor: SensorModel, worker_footprint: Footprint,
                 worker_start_xy, goals_xy, scout_start, config: PlannerConfig, policy: ViewpointPolicy,
                 seed: int = 0, explore_all: bool = False):
        self.spec = spec
        self.config = config
        self.policy = policy
        self.sensor = sensor
        self.explore_all = explore_all              # full exploration: coverage-driven, until no frontier is left
        self.masks = FootprintMasks(scout_footprint, spec.resolution_m, heading_bins=config.heading_bins)
        self.grid = np.full(spec.shape, UNKNOWN, dtype=np.int8)
        self.clearance = ClearanceField(self.grid, spec, clearance_cap_m(self.masks))
        planning = SensorModel(sensor.range_m, sensor.fov_rad, min(sensor.beams, config.planning_beams))
        self.graph = ScoutGraph(spec, self.masks, planning, spacing_m=config.candidate_spacing_m,
                                candidates_per_update=config.candidates_per_update,
                                rng=np.random.default_rng(seed))
        worker_masks = FootprintMasks(worker_footprint, spec.resolution_m, heading_bins=config.heading_bins)
        self.worker_masks = worker_masks
        self.worker_reach_m = worker_masks.reach_m
        self.route_xy = preferred_route(worker_start_xy, goals_xy)
        self.goals_xy = self.route_xy                       # g0 (worker start), g1..gm
        self.corridor = CorridorTargets(spec, segment_corridors(spec, worker_masks, self.route_xy),
                                        refute=config.refute_segments)
        self.current = self.graph.add_node(scout_start, visited=True)
        self.phase = 1
        self.iterations = 0
        self.cap = config.max_iterations or decision_budget(spec, sensor.range_m, config.candidate_spacing_m)
        self.coverage = 0.0
        self._phase1_best = -1.0                           # Phase 1's highest coverage so far
        self._phase1_flat_m = 0.0                          # ... and the way the scout was sent since it rose
        self.phase1_stalled = False                        # Phase 1 ended on its patience
        self.frontier = np.zeros(spec.shape, dtype=bool)
        self.frontier_flat = np.empty(0, dtype=np.int64)   # flat indices of the frontier, as of the last observe
        self.informative = informative_cells(self.grid, self.frontier_flat)   # 1: unknown or frontier cell
        self._map_version = 0                               # bumped by every observe
        self._informative_rows: tuple[object, int, np.ndarray] | None = None
        self._target_trees = TargetTrees()                 # k-d trees of the recent target sets U
        self._gain_scratch: tuple[np.ndarray, np.ndarray] | None = None   # two zero float32 vectors, one per cell
        self._near_targets: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # U, nodes visited, U near them
        self.last_gains = np.zeros(0)
        self._p2 = _Phase2State()
        self._awaiting_components = False
        self._new_occupied: list[np.ndarray] = []          # cells that became occupied since the last observe
        self._occupied_from_free: list[np.ndarray] = []    # ... of which were known free before
        # infeasible_proven: the worker disk's possible regions, kept as occupied cells appear
        goal_rc = spec.cell_of(*np.asarray(self.goals_xy, dtype=float).T)
        inside = spec.in_bounds(*goal_rc)
        self._goal_cells = spec.flat(goal_rc[0][inside], goal_rc[1][inside])   # the proof's watched cells
        self._regions = PossibleRegions(spec, worker_footprint.inscribed_radius_m,
                                        watched=self._goal_cells if config.prove_infeasibility else None) \
            if config.prove_infeasibility or config.detour_bands else None
        self._detours = DetourBands(spec, worker_footprint.inscribed_radius_m, masks=worker_masks,
                                    block_joins=config.detour_block_joins) \
            if config.detour_bands else None
        self._detour_width_m = worker_footprint.circumscribed_radius_m
        # the Euclidean tier's way through the space the scout's disk may use (``geodesic_way``)
        scout_r = scout_footprint.inscribed_radius_m
        self._scout_regions = PossibleRegions(spec, scout_r) if config.geodesic_way else None
        self._scout_ways = DetourBands(spec, scout_r, block_joins=True) if config.geodesic_way else None
        self._corridor_cells: np.ndarray | None = None    # the last detour corridor's cells (flat)
        self._proof_checked: tuple | None = None           # the regions' splits and goal cells when last checked
        self.proof_labels: np.ndarray | None = None        # the worker disk's possible regions, when proven
        self.proven_pairs: list[tuple[int, int]] = []      # goal pairs proven not joinable (0 = worker start)

    # -- map ---------------------------------------------------------------------------------------------------
    def apply_patch(self, row0: int, col0: int, cells: np.ndarray) -> Window:
        """Copy a map patch into the planner's map; returns its window."""
        win = Window(row0, col0, row0 + cells.shape[0], col0 + cells.shape[1])
        old = self.grid[win.slices]
        became = (cells == OCCUPIED) & (old != OCCUPIED)
        r, c = np.nonzero(became)
        self._new_occupied.append(self.spec.flat(r + row0, c + col0))
        r, c = np.nonzero(became & (old == FREE))
        self._occupied_from_free.append(self.spec.flat(r + row0, c + col0))
        self.grid[win.slices] = cells
        return win

    def observe(self, window: Window) -> None:
        """Update the scout's traversability, frontiers and G_S for a map change inside ``window``."""
        self.clearance.update(self.grid, window)
        grown = window.padded(1, self.spec)
        self.frontier[grown.slices] = frontier_mask(self.grid[grown.slices])
        # frontier_mask on a sub-block treats its border as known: recompute the border rows/cols in context
        self._fix_frontier_border(grown)
        # unknown cells change only inside the window, frontier cells only inside the grown one
        self.informative.reshape(self.spec.shape)[grown.slices] = \
            (self.grid[grown.slices] == UNKNOWN) | self.frontier[grown.slices]
        self.frontier_flat = self._frontier_flat_after(grown)
        self._map_version += 1
        new_occupied = np.concatenate(self._new_occupied) if self._new_occupied else np.empty(0, dtype=np.int64)
        from_free = np.concatenate(self._occupied_from_free) if self._occupied_from_free else np.empty(0, np.int64)
        self._new_occupied, self._occupied_from_free = [], []
        if self._regions is not None:
            self._regions.close(new_occupied)
        if self._scout_regions is not None:
            self._scout_regions.close(new_occupied)
        if self._detours is not None:
            self._detours.occupied_from_free(from_free)
        self.graph.update(self.grid, self.clearance, window, self.frontier, new_occupied, from_free,
                          informative=self.informative)

    def _frontier_flat_after(self, win: Window) -> np.ndarray:
        """``np.flatnonzero(frontier)`` after a change of the frontier inside ``win`` alone: the old cells outside
        it and the window's own, so the cost follows the frontier and the window, not the grid."""
        cols = self.spec.cols
        old = self.frontier_flat
        r, c = np.divmod(old, cols)
        outside = (r < win.row0) | (r >= win.row1) | (c < win.col0) | (c >= win.col1)
        wr, wc = np.nonzero(self.frontier[win.slices])
        return np.sort(np.concatenate([old[outside], (wr + win.row0) * cols + (wc + win.col0)]))

    def _informative_nodes(self) -> np.ndarray:
        """Which nodes observe an informative cell now: one product per map version and graph, however many gain
        evaluations a decision makes."""
        m = self.graph.vis_matrix()
        held = self._informative_rows
        if held is None or held[0] is not m or held[1] != self._map_version:
            held = self._informative_rows = (m, self._map_version, informative_nodes(m, self.informative))
        return held[2]

    def _fix_frontier_border(self, win: Window) -> None:
        outer = win.padded(1, self.spec)
        full = frontier_mask(self.grid[outer.slices])
        r0, c0 = win.row0 - outer.row0, win.col0 - outer.col0
        self.frontier[win.slices] = full[r0:r0 + win.row1 - win.row0, c0:c0 + win.col1 - win.col0]

    # -- decisions ---------------------------------------------------------------------------------------------
    def decide(self, components: Components | None = None) -> Decision:
        """The next decision of the online policy pi_k (see the class docstring)."""
        if self.iterations >= self.cap:
            return Decision(DecisionKind.FINISH, reason=Termination.ITERATION_CAP)
        if self.phase == 1 and self.explore_all:
            self.coverage = self.corridor.coverage(self.grid)
            choice = self._select_with_resampling(self._exploration_gains)
            if choice is not None:
                return choice
            self.phase = 2
            return Decision(DecisionKind.COMPONENTS)
        if self.phase == 1:
            refuted = self.corridor.refuted(self.grid)
            targets = self.corridor.targets(self.grid, refuted)
            self.coverage = self.corridor.coverage(self.grid, targets)
            if self.config.prove_infeasibility and self._proven_infeasible():
                return Decision(DecisionKind.FINISH, reason=Termination.INFEASIBLE_PROVEN)
            # a refuted segment: the straight route fails, and Phase 2 searches the connections still open
            failed = self.config.phase1_ends_at_refutation and bool(refuted.any())
            if self.coverage < self.config.coverage_threshold and not failed and not self._phase1_stalls():
                choice = self._select_with_resampling(lambda: self._covering_gains(targets))
                if choice is not None:
                    assert choice.path is not None                 # a goal
                    self._phase1_flat_m += float(np.hypot(*np.diff(choice.path[:, :2], axis=0).T).sum())
                    return choice
            self.phase = 2                                   # transition: project G_S onto G_W
            return Decision(DecisionKind.COMPONENTS)
        if components is None:
            return Decision(DecisionKind.COMPONENTS)
        if components.all_connected:
            return Decision(DecisionKind.FINISH, reason=Termination.VALIDATED)
        if self.config.prove_infeasibility and self._proven_infeasible():
            return Decision(DecisionKind.FINISH, reason=Termination.INFEASIBLE_PROVEN)
        if not self.config.phase2 or self.explore_all:
            return Decision(DecisionKind.FINISH, reason=Termination.NO_POSITIVE_GAIN_VIEWPOINT)
        target_sets, band = self._detour_targets(components) if self._detours is not None else ([], None)
        if self._count_attempt(components, band):
            if self.config.thorough_before_giving_up and not self._p2.thorough:
                # before giving up, the validator's strongest build (its final check's) from now on; its answer is
                # counted as any other: where it shows progress (goals joined, the active components grown, another
                # corridor), the count starts again and the search goes on, else the budget is spent once more
                self._p2.thorough = True
                return Decision(DecisionKind.THOROUGH)
            return Decision(DecisionKind.FINISH, reason=Termination.RECONNECTION_ATTEMPTS_EXHAUSTED)
        # the detour corridor's cells, its likeliest-closed ones first, while a viewpoint observes them directly;
        # else the paper's F(H); else a viewpoint that faces or nears the corridor
        fallback = None
        for targets in target_sets:
            gains = self._covering_gains(targets)
            choice = self._select(gains)
            if choice is not None and gains.tier[choice.node_id] == 3:
                return choice
            fallback = choice or fallback
        choice = self._select_with_resampling(lambda: self._phase2_gains(components)) or fallback
        if choice is not None:
            return choice
        return Decision(DecisionKind.FINISH, reason=Termination.NO_POSITIVE_GAIN_VIEWPOINT)

    @property
    def thorough(self) -> bool:
        """Whether the validator was asked to build G_W as its final check does (for the rest of the mission)."""
        return self._p2.thorough

    def _phase1_stalls(self) -> bool:
        """Whether Phase 1 has run out of patience: the scout was sent ``phase1_patience_diagonals`` times the map's
        diagonal since the coverage last rose. The Euclidean tier heads for targets beyond every viewpoint's sight by
        the straight line; where they lie behind walls (a maze, rooms entered from elsewhere) it leads the scout
        through every corridor whose end looks near them, and Phase 1 may never end. Phase 2's detour corridors,
        which run through cells not shown closed, take over the open connections; the remaining targets matter
        there only where a connection needs them."""
        if self.coverage > self._phase1_best:
            self._phase1_best, self._phase1_flat_m = self.coverage, 0.0
        patience = self.config.phase1_patience_diagonals
        if patience > 0 and self._phase1_flat_m > patience * math.hypot(*self.spec.size_m):
            self.phase1_stalled = True
        return self.phase1_stalled

    def _proven_infeasible(self) -> bool:
        """Whether observed obstacles already separate consecutive goals for the worker
        (scoutworker.recon.infeasibility). The whole map is labelled again only when a region may have split
        (``PossibleRegions.splits``) or a goal's cell closed: no other change can separate the goals."""
        regions = self._regions
        assert regions is not None                         # kept whenever the proof is on
        key = (regions.splits, regions.possible.reshape(-1)[self._goal_cells].tobytes())
        if key != self._proof_checked:
            self._proof_checked = key
            labels = regions.labels()
            pairs = separated_goals(labels, self.spec, np.asarray(self.goals_xy, dtype=float))
            if pairs:
                self.proof_labels, self.proven_pairs = labels, pairs
        return bool(self.proven_pairs)

    def arrive(self, node_id: int, pose=None) -> None:
        """The scout reached viewpoint ``node_id``: it becomes the current node and is marked visited.

        ``pose`` is where the scout reports itself. Farther than :attr:`RELOCATE_M` from the viewpoint (a recorded
        drive, which follows no goal), the scout did not reach it: ``node_id`` stays a candidate, the current node
        stays, and :meth:`locate` (once the map holds the scan) puts the scout where it is."""
        self.iterations += 1
        if pose is not None and self._off(pose, node_id):
            return
        self.current = node_id
        self.graph.mark_visited(node_id)

    #: How far [m] the scout may report itself from the viewpoint it is taken to be at (:meth:`arrive`,
    #: :meth:`locate`): a robot that stops within Nav2's goal tolerance (0.25 m) of it is there.
    RELOCATE_M = 0.5

    def _off(self, pose, node_id: int) -> bool:
        at = self.graph.poses[node_id]
        return math.hypot(float(pose[0]) - at[0], float(pose[1]) - at[1]) > self.RELOCATE_M

    def locate(self, pose) -> bool:
        """Put the scout at ``pose`` (x [m], y [m], yaw [rad]) if it lies farther than :attr:`RELOCATE_M` from the
        current node: a visited node there, joined to G_S by the edges of a new node, becomes the current node
        (while it has no edge, the node stays in G_S and the current node stays; a pose off the map is ignored).
        Call it after :meth:`observe` of the scan taken there. Returns whether it moved the scout."""
        x, y, yaw = (float(v) for v in pose)
        if not all(map(math.isfinite, (x, y, yaw))):
            return False                                   # not a pose: the scout stays put
        row, col = self.spec.cell_of(x, y)
        if not (0 <= row < self.spec.rows and 0 <= col < self.spec.cols):
            return False                                   # off the map: the scout stays put
        if not self._off((x, y), self.current):
            return False
        nid = self.graph.add_visited(self.grid, self.clearance, self.frontier, (x, y, yaw),
                                     informative=self.informative)
        if not (self.graph.edges_array() == nid).any():
            return False                                   # no edge from there yet: plan from the last node
        self.current = nid
        return True

    def refuse(self, node_id: int) -> None:
        """The robot could not reach ``node_id``: never choose it again (it stays in G_S for reachability)."""
        self.graph.mark_visited(node_id)
        self.iterations += 1

    def _exploration_gains(self) -> Scored:
        """Full exploration (APN-style): psi_v = |Vis(v) ∩ unknown|, all in one tier, no distance to targets."""
        from .baselines import exploration_gains
        cells, owner = self.graph.vis_index()
        g = exploration_gains(self.grid, cells, owner, len(self.graph))
        return Scored(g, 3 * (g > 0).astype(np.int64), np.full(g.shape, np.inf))

    def _select_with_resampling(self, gains_fn) -> Decision | None:
        """Select; when no candidate is left, first sample viewpoints near every frontier cell and try again.

        Candidates are sampled near the frontiers a scan exposes. A frontier whose candidates were all visited,
        refused or never reachable when it appeared would otherwise be orphaned, and the phase would end while
        there is still something to observe. Returns None only when even the resampled graph has no candidate.
        """
        choice = self._select(gains_fn())
        if choice is None:
            frontier = self.frontier_flat
            if frontier.size and self.graph.resample_near(self.grid, self.clearance, frontier, self.frontier,
                                                          informative=self.informative):
                choice = self._select(gains_fn())
        return choice

    def _select(self, scored: Scored) -> Decision | None:
        """The policy's pick among the reachable unvisited candidates of the highest gain tier present.

        The three gain attributes are prioritised (paper, eq. gain): we read that as a lexicographic priority,
        so a candidate that observes targets directly always wins over one that only faces them, and that one
        over one that is merely near them. Without it, a large d* makes J prefer a nearby viewpoint with a
        vanishing Euclidean-tier gain, and the scout creeps instead of going where the targets are.

        When only Euclidean-tier candidates are left (the targets are beyond every viewpoint's sight), psi_D =
        gamma / (1 + d_min)^2 is tiny for all of them and J = d* / (1 + eta psi) degenerates to d*: nearest-first
        exploration that never heads for distant targets (it explored a whole park on urban_large). For that tier
        the pick is the candidate with the least d*(v) + d_min(v), the estimated way to the targets through v,
        for every method alike. With ``geodesic_way`` d_min is measured round the obstacles observed so far
        (:meth:`_way_m`), not through them: in a maze the corridor nearest the targets in a straight line often
        leads away from them.
        """
        gains, tiers, d_min_m = scored.psi, scored.tier, scored.d_min_m
        self.last_gains = gains
        d, pred = self.graph.distances_from(self.current)
        cand = np.flatnonzero(~self.graph.visited & (gains > 0) & np.isfinite(d))
        if cand.size == 0:
            return None
        if self.config.strict_tiers:
            cand = cand[tiers[cand] == tiers[cand].max()]
        if self.config.euclidean_way and (tiers[cand] == 1).all():
            way = self._way_m(cand, scored, d[cand]) if self.config.geodesic_way else d_min_m[cand]
            nid = int(cand[np.lexsort((cand, d[cand] + way))[0]])
            return Decision(DecisionKind.GOAL, node_id=nid, path=self.graph.path_poses(self.graph.path_to(pred, nid)))
        c = Candidates(cand, gains[cand], d[cand], self.graph.poses[cand],
                       pairwise_m=lambda: self._pairwise(cand))
        pick = self.policy.select(c)
        if pick is None:
            return None
        nid = int(cand[pick])
        return Decision(DecisionKind.GOAL, node_id=nid, path=self.graph.path_poses(self.graph.path_to(pred, nid)))

    def _way_m(self, cand: np.ndarray, scored: Scored, d_star: np.ndarray) -> np.ndarray:
        """The candidates' distance [m] to their targets through the cells the scout's disk may stand in (unknown
        ones open; scoutworker.recon.detour on the scout's disk), never below the straight one; the straight one
        where no target is reached that way from any candidate (the disk test is coarse, the straight one
        always defined).

        Only the pick, the least d* + way, must be exact, so the search from the targets runs out to a reach,
        doubled until a candidate within it has d* + way no more than the least d* plus the reach: every
        candidate beyond the reach has more. Candidates beyond the reach get inf."""
        ways, regions = self._scout_ways, self._scout_regions
        assert ways is not None and regions is not None          # kept with geodesic_way
        straight = scored.d_min_m[cand]
        nearest = float(d_star.min())
        reach = 1.5 * max(2.0, float((d_star + straight).min()) - nearest)
        while True:
            reach = reach if reach < ways.longest_m() else np.inf
            way = np.full(cand.size, np.inf)
            for rows, targets in scored.targets:
                on = np.isin(cand, rows)
                if on.any() and targets.size:
                    way[on] = ways.distance_to(regions, targets, self.graph.poses[cand[on], :2], limit_m=reach)
            found = np.isfinite(way)
            if found.any() and float((d_star + np.maximum(way, straight))[found].min()) <= nearest + reach:
                return np.maximum(way, straight)
            if not np.isfinite(reach):
                return straight
            reach *= 2.0

    def _covering_gains(self, targets: np.ndarray) -> Scored:
        """Gains for targets that must be observed (U_1, or the cells around a goal): when no unvisited viewpoint
        observes any of them, viewpoints are first sampled near the targets themselves."""
        scored = self._gains_for(targets, coverage_tier=True)
        if targets.size and not ((scored.tier == 3) & ~self.graph.visited).any():
            # only targets within sensor range of where the scout has been: far ones get candidates from the
            # frontiers the scout exposes on its way
            visited = self.graph.poses[self.graph.visited, :2]
            near = np.flatnonzero(self._targets_near_visited(targets))
            tr, tc = np.divmod(targets[near], self.spec.cols)
            d, _ = cKDTree(visited).query(np.column_stack(self.spec.center_of(tr, tc)),
                                          distance_upper_bound=self.sensor.range_m)
            seeds = targets[near[np.isfinite(d)]]
            if seeds.size and self.graph.resample_near(self.grid, self.clearance, seeds, self.frontier,
                                                       informative=self.informative):
                scored = self._gains_for(targets, coverage_tier=True)
        return scored

    def _targets_near_visited(self, targets: np.ndarray) -> np.ndarray:
        """A mask of ``targets`` holding every target within sensor range of a visited viewpoint (and perhaps a few
        a hair farther): the balls round the viewpoints visited since the last call with these targets, added to
        the mask of that call, so the cost follows the new viewpoints, not the targets."""
        visited = self.graph.visited
        held = self._near_targets
        if held is not None and held[0].shape == targets.shape and np.array_equal(held[0], targets):
            key, done, mask = held
            new = visited.copy()
            new[: len(done)] &= ~done
        else:
            key, mask, new = targets.copy(), np.zeros(targets.size, dtype=bool), visited
        xy = self.graph.poses[new, :2]
        if len(xy):
            tree = self._target_trees.get(self.spec, targets)          # cell units, cell centres at integers
            ox, oy = self.spec.origin_xy_m
            res = self.spec.resolution_m
            rc = np.column_stack([(xy[:, 1] - oy) / res - 0.5, (xy[:, 0] - ox) / res - 0.5])
            for ball in tree.query_ball_point(rc, r=self.sensor.range_m / res * (1 + 1e-6) + 1e-6):
                mask[ball] = True
        self._near_targets = (key, visited.copy(), mask)
        return mask

    def _pairwise(self, cand: np.ndarray) -> np.ndarray:
        """G_S shortest distances [m] among the scout's node (index 0) and the candidates, for tour planners."""
        nodes = np.r_[self.current, cand]
        return dijkstra(self.graph.adjacency(), directed=False, indices=nodes)[:, nodes]

    def _gains_for(self, targets: np.ndarray, *, coverage_tier: bool, rows: np.ndarray | None = None) -> Scored:
        """(psi, tier, d_min [m]) of every node for targets U, with the targets (:class:`Scored`).

        Only ``rows`` (default: the unvisited nodes, the only ones a policy may pick) are scored; the others get
        psi 0, tier 0 and d_min inf, which is what the selection and the published graph read for them.
        """
        n = len(self.graph)
        psi, tier, d_min = np.zeros(n), np.zeros(n, dtype=np.int64), np.full(n, np.inf)
        rows = np.flatnonzero(~self.graph.visited) if rows is None else rows
        if targets.size == 0 or rows.size == 0:
            return Scored(psi, tier, d_min)
        if self._gain_scratch is None:
            self._gain_scratch = (np.zeros(self.spec.rows * self.spec.cols, dtype=np.float32),
                                  np.zeros(self.spec.rows * self.spec.cols, dtype=np.float32))
        psi[rows], tier[rows], d_min[rows] = viewpoint_gains(
            self.grid, self.spec, self.graph.vis_matrix(), rows.size, self.graph.poses[rows, :2], self.frontier_flat,
            targets, beta=self.config.beta, gamma=self.config.gamma, coverage_tier=coverage_tier, with_tier=True,
            facing_range_m=self.sensor.range_m, rows=rows, informative=self._informative_nodes(),
            tree=self._target_trees.get(self.spec, targets), scratch=self._gain_scratch)
        return Scored(psi, tier, d_min, ((rows, targets),))

    # -- Phase 2 -----------------------------------------------------------------------------------------------
    def active_pair(self, components: Components) -> tuple[int, int] | None:
        """The connection under search: the first consecutive goal pair not in one component."""
        lab = components.goal_labels
        for i in range(len(lab) - 1):
            if lab[i] < 0 or lab[i + 1] < 0 or lab[i] != lab[i + 1]:
                return i, i + 1
        return None

    def _phase2_gains(self, components: Components) -> Scored:
        """psi(v; U_2(v)): targets are frontier cells adjacent to or visible from the active goal components
        other than v's home component H(v); candidates homed on a component outside the active connection
        search get 0. While a goal of the active pair is not yet a worker vertex (its surroundings are unobserved),
        the targets are instead the unknown cells within the worker's reach of that goal, with all three tiers."""
        n = len(self.graph)
        pair = self.active_pair(components)
        if pair is None:
            return Scored(np.zeros(n), np.zeros(n, dtype=np.int64), np.full(n, np.inf))
        missing = [gi for gi in pair if components.goal_labels[gi] < 0]
        if missing:
            # a goal that is not yet a worker vertex: observe the cells its worker footprint needs to turn in place
            return self._covering_gains(self._goal_area_unknown(missing))
        groups = self._goal_groups(components)               # label -> vertex positions (k, 2), node ids
        active = list(dict.fromkeys(int(components.goal_labels[gi]) for gi in pair))
        frontier_flat = self.frontier_flat
        frontier_xy = np.column_stack(self.spec.center_of(*np.divmod(frontier_flat, self.spec.cols)))
        front_of = {key: self._component_frontier(*groups[key], frontier_flat, frontier_xy) for key in active}
        home = self._homes(components, groups)
        gains, tiers, d_min = np.zeros(n), np.zeros(n, dtype=np.int64), np.full(n, np.inf)
        scored_for: list[tuple[np.ndarray, np.ndarray]] = []
        for key in active:
            others = [front_of[k] for k in active if k != key]
            targets = unique_int(np.concatenate(others)) if others else np.empty(0, dtype=np.int64)
            mine = np.flatnonzero((home == key) & ~self.graph.visited)
            if targets.size and mine.size:
                g, t, dm, of = self._gains_for(targets, coverage_tier=False, rows=mine)
                gains[mine], tiers[mine], d_min[mine] = g[mine], t[mine], dm[mine]
                scored_for.extend(of)
        return Scored(gains, tiers, d_min, tuple(scored_for))

    def _detour_targets(self, components: Components) -> tuple[list[np.ndarray], tuple[float, int] | None]:
        """U_2 with ``detour_bands``: the unknown cells the worker would sweep (within its circumscribed radius) on
        the shortest open disk path (scoutworker.recon.detour) between the components of the active pair, and those
        around a goal of the pair that is not yet a worker vertex.

        Returns the target sets in priority order and the corridor's (length, open unknown cells), or None when
        there is no corridor. A goal that is not yet a worker vertex comes first: no corridor joins it before the
        worker can stand there. Then, with ``detour_walls_first``, the corridor's unknown cells within a worker
        radius of an observed obstacle: walls continue, so that is where the connection is most likely to be
        closed, and an observation that closes it makes the rest of the corridor moot. Then all of them. Only
        unknown cells a scan can still reach count (:func:`scoutworker.recon.grid.observable_unknown`)."""
        pair = self.active_pair(components)
        if pair is None:
            return [], None
        lab = components.goal_labels
        groups = self._goal_groups(components)
        a, b = (groups[int(lab[i])][0] if lab[i] >= 0 else self.goals_xy[i:i + 1] for i in pair)
        regions, detours = self._regions, self._detours
        assert regions is not None and detours is not None   # both kept with detour_bands
        band, length = detours.band(regions, a, b, self._detour_width_m, self.grid)
        self._corridor_cells = band
        corridor = observable_unknown(self.grid, band[self.grid.reshape(-1)[band] == UNKNOWN])
        progress = (round(length, 6), int(corridor.size)) if np.isfinite(length) else None
        missing = [gi for gi in pair if lab[gi] < 0]
        goal_area = self._goal_area_unknown(missing) if missing else np.empty(0, dtype=np.int64)
        sets = [goal_area] if goal_area.size else []
        if self.config.detour_walls_first and corridor.size:
            near = self._near_occupied(corridor, self._detour_width_m)
            if near.any() and not near.all():
                sets.append(corridor[near])
        if corridor.size:
            sets.append(unique_int(np.concatenate([corridor, goal_area])))
        return sets, progress

    def _near_occupied(self, cells: np.ndarray, radius_m: float) -> np.ndarray:
        """For flat cells: is an occupied cell within ``radius_m``? (One distance transform over their box.)"""
        r, c = np.divmod(cells, self.spec.cols)
        pad = int(math.ceil(radius_m / self.spec.resolution_m)) + 1
        r0, r1 = max(0, int(r.min()) - pad), min(self.spec.rows, int(r.max()) + pad + 1)
        c0, c1 = max(0, int(c.min()) - pad), min(self.spec.cols, int(c.max()) + pad + 1)
        free = self.grid[r0:r1, c0:c1] != OCCUPIED
        if free.all():
            return np.zeros(cells.shape, dtype=bool)
        d = ndimage.distance_transform_edt(free) * self.spec.resolution_m
        return d[r - r0, c - c0] <= radius_m

    def _goal_area_unknown(self, goal_indices: list[int]) -> np.ndarray:
        """Flat indices of the unknown cells the worker covers turning in place at the given goals (g0 = start)."""
        cells = turning_cells(self.spec, self.worker_masks, self.goals_xy[goal_indices])
        return cells[self.grid.reshape(-1)[cells] == UNKNOWN]

    def _goal_groups(self, components: Components) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        groups = {}
        for lab in np.unique(components.goal_labels[components.goal_labels >= 0]):
            ids = components.node_ids[components.labels == lab]
            ids = ids[ids >= 0]
            goal_pts = self.goals_xy[components.goal_labels == lab]
            groups[int(lab)] = (np.vstack([self.graph.poses[ids, :2], goal_pts]), ids)
        return groups

    def _component_frontier(self, points: np.ndarray, node_ids: np.ndarray, frontier_flat: np.ndarray,
                            frontier_xy: np.ndarray) -> np.ndarray:
        """F(H): frontier cells visible from the component's viewpoints or within the worker's reach of a vertex
        (``frontier_xy``: the centres of ``frontier_flat``)."""
        if frontier_flat.size == 0:
            return frontier_flat
        d, _ = cKDTree(points).query(frontier_xy, distance_upper_bound=self.worker_reach_m)
        near = frontier_flat[np.isfinite(d)]
        if node_ids.size:
            cells = np.concatenate([self.graph.vis[int(i)] for i in node_ids])
            visible = cells[self.frontier.reshape(-1)[cells]]
        else:
            visible = np.empty(0, dtype=np.int64)
        return unique_int(np.concatenate([near, visible]))

    def _homes(self, components: Components, groups: dict) -> np.ndarray:
        """H(v): v's own component when it is a worker vertex of a goal component, else the nearest goal group.

        Nearest in the observed map (the paper's words): by G_S distance from the group's viewpoints, so a
        viewpoint on this side of a wall is not homed on the component behind it. A group without viewpoints
        (a goal vertex alone) is reached through the G_S node nearest to its goal; nodes that G_S does not join
        to any group, and every node with ``geodesic_homes`` off, take the nearest group in a straight line.
        """
        n = len(self.graph)
        home = np.full(n, -10**9, dtype=np.int64)
        keys = sorted(groups)
        if not keys:
            return home
        pts = np.vstack([groups[k][0] for k in keys])
        owner = np.concatenate([np.full(groups[k][0].shape[0], k) for k in keys])
        _, idx = cKDTree(pts).query(self.graph.poses[:, :2])
        home[:] = owner[idx]
        if self.config.geodesic_homes and len(keys) > 1:
            best = np.full(n, np.inf)
            nodes = cKDTree(self.graph.poses[:, :2])
            for k in keys:
                points, ids = groups[k]
                sources = ids if ids.size else nodes.query(points)[1]
                d = dijkstra(self.graph.adjacency(), directed=False, indices=np.unique(sources), min_only=True)
                closer = d < best
                best[closer], home[closer] = d[closer], k
        ids, labels = components.node_ids, components.labels
        own = (ids >= 0) & (ids < n) & np.isin(labels, keys)
        home[ids[own]] = labels[own]                   # a node id appears once among the worker vertices
        return home

    def _active_within_reach(self, components: Components, pair) -> bool:
        """True when both goals of the active pair are worker vertices whose components come within bridging reach."""
        if pair is None or (components.goal_labels[list(pair)] < 0).any():
            return False
        groups = self._goal_groups(components)
        a, b = (groups[int(components.goal_labels[i])][0] for i in pair)
        reach = bridging_reach_m(self.config.bridge_radius_m, self.sensor.range_m)
        d, _ = cKDTree(a).query(b, distance_upper_bound=reach)
        return bool(np.isfinite(d).any())

    def _vertices_on_corridor(self, components: Components, active: set[int]) -> int:
        """How many worker vertices of the components ``active`` lie on the last detour corridor's cells."""
        cells = self._corridor_cells
        if not active or cells is None or cells.size == 0:
            return 0
        ids = components.node_ids[np.isin(components.labels, list(active)) & (components.node_ids >= 0)]
        r, c = self.spec.cell_of(self.graph.poses[ids, 0], self.graph.poses[ids, 1])
        inside = self.spec.in_bounds(r, c)
        return int(np.isin(r[inside] * self.spec.cols + c[inside], cells).sum())

    def _count_attempt(self, components: Components, band: tuple[float, int] | None = None) -> bool:
        """Count a failed reconnection attempt; True when the budget is spent.

        A Phase 2 observation is a failed reconnection attempt (our reading of the paper) when the two components
        of the active connection are within the validator's bridging reach, so that its worker planner tried to
        join them and could not, and the observation made no progress: it neither reduced the number of goal
        components, nor grew the active ones, nor observed any of the unknown cells around a goal of the active
        pair that is not yet a worker vertex, nor changed or observed the detour corridor (``band``: its length
        and open unknown cells, from :meth:`_detour_targets`). Progress resets the count. While the components are
        farther apart the scout is still searching for a detour, which is not an attempt; that search ends when no
        positive-gain viewpoint remains.

        With ``seen_corridor_attempts``, while the corridor is seen whole (no open unknown cell left on it) and its
        ends are still not joined, the components growing away from it or the goal areas being seen are no
        progress: the shortest connection the map allows has been looked at entirely, and what the scout adds
        elsewhere does not bring it nearer. Worker vertices of the active components on the corridor's cells
        growing in number still is (the validator bridges between vertices), as are a new corridor and goals
        joined.
        """
        lab = components.goal_labels
        n_groups = len(set(lab.tolist()))
        pair = self.active_pair(components)
        active = {int(lab[i]) for i in pair if lab[i] >= 0} if pair else set()
        size = int(np.isin(components.labels, list(active)).sum()) if active else 0
        missing = [gi for gi in pair if lab[gi] < 0] if pair else []
        unseen = int(self._goal_area_unknown(missing).size) if missing else 0
        if not self.config.progress_attempts:
            # the paper's reading: every Phase 2 observation that does not join goal components is a failed attempt;
            # a goal that is not yet a worker vertex is a component of its own
            n_groups = len(set(lab[lab >= 0].tolist())) + int((lab < 0).sum())
            prev = self._p2.last_progress
            if prev is not None:
                self._p2.failed_attempts = 0 if -n_groups > prev[0] else self._p2.failed_attempts + 1
            self._p2.last_progress = (-n_groups,) if prev is None or -n_groups > prev[0] else prev
            return self._p2.failed_attempts >= self.config.max_reconnect_attempts
        # each measure against its own best so far, for the connection under search (the active pair can change);
        # the corridor's unknown cells against the best for a corridor of its length (a new length, longer when a
        # stretch closed or shorter when the components grew, is progress)
        bests = self._p2.best if self._p2.best is not None else {}
        seen_whole = self.config.seen_corridor_attempts and band is not None and band[1] == 0
        on = self._vertices_on_corridor(components, active) if self.config.seen_corridor_attempts else 0
        now = {"size": size, "seen": -unseen, "on": on}
        first = not bests
        progress = not first and -n_groups > bests["groups"]
        bests["groups"] = max(-n_groups, bests.get("groups", -n_groups))
        held = bests.get(pair)
        if held is None:
            bests[pair] = dict(now, corridor=band)
            progress = progress or not first
        else:
            progress = progress or now["on"] > held["on"] or (any(now[k] > held[k] for k in now) and not seen_whole)
            held.update({k: max(now[k], held[k]) for k in now})
            if band is not None and (held["corridor"] is None or held["corridor"][0] != band[0]
                                     or band[1] < held["corridor"][1]):
                progress, held["corridor"] = True, band
        if progress:
            self._p2.failed_attempts = 0
        elif not first and self._active_within_reach(components, pair):
            self._p2.failed_attempts += 1
        self._p2.best = bests
        return self._p2.failed_attempts >= self.config.max_reconnect_attempts
