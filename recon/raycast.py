"""Exact, vectorised grid traversal of many beams at once (Amanatides-Woo without the loop)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .grid import GridSpec

#: Segments shorter than this [m] (a beam grazing a cell corner) are not reported: they carry no information
#: and would make the result depend on floating-point rounding of the beam angle.
MIN_SEGMENT_M = 1e-4


@dataclass(frozen=True)
class BeamCells:
    """The cells crossed by a bundle of beams, one row per (beam, cell) segment, in order along each beam.

    ``beam`` is the beam index, ``row``/``col`` the cell (possibly outside the grid: ``inside`` says),
    ``t_in_m``/``t_out_m`` the distances [m] from the beam origin where the beam enters and leaves the cell,
    ``order`` the segment's position along its beam (0 = the origin cell). Arrays are (B, S) with ``valid``
    marking real segments.
    """

    row: np.ndarray
    col: np.ndarray
    t_in_m: np.ndarray
    t_out_m: np.ndarray
    valid: np.ndarray
    inside: np.ndarray


def traverse(spec: GridSpec, origins_xy_m: np.ndarray, angles_rad: np.ndarray, max_range_m: float) -> BeamCells:
    """Every cell each beam crosses from its origin up to ``max_range_m``.

    Parameters
    ----------
    spec : GridSpec
    origins_xy_m : array (B, 2) or (2,)
        Beam origins [m]; one origin is broadcast to every beam.
    angles_rad : array (B,)
        Beam directions in the map frame [rad].
    max_range_m : float
        Beams stop here [m].

    Returns
    -------
    BeamCells with (B, S) arrays; segments are exact: the beam leaves a cell exactly where it crosses a grid line.
    """
    angles = np.asarray(angles_rad, dtype=float)
    nb = angles.shape[0]
    origins = np.broadcast_to(np.asarray(origins_xy_m, dtype=float), (nb, 2))
    res = spec.resolution_m
    dx, dy = np.cos(angles), np.sin(angles)
    fx = (origins[:, 0] - spec.origin_xy_m[0]) / res            # origin in cell units
    fy = (origins[:, 1] - spec.origin_xy_m[1]) / res
    m = int(np.ceil(max_range_m / res)) + 2
    k = np.arange(1, m + 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        # parameters where the beam crosses vertical (x) and horizontal (y) grid lines, in metres
        first_x = np.where(dx > 0, np.floor(fx) + 1, np.ceil(fx) - 1)
        first_x = np.where((dx < 0) & (fx == np.floor(fx)), fx - 1, first_x)
        lines_x = first_x[:, None] + np.sign(dx)[:, None] * (k[None, :] - 1)
        tx = (lines_x - fx[:, None]) * res / dx[:, None]
        first_y = np.where(dy > 0, np.floor(fy) + 1, np.ceil(fy) - 1)
        first_y = np.where((dy < 0) & (fy == np.floor(fy)), fy - 1, first_y)
        lines_y = first_y[:, None] + np.sign(dy)[:, None] * (k[None, :] - 1)
        ty = (lines_y - fy[:, None]) * res / dy[:, None]
    tx = np.where(np.isfinite(tx) & (tx > 0), tx, np.inf)
    ty = np.where(np.isfinite(ty) & (ty > 0), ty, np.inf)
    t = np.sort(np.concatenate([np.zeros((nb, 1)), tx, ty], axis=1), axis=1)
    t = np.minimum(t, max_range_m)
    t_in, t_out = t[:, :-1], t[:, 1:]
    valid = (t_out - t_in) > MIN_SEGMENT_M
    mid = 0.5 * (t_in + t_out)
    col = np.floor(fx[:, None] + mid * dx[:, None] / res).astype(np.int64)
    row = np.floor(fy[:, None] + mid * dy[:, None] / res).astype(np.int64)
    inside = spec.in_bounds(row, col)
    # a beam ends where it leaves the grid: nothing beyond the map edge is observable
    left = np.cumsum(~inside & valid, axis=1) > 0
    first_out = left & ~np.pad(left, ((0, 0), (1, 0)))[:, :-1]
    valid &= ~left | first_out
    return BeamCells(row, col, t_in, t_out, valid, inside & valid)


def first_hit(cells: BeamCells, blocked: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the first blocking segment of each beam and whether there is one.

    ``blocked`` is a boolean grid; a segment outside the grid blocks too (the world ends there).
    """
    rr = np.clip(cells.row, 0, blocked.shape[0] - 1)
    cc = np.clip(cells.col, 0, blocked.shape[1] - 1)
    hit = cells.valid & (~cells.inside | blocked[rr, cc])
    has = hit.any(axis=1)
    return np.argmax(hit, axis=1), has
