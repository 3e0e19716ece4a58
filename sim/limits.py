"""Bounds on what a scenario may ask for, checked before anything is built from it.

A scenario reaches the services over the wire (``MissionSpec.scenario``) as well as from a file, so these
bounds are what stands between one message and a service that allocates terabytes. Each is generous for
real use (the largest shipped case uses a small fraction of it) and small enough that the largest mission
it admits fits the memory of a robot's computer. Exceeding one is a :class:`scoutworker.sim.errors.ScenarioError`
naming the field, like any other bad value.

Memory per grid cell is what sets the grid bound: the mapper's grid is one byte per cell, but the planner
and the validator keep several per-cell fields each (clearance distances, frontier and informative masks,
the worker planner's 17 lattice classes).
"""

from __future__ import annotations

import math

#: A scenario file [bytes], read before parsing.
MAX_SCENARIO_BYTES = 16 * 2**20
#: How deep YAML collections may nest in a scenario file (the schema needs 3).
MAX_SCENARIO_NESTING = 32
#: A map file (map_server image or MovingAI ``.map``) [bytes], checked before it is read.
MAX_MAP_FILE_BYTES = 512 * 2**20
#: Cells of the ground-truth world map (10 000 x 10 000), checked from the image header or the ``.map``
#: header before any pixel is decoded (Pillow itself refuses images above about 179 M pixels).
MAX_WORLD_CELLS = 100_000_000
#: Cells of the mapper's and planner's grid: the world's extent at ``map_resolution`` (5 000 x 5 000).
MAX_GRID_CELLS = 25_000_000
#: Beams of one scan (a real 2-D lidar has a few thousand).
MAX_BEAMS = 65_536
#: Cells one scan may traverse: beams x range / map_resolution.
MAX_SCAN_CELLS = 20_000_000
#: Heading bins of the footprint masks (0.5 degree).
MAX_HEADING_BINS = 720
#: Entries of a footprint's binned masks: heading bins x 16 sub-cell bins x cells under the footprint.
MAX_FOOTPRINT_MASK_CELLS = 50_000_000
#: Goals of a route, and scout start poses.
MAX_GOALS = 1_000
MAX_STARTS = 1_000
#: Planner integers: viewpoints sampled per map update, beams of the gain prediction, the decision budget.
MAX_CANDIDATES_PER_UPDATE = 10_000
MAX_PLANNING_BEAMS = MAX_BEAMS
MAX_ITERATIONS = 1_000_000


def footprint_mask_cells(circumscribed_radius_m: float, resolution_m: float, heading_bins: int) -> float:
    """An upper bound on the entries of a footprint's binned masks (scoutworker.recon.footprint.FootprintMasks): the
    square of the footprint's reach (its circumscribed radius plus the masks' margins) for every heading bin and
    sub-cell bin. Computed in floats, so a huge radius gives a huge number instead of an allocation."""
    reach = circumscribed_radius_m / resolution_m + 3.0
    if not math.isfinite(reach) or reach > 1e100:
        return math.inf
    return float(heading_bins) * 16.0 * (2.0 * reach + 1.0) ** 2


def grid_cells(width_m: float, height_m: float, resolution_m: float) -> float:
    """Cells of a grid covering ``width_m`` x ``height_m`` at ``resolution_m``, as a float (inf when it
    overflows: a resolution of 1e-320 m must be refused, not raise)."""
    return _ceil(width_m / resolution_m) * _ceil(height_m / resolution_m)


def scan_cells(beams: int, range_m: float, resolution_m: float) -> float:
    """Cells one scan may traverse: beams x cells along a beam, as a float (inf when it overflows)."""
    return float(beams) * _ceil(range_m / resolution_m)


def _ceil(x: float) -> float:
    return float(math.ceil(x)) if math.isfinite(x) else math.inf
