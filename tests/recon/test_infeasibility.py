"""scoutworker.recon.infeasibility: observed obstacles that separate goals for the worker's inscribed disk."""

from __future__ import annotations

import numpy as np
import pytest

from scoutworker.recon.grid import FREE, OCCUPIED, UNKNOWN, GridSpec
from scoutworker.recon.infeasibility import PossibleRegions, possible_regions, separated_goals

SPEC = GridSpec(50, 100, 0.2)                     # 20 x 10 m
GOALS = np.array([[4.0, 5.0], [16.0, 5.0]])       # either side of x = 10 m


def _wall(door_m: float, *, unknown_beyond=True) -> np.ndarray:
    """A wall of occupied cells across x = 10 m with a door of ``door_m`` centred at y = 5 m; free to its left,
    unknown (never seen) to its right."""
    grid = np.full(SPEC.shape, FREE, dtype=np.int8)
    if unknown_beyond:
        grid[:, 51:] = UNKNOWN
    grid[:, 50] = OCCUPIED
    half = int(round(door_m / 2 / 0.2))
    grid[25 - half:25 + half, 50] = FREE if door_m > 0 else OCCUPIED
    return grid


def test_a_closed_wall_separates_the_goals_whatever_is_unknown_behind_it():
    labels = possible_regions(_wall(0.0), SPEC, 1.0)
    assert separated_goals(labels, SPEC, GOALS) == [(0, 1)]


def test_a_door_narrower_than_the_disk_separates_and_a_wide_one_does_not():
    assert separated_goals(possible_regions(_wall(1.2), SPEC, 1.0), SPEC, GOALS) == [(0, 1)]
    assert separated_goals(possible_regions(_wall(2.8), SPEC, 1.0), SPEC, GOALS) == []


def test_the_proof_never_closes_a_door_the_disk_fits_through():
    """Conservative by construction: a door just wider than the disk (2.0 m for radius 0.9 m) stays open."""
    assert separated_goals(possible_regions(_wall(2.0), SPEC, 0.9), SPEC, GOALS) == []


def test_an_unobserved_gap_in_the_wall_leaves_it_open():
    grid = _wall(0.0)
    grid[2:20, 50] = UNKNOWN                      # part of the wall never seen
    assert separated_goals(possible_regions(grid, SPEC, 1.0), SPEC, GOALS) == []


def test_three_goals_report_only_the_separated_pair():
    grid = _wall(0.0)
    goals = np.array([[2.0, 5.0], [6.0, 5.0], [16.0, 5.0]])
    assert separated_goals(possible_regions(grid, SPEC, 1.0), SPEC, goals) == [(1, 2)]


def test_kept_regions_equal_a_fresh_computation_over_a_reveal_sequence():
    rng = np.random.default_rng(5)
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    kept = PossibleRegions(SPEC, 1.0)
    for _ in range(12):
        new = rng.choice(grid.size, size=40, replace=False)
        new = new[grid.reshape(-1)[new] != OCCUPIED]
        grid.reshape(-1)[new] = OCCUPIED
        kept.close(new)
        fresh = possible_regions(grid, SPEC, 1.0)
        assert np.array_equal(kept.possible, fresh > 0)
        # same partition, whatever the label numbers
        a, b = kept.labels(), fresh
        pairs = np.unique(np.stack([a.ravel(), b.ravel()]), axis=1)
        assert len(np.unique(pairs[0])) == len(np.unique(pairs[1])) == pairs.shape[1]


def test_changed_since_bounds_every_cell_that_closed_after_a_version():
    rng = np.random.default_rng(11)
    grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
    kept = PossibleRegions(SPEC, 1.0)
    history = [kept.possible.copy()]
    for _ in range(6):
        new = rng.choice(grid.size, size=5, replace=False)
        kept.close(new)
        history.append(kept.possible.copy())
    assert kept.changed_since(kept.version) is None
    for since in range(kept.version):
        r0, r1, c0, c1 = kept.changed_since(since)
        closed = history[since] & ~kept.possible
        rows, cols = np.nonzero(closed)
        assert closed.any()
        assert rows.min() >= r0 and rows.max() < r1 and cols.min() >= c0 and cols.max() < c1
        outside = np.ones(SPEC.shape, dtype=bool)
        outside[r0:r1, c0:c1] = False
        assert not (closed & outside).any()


def _partition(labels: np.ndarray, cells: np.ndarray) -> list[frozenset]:
    """The watched cells grouped by region (cells with no region left out)."""
    lab = labels.reshape(-1)[cells]
    return sorted((frozenset(cells[lab == v].tolist()) for v in np.unique(lab[lab > 0])), key=min)


@pytest.mark.parametrize("radius", [0.6, 0.35])       # 0.35 m: the cells at the map's edge are possible too
def test_the_regions_of_the_watched_cells_change_only_where_a_split_is_counted(radius):
    """Walls grown segment by segment (corridors closing, rooms and pockets forming) on random maps: whenever
    ``splits`` stands, the watched cells left open fall into the same regions as before, by a fresh labelling of
    the whole map; walls did cut regions here, and the count rose at well under half the changes (the whole map is
    labelled again only then)."""
    rng = np.random.default_rng(3)
    counted = cut = closes = 0
    for trial in range(6):
        watched = rng.choice(SPEC.rows * SPEC.cols, size=12, replace=False)
        kept = PossibleRegions(SPEC, radius, watched=watched)
        grid = np.full(SPEC.shape, UNKNOWN, dtype=np.int8)
        last = _partition(possible_regions(grid, SPEC, radius), watched)
        for step in range(25):
            r0, c0 = rng.integers(0, SPEC.rows), rng.integers(0, SPEC.cols)
            length = int(rng.integers(5, 60))
            if rng.random() < 0.5:
                rr, cc = np.full(length, r0), np.clip(c0 + np.arange(length), 0, SPEC.cols - 1)
            else:
                rr, cc = np.clip(r0 + np.arange(length), 0, SPEC.rows - 1), np.full(length, c0)
            new = np.unique(SPEC.flat(rr, cc))
            new = new[grid.reshape(-1)[new] != OCCUPIED]
            grid.reshape(-1)[new] = OCCUPIED
            splits, version = kept.splits, kept.version
            kept.close(new)
            now = _partition(possible_regions(grid, SPEC, radius), watched)
            alive = frozenset(watched[kept.possible.reshape(-1)[watched]].tolist())
            unsplit = sorted((group & alive for group in last if group & alive), key=min)   # less closed cells
            if kept.splits == splits:
                assert now == unsplit, (trial, step)
            counted += kept.splits > splits
            closes += kept.version > version
            cut += now != unsplit
            last = now
    assert cut > 0 and counted < closes // 2


def test_a_goal_walled_in_inside_one_change_is_a_split():
    """A ring of wall closed round a watched cell by one change: the piece it leaves reaches nothing outside the
    change, and is counted (the rest of the map is not cut); with only a cell outside watched, it is not."""
    cell, outside = SPEC.flat(25, 50), SPEC.flat(5, 5)
    for watch, want in ((cell, 1), (outside, 0)):
        kept = PossibleRegions(SPEC, 0.35, watched=np.array([watch]))
        r, c = np.meshgrid(np.arange(15, 36), np.arange(40, 61), indexing="ij")
        edge = (r == 15) | (r == 35) | (c == 40) | (c == 60)
        kept.close(SPEC.flat(r[edge], c[edge]))
        labels = kept.labels().reshape(-1)
        assert labels[cell] > 0 and labels[cell] != labels[outside]               # walled in, and open
        assert kept.splits == want, watch


def test_a_wall_seen_in_pieces_that_leaves_every_region_joined_is_no_split():
    """Each piece of a wall cuts its own change's box in two, but the map stays joined round the wall's ends; the
    inside of a thick obstacle, closed off once its outline is whole, holds no watched cell: neither counts, and
    the map is not labelled again for them. The cut across the whole map does count."""
    kept = PossibleRegions(SPEC, 0.35, watched=np.array([SPEC.flat(5, 5), SPEC.flat(45, 95)]))
    for c in range(20, 60, 10):                                          # a wall along row 25, piece by piece
        kept.close(SPEC.flat(np.full(10, 25), np.arange(c, c + 10)))
    r, c = np.meshgrid(np.arange(5, 21), np.arange(70, 91), indexing="ij")   # a block's outline, side by side
    outline = (r == 5) | (r == 20) | (c == 70) | (c == 90)
    kept.close(SPEC.flat(r[outline & (c < 80)], c[outline & (c < 80)]))
    kept.close(SPEC.flat(r[outline & (c >= 80)], c[outline & (c >= 80)]))
    assert kept.splits == 0
    kept.close(SPEC.flat(np.arange(50), np.full(50, 65)))                # a wall across the map, row 0 to 49
    assert kept.splits == 1
    labels = kept.labels().reshape(-1)
    assert labels[SPEC.flat(5, 5)] != labels[SPEC.flat(45, 95)]
