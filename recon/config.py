"""The planner's settings (the scenario's ``planner:`` block): plain data, so that what only reads them (the
scenario loader, the ground-truth oracle's side of the simulator) imports no planner code."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PAPER_VARIANT", "PlannerConfig"]


@dataclass(frozen=True)
class PlannerConfig:
    """Tuning of the planner (the scenario's ``planner:`` block); distances in metres."""

    eta: float = 5.0
    beta: float = 1.0
    gamma: float = 0.7
    coverage_threshold: float = 0.98
    max_reconnect_attempts: int = 8
    max_iterations: int = 0               # the decision budget; 0 = scale with the map (see ScoutPlanner.cap)
    heading_bins: int = 72
    candidate_spacing_m: float = 1.0
    candidates_per_update: int = 24
    planning_beams: int = 120
    bridge_radius_m: float = 0.0          # the validator's bridging reach; 0 = 2 x sensor range
    strict_tiers: bool = True             # select within the highest gain tier present; False: J over all (paper)
    euclidean_way: bool = True            # Euclidean tier alone: least d* + d_min; False: J as everywhere (paper)
    progress_attempts: bool = True        # our attempt rule (see _count_attempt); False: the paper's
    refute_segments: bool = True          # a segment seen obstructed stops holding Phase 1 open; False: paper
    phase1_patience_diagonals: float = 2.0  # Phase 1 ends once the scout has been sent this many map diagonals
                                          # since its coverage last rose (Phase 2 takes over); 0: never
    phase1_ends_at_refutation: bool = False  # Phase 1 ends once any segment is refuted (Phase 2's corridors
                                          # take over); off: it makes some runs travel more (docs/maps.md)
    fine_bridge_headings: bool = False    # the validator's bridges also at 16 headings where 8 find no path;
                                          # off: it makes some runs travel more (docs/maps.md)
    geodesic_way: bool = False            # the Euclidean tier's d_min round the obstacles observed (the scout's
                                          # disk, unknown open); off: no clearer gain on held-out maps, urban_large
                                          # longer (docs/maps.md)
    geodesic_homes: bool = True           # H(v) nearest through G_S (the observed map); False: straight line
    prove_infeasibility: bool = True      # end with infeasible_proven once observed obstacles separate the goals
    detour_bands: bool = True             # Phase 2 observes the shortest open disk paths between the goal
                                          # components (scoutworker.recon.detour) before F(H); False: F(H) only (paper)
    detour_walls_first: bool = True       # the corridor's unknown cells next to observed walls first
    detour_block_joins: bool = False      # coarse blocks wider than the sound size joined only where a fine step
                                          # joins them (scoutworker.recon.detour); off: worker-as-scout travels
                                          # more on urban_large and a held-out map (docs/maps.md)
    seen_corridor_attempts: bool = False  # while the corridor is seen whole and its ends not joined, components
                                          # growing off it are no progress (see _count_attempt); off: it loses
                                          # a validated route on the real-map suite (docs/maps.md)
    turning_spots: bool = False           # G_W also on the worker's own turning spots in every build, not only in
                                          # the final check (scoutworker.recon.validator)
    thorough_before_giving_up: bool = True  # once the attempt budget is spent, the validator builds G_W from
                                          # then on as its final check does (16 headings, its own turning spots)
                                          # and the search goes on where that shows progress; False: it ends
    phase2: bool = True


#: The paper as written (the scenario's ``variant: paper``): the settings where our choices differ from its text.
#: Homes stay geodesic: the paper says "nearest ... in the observed map".
PAPER_VARIANT = {"strict_tiers": False, "euclidean_way": False, "progress_attempts": False,
                 "refute_segments": False, "phase1_patience_diagonals": 0.0, "prove_infeasibility": False,
                 "detour_bands": False, "thorough_before_giving_up": False}
