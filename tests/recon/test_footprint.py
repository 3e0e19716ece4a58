"""Tests of scoutworker.recon.footprint: validation, radii, corners and the conservative heading/subcell masks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scoutworker.recon.errors import InvalidFootprint, ReconError
from scoutworker.recon.footprint import Disk, FootprintMasks, Rectangle, footprint_from_spec
from scoutworker.recon.grid import GridSpec

SAMPLE_STEP_M = 0.01          # exact footprints are sampled every centimetre, boundary included


@pytest.mark.parametrize("bad", [0.0, -0.3, math.nan, math.inf, -math.inf])
def test_disk_rejects_non_positive_or_non_finite_radius(bad):
    with pytest.raises(InvalidFootprint) as err:
        Disk(bad)
    assert err.value.field == "radius"
    assert err.value.value is bad or (math.isnan(bad) and math.isnan(err.value.value))
    assert isinstance(err.value, ReconError)


@pytest.mark.parametrize(("length", "width", "field"), [
    (0.0, 1.0, "length"), (-1.0, 1.0, "length"), (math.nan, 1.0, "length"), (math.inf, 1.0, "length"),
    (1.0, 0.0, "width"), (1.0, -2.0, "width"), (1.0, math.nan, "width"),
])
def test_rectangle_rejects_bad_sizes(length, width, field):
    with pytest.raises(InvalidFootprint, match=f"footprint {field} must be positive and finite") as err:
        Rectangle(length, width)
    assert err.value.field == field


def test_radii_and_heading_dependence():
    d = Disk(0.3)
    assert (d.inscribed_radius_m, d.circumscribed_radius_m, d.heading_dependent) == (0.3, 0.3, False)
    r = Rectangle(3.0, 4.0)
    assert r.inscribed_radius_m == 1.5
    assert r.circumscribed_radius_m == 2.5
    assert r.heading_dependent


def test_rectangle_corners_counter_clockwise():
    r = Rectangle(2.0, 1.0)
    np.testing.assert_allclose(r.corners(0.0, 0.0, 0.0), [[1, 0.5], [-1, 0.5], [-1, -0.5], [1, -0.5]])
    # heading +90 degrees: the length lies along +y
    np.testing.assert_allclose(r.corners(1.0, 2.0, math.pi / 2),
                               [[0.5, 3.0], [0.5, 1.0], [1.5, 1.0], [1.5, 3.0]], atol=1e-12)


def test_footprint_from_spec():
    assert footprint_from_spec("disk", radius_m=0.3) == Disk(0.3)
    assert footprint_from_spec("rectangle", length_m="3", width_m=2) == Rectangle(3.0, 2.0)
    with pytest.raises(ValueError, match="unknown footprint type 'triangle'"):
        footprint_from_spec("triangle")
    with pytest.raises(InvalidFootprint):
        footprint_from_spec("disk", radius_m=0.0)


def test_mask_bins_and_defaults():
    m = FootprintMasks(Disk(0.3), 0.2)
    assert m.heading_bins == 1                       # a disk looks the same at every heading
    assert m.margin_m == 0.025 and m.sample_step_m == 0.05
    assert m.offsets.shape[:3] == (1, 4, 4) and m.lengths.shape == (1, 4, 4)
    assert m.rotation is m
    r = FootprintMasks(Rectangle(1.6, 1.0), 0.2, heading_bins=8, subcells=2, margin_m=0.05)
    assert r.offsets.shape[:3] == (8, 2, 2)
    assert r.heading_inflation_m == pytest.approx(2 * math.hypot(0.8, 0.5) * math.sin(math.pi / 16))
    grow = r.heading_inflation_m                   # the turning disk holds the heading-grown rectangle
    assert r.rotation.footprint == Disk(math.hypot(0.8 + grow, 0.5 + grow))
    assert r.rotation.margin_m == 0.05


def test_bins_of_poses():
    m = FootprintMasks(Rectangle(1.0, 0.5), 0.2, heading_bins=4, subcells=4)
    row, col, h, sy, sx = m.bins(np.array([0.2, 0.39, -0.01]), np.array([0.45, 0.0, 0.0]),
                                 np.array([0.0, math.pi / 2 + 0.1, -math.pi / 2]), origin_xy_m=(0.0, 0.0))
    np.testing.assert_array_equal(col, [1, 1, -1])
    np.testing.assert_array_equal(row, [2, 0, 0])
    np.testing.assert_array_equal(sx, [0, 3, 3])
    np.testing.assert_array_equal(sy, [1, 0, 0])
    np.testing.assert_array_equal(h, [0, 1, 3])      # yaw rounds to the nearest bin, -90 deg is bin 3


def test_disk_at_cell_corner_covers_exactly_4x4_cells():
    m = FootprintMasks(Disk(0.3), 0.2)
    rows, cols = m.cells(0.2, 0.2, 0.0)
    got = set(zip(rows[0].tolist(), cols[0].tolist()))
    assert got == {(r, c) for r in range(-1, 3) for c in range(-1, 3)}


def test_mask_shifts_with_origin():
    m = FootprintMasks(Disk(0.3), 0.2)
    rows, cols = m.cells(1.2, -0.8, 0.0, origin_xy_m=(1.0, -1.0))     # the same corner in cell units
    assert set(zip(rows[0].tolist(), cols[0].tolist())) == {(r, c) for r in range(-1, 3) for c in range(-1, 3)}


def test_padding_repeats_a_covered_cell():
    m = FootprintMasks(Rectangle(1.0, 0.4), 0.2, heading_bins=8)
    rows, cols = m.cells(np.array([1.0, 1.03]), np.array([1.0, 1.07]), np.array([0.0, 0.7]))
    assert rows.shape == cols.shape == (2, m.offsets.shape[-2])
    for k in range(2):
        _, _, h, sy, sx = m.bins(np.array([1.0, 1.03])[k], np.array([1.0, 1.07])[k], np.array([0.0, 0.7])[k])
        n = int(m.lengths[h, sy, sx])
        real = set(zip(rows[k, :n].tolist(), cols[k, :n].tolist()))
        assert len(real) == n                                    # the real entries are distinct
        assert set(zip(rows[k, n:].tolist(), cols[k, n:].tolist())) <= real


def _exact_cells(fp, x, y, yaw, res) -> set[tuple[int, int]]:
    """Cells holding some point of the exact footprint: 1 cm point grid, boundary and corners included."""
    if isinstance(fp, Disk):
        n = int(math.ceil(2 * fp.radius_m / SAMPLE_STEP_M)) + 1
        u = np.linspace(-fp.radius_m, fp.radius_m, n)
        px, py = (a.ravel() for a in np.meshgrid(u, u))
        inside = np.hypot(px, py) <= fp.radius_m
        ang = np.linspace(0, 2 * math.pi, int(2 * math.pi * fp.radius_m / SAMPLE_STEP_M) + 8)
        px = np.concatenate([px[inside], fp.radius_m * np.cos(ang)])
        py = np.concatenate([py[inside], fp.radius_m * np.sin(ang)])
        wx, wy = x + px, y + py
    else:
        a, b = 0.5 * fp.length_m, 0.5 * fp.width_m
        u = np.linspace(-a, a, int(math.ceil(2 * a / SAMPLE_STEP_M)) + 1)
        v = np.linspace(-b, b, int(math.ceil(2 * b / SAMPLE_STEP_M)) + 1)
        pu, pv = (t.ravel() for t in np.meshgrid(u, v))
        c, s = math.cos(yaw), math.sin(yaw)
        wx, wy = x + pu * c - pv * s, y + pu * s + pv * c
        corners = fp.corners(x, y, yaw)
        wx, wy = np.concatenate([wx, corners[:, 0]]), np.concatenate([wy, corners[:, 1]])
    cols = np.floor(wx / res).astype(np.int64)
    rows = np.floor(wy / res).astype(np.int64)
    return set(zip(rows.tolist(), cols.tolist()))


_MASKS: dict = {}


def _masks(fp, res, bins) -> FootprintMasks:
    key = (fp, res, bins)
    if key not in _MASKS:
        _MASKS[key] = FootprintMasks(fp, res, heading_bins=bins)
    return _MASKS[key]


_FOOTPRINTS = st.one_of(
    st.sampled_from([0.1, 0.25, 0.3, 0.55]).map(Disk),
    st.tuples(st.sampled_from([0.3, 0.8, 1.6]), st.sampled_from([0.2, 0.5, 1.0])).map(lambda t: Rectangle(*t)),
)


@settings(max_examples=80, deadline=None)
@given(fp=_FOOTPRINTS, res=st.sampled_from([0.1, 0.2]), bins=st.sampled_from([8, 72]),
       x=st.floats(-3.0, 3.0), y=st.floats(-3.0, 3.0), yaw=st.floats(-2 * math.pi, 2 * math.pi))
def test_masks_are_conservative(fp, res, bins, x, y, yaw):
    m = _masks(fp, res, bins)
    rows, cols = m.cells(x, y, yaw)
    covered = set(zip(rows[0].tolist(), cols[0].tolist()))
    missing = _exact_cells(fp, x, y, yaw, res) - covered
    assert not missing, f"cells touched by the footprint but not in the mask: {sorted(missing)}"


@settings(max_examples=30, deadline=None)
@given(x=st.floats(-2.0, 2.0), y=st.floats(-2.0, 2.0))
def test_rotation_masks_cover_every_heading(x, y):
    m = _masks(Rectangle(1.6, 0.5), 0.2, 8)
    rows, cols = m.rotation.cells(x, y, 0.0)
    covered = set(zip(rows[0].tolist(), cols[0].tolist()))
    for yaw in np.linspace(0, math.pi, 19):
        assert _exact_cells(m.footprint, x, y, yaw, 0.2) <= covered


def test_reach_bounds_the_mask_cells_of_a_disk():
    """Regression: reach_m used to be 0.5164 m, below the 0.5315 m from this pose to its covered cell (2, 2)."""
    m = FootprintMasks(Disk(0.3), 0.2)
    x, y = 0.1500001, 0.1                             # the far corner of subcell bin (sy, sx) = (2, 3) of cell (0, 0)
    assert tuple(int(v) for v in m.bins(x, y, 0.0)[3:]) == (2, 3)
    rows, cols = m.cells(x, y, 0.0)
    assert (2, 2) in set(zip(rows[0].tolist(), cols[0].tolist()))
    cx, cy = GridSpec(1, 1, 0.2).center_of(rows[0], cols[0])
    assert np.hypot(cx - x, cy - y).max() == pytest.approx(math.hypot(0.35, 0.4), abs=1e-6)
    assert np.hypot(cx - x, cy - y).max() <= m.reach_m


@pytest.mark.parametrize("bins", [8, 72])
@pytest.mark.parametrize("fp", [Disk(0.3), Rectangle(1.6, 1.0), Rectangle(4.85, 2.2)])
def test_reach_bounds_every_mask_cell(fp, bins):
    """reach_m bounds the distance from any pose of a bin to the centre of every cell of its mask."""
    m = FootprintMasks(fp, 0.2, heading_bins=bins)
    res, n = m.resolution_m, m.subcells
    for h in range(m.heading_bins):
        for sy in range(n):
            for sx in range(n):
                k = int(m.lengths[h, sy, sx])
                dr, dc = m.offsets[h, sy, sx, :k].T
                # the pose may be anywhere in its subcell bin: the farthest bin corner from each cell centre
                lo_x, lo_y = sx * res / n - res / 2, sy * res / n - res / 2
                far_x = np.maximum(np.abs(dc * res - lo_x), np.abs(dc * res - lo_x - res / n))
                far_y = np.maximum(np.abs(dr * res - lo_y), np.abs(dr * res - lo_y - res / n))
                assert np.hypot(far_x, far_y).max() <= m.reach_m
