"""Shared fixtures of the service tests: scenario paths and an independent ground-truth route check."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

SCENARIOS = Path(__file__).resolve().parents[2] / "sim" / "scenarios"


@pytest.fixture
def scenario_path():
    return lambda name: SCENARIOS / f"{name}.yaml"


def worker_points_along(route: np.ndarray, length_m: float, width_m: float, step_m: float = 0.04) -> np.ndarray:
    """Points (k, 2) [m] densely covering the worker rectangle swept along ``route``, heading along each segment,
    turning in place at every interior vertex. Written independently of recon's footprint masks."""
    u = np.arange(-length_m / 2, length_m / 2 + 1e-9, step_m)
    v = np.arange(-width_m / 2, width_m / 2 + 1e-9, step_m)
    u = np.union1d(u, [length_m / 2])
    v = np.union1d(v, [width_m / 2])
    uu, vv = np.meshgrid(u, v)
    body = np.column_stack([uu.ravel(), vv.ravel()])
    out = []

    def place(x, y, yaw):
        c, s = math.cos(yaw), math.sin(yaw)
        out.append(body @ np.array([[c, s], [-s, c]]) + (x, y))

    headings = []
    for (x0, y0), (x1, y1) in zip(route[:-1], route[1:]):
        yaw = math.atan2(y1 - y0, x1 - x0)
        headings.append(yaw)
        n = max(1, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / step_m)))
        for t in np.linspace(0, 1, n + 1):
            place(x0 + t * (x1 - x0), y0 + t * (y1 - y0), yaw)
    for k in range(1, len(route) - 1):
        a, b = headings[k - 1], headings[k]
        turn = (b - a + math.pi) % (2 * math.pi) - math.pi
        for t in np.linspace(0, 1, max(2, int(abs(turn) / math.radians(1)) + 1)):
            place(route[k][0], route[k][1], a + t * turn)
    return np.vstack(out)


def route_feasible_on_truth(route, world, length_m: float, width_m: float) -> bool:
    """True when every sampled point of the swept worker lies in a free ground-truth cell."""
    pts = worker_points_along(np.asarray(route, dtype=float), length_m, width_m)
    rows, cols = world.cell_of(pts[:, 0], pts[:, 1])
    inside = (rows >= 0) & (rows < world.shape[0]) & (cols >= 0) & (cols < world.shape[1])
    if not inside.all():
        return False
    return bool((~world.obstacles[rows, cols]).all())


@pytest.fixture
def route_feasible():
    """The independent ground-truth sweep check as a fixture (conftest modules are not importable)."""
    return route_feasible_on_truth
