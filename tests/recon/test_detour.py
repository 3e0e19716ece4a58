"""scoutworker.recon.detour: the shortest open disk paths between goal components, where Phase 2 looks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scoutworker.recon.detour import DetourBands, block_cells
from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec
from scoutworker.recon.infeasibility import PossibleRegions

SPEC = GridSpec(100, 100, 0.2)                    # 20 x 20 m
LEFT, RIGHT = np.array([[4.0, 10.0]]), np.array([[16.0, 10.0]])


def _regions(grid: np.ndarray, radius_m: float = 1.0) -> PossibleRegions:
    regions = PossibleRegions(SPEC, radius_m)
    regions.close(np.flatnonzero(grid.reshape(-1) == OCCUPIED))
    return regions


def _wall_with_gap(gap_rows: slice | None) -> np.ndarray:
    """Free left half, unknown right half, a wall across x = 10 m with a gap (rows) left unknown."""
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)
    grid[:, 51:] = UNKNOWN
    grid[:, 50] = OCCUPIED
    if gap_rows is not None:
        grid[gap_rows, 50] = UNKNOWN
    return grid


def _band(grid, a=LEFT, b=RIGHT, width_m=1.0, radius_m=1.0):
    regions = _regions(grid, radius_m)
    bands = DetourBands(SPEC, radius_m)
    cells, length = bands.band(regions, a, b, width_m, grid)
    return cells, length, regions


def test_the_band_runs_through_the_only_opening():
    cells, length, _ = _band(_wall_with_gap(slice(80, 95)), width_m=0.0)   # a 3 m gap at y = 16..19 m
    assert np.isfinite(length)
    r, c = np.divmod(cells, SPEC.cols)
    at_wall = r[c == 50]
    assert at_wall.size and at_wall.min() >= 80 and at_wall.max() < 95
    # up to the gap and back down: longer than the straight 12 m, shorter than a detour around the map
    assert 12.0 < length < 12.0 + 2 * 8.0


def test_a_closed_wall_leaves_no_band():
    cells, length, _ = _band(_wall_with_gap(None))
    assert cells.size == 0 and length == math.inf


def test_an_opening_narrower_than_the_disk_is_closed_and_a_wide_one_is_open():
    assert _band(_wall_with_gap(slice(48, 52)))[1] == math.inf        # 0.8 m for a 2 m disk
    assert np.isfinite(_band(_wall_with_gap(slice(40, 60)))[1])       # 4 m


def test_unknown_space_counts_as_open_and_the_band_is_the_corridor_of_the_shortest_path():
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    narrow, length, _ = _band(grid, width_m=0.0)
    wide, _, _ = _band(grid, width_m=1.0)
    assert length == pytest.approx(12.0, abs=0.3)
    rows, cols = np.divmod(narrow, SPEC.cols)
    assert np.abs(rows - 50).max() <= 1                # the straight line y = 10 m
    assert cols.min() >= 19 and cols.max() <= 81       # from x = 4 m to 16 m
    rows = np.divmod(wide, SPEC.cols)[0]
    assert 4 <= np.abs(rows - 50).max() <= 6           # a metre either side


def test_coarse_blocks_never_join_the_two_sides_of_a_one_cell_wall():
    """The block size keeps possible cells on either side of a thin wall in blocks that are not neighbours, so
    the coarse graph cannot cross it; checked on a fine map where blocks are several cells wide."""
    spec = GridSpec(400, 400, 0.05)
    radius = 1.0
    b = block_cells(spec, radius, max_nodes=10**9)
    assert b > 1
    grid = np.full(spec.shape, FREE, dtype=np.int8)
    grid[:, 200] = OCCUPIED                                           # a wall one cell thick, no gap
    regions = PossibleRegions(spec, radius)
    regions.close(np.flatnonzero(grid.reshape(-1) == OCCUPIED))
    bands = DetourBands(spec, radius, max_nodes=10**9)
    _, length = bands.band(regions, np.array([[5.0, 10.0]]), np.array([[15.0, 10.0]]),
                           0.5, grid)
    assert length == math.inf


def _capped_wall(cells: np.ndarray, radius: float = 0.6, max_nodes: int = 400):
    """A known free map (20 x 20 m at 0.2 m) with ``cells`` (rows, cols) occupied, searched from x = 4 m to 16 m
    on coarse blocks that a node cap makes wider (5 cells) than the disk's sound size (1 cell)."""
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)
    grid[cells] = OCCUPIED
    regions = PossibleRegions(SPEC, radius)
    regions.close(np.flatnonzero(grid.reshape(-1) == OCCUPIED))
    bands = DetourBands(SPEC, radius, max_nodes=max_nodes, block_joins=True)
    assert bands.b == 5 and block_cells(SPEC, radius, 10**9) == 1
    return bands, bands.band(regions, LEFT, RIGHT, 0.0, grid)


def test_capped_blocks_do_not_step_through_a_wall_on_their_side():
    """Both blocks beside a one-cell wall on a block side hold possible cells, but no fine step joins them: the
    coarse graph has no edge across (without the join test the band crosses a closed wall)."""
    closed = (slice(None), 50)                                        # x = 10 m, the first column of a block
    _, (cells, length) = _capped_wall(closed)
    assert length == math.inf and cells.size == 0
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)                   # the default (the setting off) steps across
    grid[closed] = OCCUPIED
    regions = PossibleRegions(SPEC, 0.6)
    regions.close(np.flatnonzero(grid.reshape(-1) == OCCUPIED))
    assert np.isfinite(DetourBands(SPEC, 0.6, max_nodes=400).band(regions, LEFT, RIGHT, 0.0, grid)[1])
    opened = np.ones(SPEC.shape, dtype=bool)
    opened[:, 50] = False
    opened[80:95, 50] = True                                          # a 3 m gap in the same wall
    bands, (cells, length) = _capped_wall(~opened)
    assert np.isfinite(length)
    rows = np.divmod(cells, SPEC.cols)[0][np.divmod(cells, SPEC.cols)[1] == 50]
    assert rows.size and rows.min() >= 80 and rows.max() < 95         # through the gap only


def test_capped_blocks_do_not_cut_a_corner_across_a_diagonal_wall():
    """A wall of whole blocks along the blocks' diagonal (a building's corners in a chain): the blocks on either
    side of it are diagonal neighbours whose corner cells lie beside the wall, where the disk does not fit, so
    no diagonal edge joins them (without the join test the coarse graph cuts every corner)."""
    wall = np.zeros(SPEC.shape, dtype=bool)
    for k in range(20):
        wall[5 * k:5 * k + 5, 5 * k:5 * k + 5] = True
    _, (cells, length) = _capped_wall(wall)
    assert length == math.inf and cells.size == 0


def test_every_coarse_edge_joins_open_cells_by_a_fine_step():
    """On random walls under a node cap, each open coarse edge has a fine 8-step from an open cell of one block
    to an open cell of the other, and each closed edge between two passable blocks has none (checked cell by
    cell)."""
    rng = np.random.default_rng(3)
    radius = 0.6
    for _ in range(3):
        grid = np.full(SPEC.shape, FREE, dtype=np.int8)
        for _ in range(12):
            r0, c0 = rng.integers(0, 100, size=2)
            if rng.random() < 0.5:
                grid[r0, max(0, c0 - 20):c0 + 20] = OCCUPIED
            else:
                grid[max(0, r0 - 20):r0 + 20, c0] = OCCUPIED
        regions = PossibleRegions(SPEC, radius)
        regions.close(np.flatnonzero(grid.reshape(-1) == OCCUPIED))
        bands = DetourBands(SPEC, radius, max_nodes=400, block_joins=True)
        bands.band(regions, LEFT, RIGHT, 0.0, grid)
        b, cc = bands.b, bands.shape[1]
        open_ = regions.possible
        rows, cols = np.nonzero(open_)
        block = (rows // b) * cc + cols // b
        cell_block = np.full(SPEC.shape, -1)
        cell_block[rows, cols] = block
        joined = set()
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            r2, c2 = rows + dr, cols + dc
            inside = (r2 < SPEC.rows) & (c2 >= 0) & (c2 < SPEC.cols)
            other = cell_block[r2[inside], c2[inside]]
            mine = block[inside]
            keep = (other >= 0) & (other != mine)
            joined |= {(int(x), int(y)) for x, y in zip(mine[keep], other[keep])}
            joined |= {(int(y), int(x)) for x, y in zip(mine[keep], other[keep])}
        passable = bands._passable
        seen_closed = 0
        for src, dst, w in zip(bands._src, bands._dst, bands._graph.data):
            if not (passable[src] and passable[dst]):
                assert w == math.inf
            elif np.isfinite(w):
                assert (int(src), int(dst)) in joined
            else:
                assert (int(src), int(dst)) not in joined
                seen_closed += 1
        assert seen_closed > 0                                         # the join test closed edges


def test_distances_are_kept_until_the_possible_cells_change(monkeypatch):
    import scoutworker.recon.detour
    calls = []
    real = scoutworker.recon.detour.dijkstra
    monkeypatch.setattr(scoutworker.recon.detour, "dijkstra",
                        lambda *a, **k: calls.append(k.get("limit")) or real(*a, **k))
    grid = _wall_with_gap(slice(80, 95))
    regions = _regions(grid)
    bands = DetourBands(SPEC, 1.0)
    first = bands.band(regions, LEFT, RIGHT, 1.0, grid)[1]
    searched = len(calls)
    assert searched >= 2 and all(np.isfinite(limit) for limit in calls)   # from each end, never the whole map
    assert bands.band(regions, LEFT, RIGHT, 1.0, grid)[1] == first
    assert len(calls) == searched                                     # kept
    regions.close(np.array([SPEC.flat(5, 5)]))                        # far from every shortest path
    assert bands.band(regions, LEFT, RIGHT, 1.0, grid)[1] == first
    assert len(calls) == searched                                     # the band is kept: no path was touched
    r = np.arange(80, 95)
    regions.close(SPEC.flat(r, np.full(r.shape, 50)))                 # the gap turns out to be wall
    assert bands.band(regions, LEFT, RIGHT, 1.0, grid)[1] == math.inf
    assert len(calls) > searched                                      # searched again, out to the whole map
    assert calls[-1] == math.inf


# coarse blocks of 1 and 4 cells (the second takes about 6 s, so it runs with the slow tests), and of 5 cells set
# by a node cap, where the fit test's closures also close the joins of blocks
@pytest.mark.parametrize("radius, max_nodes", [(0.6, 65536), pytest.param(1.5, 65536, marks=pytest.mark.slow),
                                               (0.6, 400)])
def test_a_band_kept_up_to_date_with_the_worker_fit_equals_one_computed_afresh(radius, max_nodes):
    """The same with the worker's fit test, on a known map where free cells turn occupied (walls appearing where
    the worker fitted): the kept instance has tested and closed cells off earlier bands, the fresh one only along
    its own, and both give the same corridor and length."""
    from scoutworker.recon.footprint import FootprintMasks, Rectangle
    masks = FootprintMasks(Rectangle(2 * radius + 1.0, 2 * radius), SPEC.resolution_m, heading_bins=36)
    rng = np.random.default_rng(11)
    misfits = 0
    for trial in range(4):
        grid = np.full(SPEC.shape, FREE, dtype=np.int8)
        regions = PossibleRegions(SPEC, radius)
        kept = DetourBands(SPEC, radius, masks=masks, max_nodes=max_nodes, block_joins=True)
        a, b = rng.uniform(1, 19, size=(2, 2)), rng.uniform(1, 19, size=(2, 2))
        for step in range(10):
            r0, c0 = rng.integers(0, 100, size=2)
            horizontal = rng.random() < 0.5
            length = int(rng.integers(20, 90))
            rr = np.full(length, r0) if horizontal else np.clip(r0 + np.arange(length), 0, 99)
            cc = np.clip(c0 + np.arange(length), 0, 99) if horizontal else np.full(length, c0)
            cells = np.unique(SPEC.flat(rr, cc))
            was_free = cells[grid.reshape(-1)[cells] == FREE]
            grid.reshape(-1)[cells] = OCCUPIED
            regions.close(cells)
            kept.occupied_from_free(was_free)
            got = kept.band(regions, a, b, radius, grid)
            fresh = DetourBands(SPEC, radius, masks=masks, max_nodes=max_nodes, block_joins=True).band(
                regions, a, b, radius, grid)
            assert got[1] == pytest.approx(fresh[1]) or got[1] == fresh[1] == math.inf, (trial, step)
            assert np.array_equal(np.sort(got[0]), np.sort(fresh[0])), (trial, step)
        misfits += int(kept._fit.misfit.sum())
    assert misfits > 0                                                 # the fit test closed cells


# coarse blocks of 1 and 4 cells (sound sizes), and of 5 cells set by a node cap over a disk whose sound size is 1
@pytest.mark.parametrize("radius, max_nodes", [(0.6, 65536), (1.5, 65536), (0.6, 400)])
def test_a_band_kept_up_to_date_equals_one_computed_afresh(radius, max_nodes):
    """Cells closing one batch at a time (the incremental weights over the changed window, the joins of blocks
    tested again there, the kept band, the search limits and their doubling, the band reused as components grow
    or found again within itself) give the same corridor and length as a new instance on the final cells, on
    random maps with walls appearing, some of which cut the map in two (no path)."""
    rng = np.random.default_rng(7)
    assert (block_cells(SPEC, radius, 65536) > 1) == (radius > 1)
    assert block_cells(SPEC, radius, max_nodes) == (5 if max_nodes == 400 else block_cells(SPEC, radius, 65536))
    grow = np.random.default_rng(11)                   # the components' growth, apart from the walls' draws
    no_path, reused = 0, []
    for trial in range(10):
        grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
        regions = PossibleRegions(SPEC, radius)
        kept = DetourBands(SPEC, radius, max_nodes=max_nodes, block_joins=True)
        real_reuse = kept._reuse
        kept._reuse = lambda *args, real=real_reuse: reused.append(real(*args)) or reused[-1]
        a, b = rng.uniform(1, 19, size=(3, 2)), rng.uniform(1, 19, size=(2, 2))
        for step in range(8):
            if grow.random() < 0.3:                                    # a component grows (one end at a time)
                if grow.random() < 0.5:
                    a = np.vstack([a, grow.uniform(1, 19, size=(1, 2))])
                else:
                    b = np.vstack([b, grow.uniform(1, 19, size=(1, 2))])
            r0, c0 = rng.integers(0, 100, size=2)
            horizontal = rng.random() < 0.5
            length = int(rng.integers(10, 60))
            if rng.random() < 0.25:                                    # a wall across the whole map
                length, r0, c0 = 100, (0 if not horizontal else r0), (0 if horizontal else c0)
            rr = np.full(length, r0) if horizontal else np.clip(r0 + np.arange(length), 0, 99)
            cc = np.clip(c0 + np.arange(length), 0, 99) if horizontal else np.full(length, c0)
            if max_nodes == 400:                       # under the cap, walls as thick as two blocks, so they cut
                across = np.arange(9)[:, None]
                rr, cc = np.broadcast_arrays(np.clip(rr[None, :] + (across if horizontal else 0), 0, 99),
                                             np.clip(cc[None, :] + (0 if horizontal else across), 0, 99))
                rr, cc = rr.reshape(-1), cc.reshape(-1)
            grid[rr, cc] = OCCUPIED
            regions.close(SPEC.flat(rr, cc))
            if rng.random() < 0.3:                                     # versions skipped between calls
                continue
            got = kept.band(regions, a, b, radius, grid)
            afresh = DetourBands(SPEC, radius, max_nodes=max_nodes, block_joins=True)
            fresh = afresh.band(regions, a, b, radius, grid)
            no_path += fresh[1] == math.inf
            assert np.array_equal(kept._graph.data, afresh._graph.data)      # the weights, edge for edge
            assert got[1] == pytest.approx(fresh[1]) or got[1] == fresh[1] == math.inf, (trial, step)
            assert np.array_equal(np.sort(got[0]), np.sort(fresh[0])), (trial, step)
    assert no_path > 0                                                 # the no-path case was met
    assert sum(r is not None for r in reused) > 0 and sum(r is None for r in reused) > 0


def test_the_corridor_does_not_reach_across_a_wall_it_runs_beside():
    """A path along a wall (y = 10 m) with unknown space behind it: the corridor is as wide as asked on the
    open side and stops at the wall."""
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)
    grid[:49, :] = UNKNOWN                                            # behind the wall
    grid[49, :] = OCCUPIED                                            # the wall, one cell thick, at y = 9.8 m
    a, b = np.array([[4.0, 11.2]]), np.array([[16.0, 11.2]])          # 1.2 m from the wall: the disk just fits
    cells, length, _ = _band(grid, a, b, width_m=2.0)
    assert np.isfinite(length)
    rows = np.divmod(cells, SPEC.cols)[0]
    assert rows.min() >= 50 and rows.max() >= 64                      # nothing behind the wall; 2 m on the open side


def _two_openings(narrow_rows: slice) -> np.ndarray:
    """A known map cut at x = 10 m by a wall with an opening ``narrow_rows`` on the straight line and a 4.2 m one
    near the top edge."""
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)
    grid[:, 50] = OCCUPIED
    grid[narrow_rows, 50] = FREE
    grid[78:99, 50] = FREE
    return grid


def _worker_band(grid, masks):
    regions = _regions(grid, 1.0)                       # the worker's inscribed disk (3 x 2 m: r = 1 m)
    return DetourBands(SPEC, 1.0, masks=masks).band(regions, LEFT, RIGHT, 1.0, grid)


def test_an_opening_the_disk_passes_but_the_worker_fits_at_no_heading_is_closed_once_seen_whole():
    """A 1.6 m opening: the proof's disk of the 2 m wide worker passes it (its margins allow two cell diagonals),
    no pose of the worker does. With the worker's masks the band takes the 4.2 m opening instead; while the
    opening's surroundings are partly unknown it stays open."""
    from scoutworker.recon.footprint import FootprintMasks, Rectangle
    masks = FootprintMasks(Rectangle(3.0, 2.0), SPEC.resolution_m, heading_bins=72)
    grid = _two_openings(slice(46, 54))
    disk_only = _worker_band(grid, None)
    assert disk_only[1] == pytest.approx(12.0, abs=0.5)                # straight through the narrow opening
    cells, length = _worker_band(grid, masks)
    assert length > 16.0                                               # up to the wide opening and back
    at_wall = divmod_rows(cells, 50)
    assert at_wall.size and at_wall.min() >= 78
    partly_unknown = grid.copy()
    partly_unknown[40:60, 53:60] = UNKNOWN                             # beyond the opening, unseen
    assert _worker_band(partly_unknown, masks)[1] == pytest.approx(12.0, abs=0.5)
    wide_enough = _two_openings(slice(42, 58))                         # 3.2 m: the worker fits across it
    assert _worker_band(wide_enough, masks)[1] == pytest.approx(12.0, abs=0.5)


def divmod_rows(cells: np.ndarray, col: int) -> np.ndarray:
    """The rows of the flat cells that lie in column ``col``."""
    r, c = np.divmod(cells, SPEC.cols)
    return r[c == col]


def test_the_band_equals_every_shortest_path_searched_from_every_source():
    """Against plain searches of the whole coarse graph from all sources (no limits, no source left out): many
    sources of one end lie far from the other, where the searches leave them out."""
    from scipy.sparse.csgraph import dijkstra
    rng = np.random.default_rng(5)
    for trial in range(6):
        grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
        for _ in range(6):
            r0, c0 = rng.integers(0, 100, size=2)
            grid[r0, max(0, c0 - 30):c0 + 30] = OCCUPIED
        regions = _regions(grid, 0.6)
        a = np.vstack([rng.uniform(1, 6, size=(12, 2)), rng.uniform(1, 19, size=(3, 2))])   # a spread end
        b = rng.uniform(14, 19, size=(2, 2))
        bands = DetourBands(SPEC, 0.6)
        cells, length = bands.band(regions, a, b, 0.0, grid)
        sa, sb = bands._sources(a), bands._sources(b)
        da = dijkstra(bands._graph, directed=True, indices=sa, min_only=True)
        db = dijkstra(bands._graph, directed=True, indices=sb, min_only=True)
        best = da[sb].min()
        if not np.isfinite(best):
            assert length == math.inf
            continue
        assert length == pytest.approx(best * bands.b * SPEC.resolution_m)
        coarse = np.flatnonzero(da + db <= best + 0.25)
        r, c = np.divmod(cells, SPEC.cols)
        got = np.unique(r // bands.b * bands.shape[1] + c // bands.b)
        assert np.array_equal(got, coarse), trial


def test_distance_to_goes_round_a_wall_and_never_through_it():
    """The disk distance to target cells: round the wall through its opening (unknown counts as open), inf where
    a closed wall cuts the targets off, equal to the straight line in the open."""
    grid = _wall_with_gap(slice(80, 95))                          # gap at y = 16..19 m
    regions = _regions(grid, 0.3)
    ways = DetourBands(SPEC, 0.3, block_joins=True)
    target = np.array([SPEC.flat(*SPEC.cell_of(16.0, 10.0))])
    far, near = ways.distance_to(regions, target, np.array([[4.0, 10.0], [14.0, 10.0]]))
    # round the gap: up to y = 16 m at the wall and back down (2 x 8.5 m), against 12 m straight
    assert 16.0 < far < 18.0
    assert near == pytest.approx(2.0, abs=2 * math.sqrt(2) * ways.b * SPEC.resolution_m)
    closed = _wall_with_gap(None)
    fresh = DetourBands(SPEC, 0.3, block_joins=True)
    assert fresh.distance_to(_regions(closed, 0.3), target, np.array([[4.0, 10.0]]))[0] == math.inf
