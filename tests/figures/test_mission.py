"""Tests of the mission picture: size, content and the degraded records it must still draw."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from scoutworker.figures.mission import (
    DPI,
    ROUTE_COLOUR,
    UNRESOLVED_COLOUR,
    FigureRecordError,
    _dart,
    _title_text,
    draw_mission,
    figure_size_in,
)

pytestmark = pytest.mark.slow                  # matplotlib pictures drawn and checked

RES_M = 0.5


def _hex_rgb(colour: str) -> tuple[int, int, int]:
    return tuple(int(colour[i:i + 2], 16) for i in (1, 3, 5))


def _record() -> dict:
    """A 40 x 30 m world with a wall at x = 20 m open above y = 20 m, a 6-node scout graph whose
    worker graph has two components, and a certified route through the gap."""
    h, w = 60, 80                                   # 30 m x 40 m at 0.5 m
    obstacles = np.zeros((h, w), dtype=bool)
    obstacles[:40, 39:41] = True                    # wall x in [19.5, 20.5), y in [0, 20) m
    obstacles[[0, -1], :] = True
    obstacles[:, [0, -1]] = True
    cells = np.full((h, w), -1, dtype=np.int8)
    cells[2:58, 2:70] = 0                           # observed free, x < 35 m
    cells[obstacles & (cells == 0)] = 100
    cells[:40, 39:41] = 100
    poses = np.array([[5, 8, 0], [12, 20, 0.5], [18, 25, 0], [25, 25, 0], [32, 20, -1], [32, 8, -1.5]], float)
    return {
        "scenario": "wall_gap", "method": "scoutworker", "status": "validated", "scout_distance_m": 61.25,
        "truth": {"obstacles": obstacles, "resolution_m": RES_M, "origin_xy_m": (0.0, 0.0)},
        "map": {"cells": cells, "resolution_m": RES_M, "origin_xy_m": (0.0, 0.0)},
        "scout_path": np.array([[3, 3], [5, 8], [12, 20], [18, 25], [25, 25], [32, 20], [32, 8]], float),
        "scout_start": (3.0, 3.0, 0.8), "worker_start": (4.0, 5.0, 0.0),
        "goals": np.array([[30.0, 26.0], [30.0, 4.0]]),
        "scout_graph": {"poses": poses, "edges": np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]]),
                        "visited": np.array([True, True, False, True, False, True])},
        "worker_components": {"node_ids": np.array([-1, 0, 1, 2, -2, -3, 3, 4, 5]),
                              "labels": np.array([0, 0, 0, 0, 4, 4, 4, 4, 4]),
                              "edges": np.array([[-1, 0], [0, 1], [1, 2], [3, 4], [4, 5], [-2, 3], [-3, 5]])},
        "preferred_route": np.array([[4.0, 5.0], [30.0, 26.0], [30.0, 4.0]]),
        "route": np.array([[4, 5], [10, 23], [24, 24], [30, 26], [30, 4]], float),
        "unresolved": np.zeros((0, 2), dtype=np.int64),
    }


def _pixels(path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def _count(px: np.ndarray, colour: str) -> int:
    return int((px == np.array(_hex_rgb(colour), dtype=np.uint8)).all(axis=2).sum())


def test_figure_size_follows_the_map_aspect():
    assert figure_size_in(40.0, 30.0) == pytest.approx((8.0, 7.0))     # 7.0 * 0.75 + 1.8 = 7.05 -> 7.0
    assert figure_size_in(20.0, 20.0) == pytest.approx((8.0, 8.8))
    assert figure_size_in(365.0, 40.0) == pytest.approx((8.0, 4.2))    # plot height clipped to 2.4 in
    with pytest.raises(FigureRecordError):
        figure_size_in(0.0, 10.0)


def test_validated_mission_renders_route_at_the_expected_size(tmp_path):
    out = draw_mission(_record(), tmp_path / "mission.png")
    assert out == tmp_path / "mission.png" and out.is_file()
    px = _pixels(out)
    assert px.shape == (round(7.0 * DPI), round(8.0 * DPI), 3)
    assert px.std() > 20.0
    assert len(np.unique(px.reshape(-1, 3), axis=0)) > 50
    assert _count(px, ROUTE_COLOUR) > 500                   # thick route, exact colour inside the stroke
    assert _count(px, UNRESOLVED_COLOUR) == 0
    assert _count(px, "#ff7f0e") > 20 and _count(px, "#2ca02c") > 20   # tab10 orange, green vertices


def test_unresolved_mission_draws_red_pairs_and_no_route(tmp_path):
    rec = _record()
    rec.update(status="unresolved", route=None, unresolved=np.array([[1, 2]]))
    px = _pixels(draw_mission(rec, tmp_path / "unresolved.png", title="wall gap, run 3"))
    assert _count(px, ROUTE_COLOUR) == 0
    assert _count(px, UNRESOLVED_COLOUR) > 100


def test_title_states_status_distance_and_route_length():
    rec = _record()
    assert _title_text(rec, None) == "wall_gap · scoutworker\nvalidated, scout distance 61.2 m, route 61.3 m"
    rec.update(status="unresolved", route=None, unresolved=np.array([[0, 1], [1, 2]]))
    assert _title_text(rec, "run 3") == "run 3\nUNRESOLVED goal pairs S–1, 1–2, scout distance 61.2 m"


def test_scout_start_marker_points_along_the_yaw():
    tip = _dart(np.pi / 2).vertices[0]
    assert tip == pytest.approx([0.0, 1.0], abs=1e-12)
    assert _dart(np.pi).vertices[0] == pytest.approx([-1.0, 0.0], abs=1e-12)


def test_record_without_graphs_or_truth_still_renders(tmp_path):
    rec = _record()
    for key in ("scout_graph", "worker_components", "truth", "scout_start"):
        del rec[key]
    px = _pixels(draw_mission(rec, str(tmp_path / "bare.png")))
    assert px.shape == (1050, 1200, 3)
    assert _count(px, ROUTE_COLOUR) > 500


def test_large_sparse_map_renders(tmp_path):
    obstacles = np.zeros((200, 365), dtype=bool)              # 365 m x 200 m at 1 m
    obstacles[50:150, 180:185] = True
    rec = {"truth": {"obstacles": obstacles, "resolution_m": 1.0, "origin_xy_m": (-10.0, 0.0)},
           "worker_start": (0.0, 20.0, 0.0), "goals": np.array([[300.0, 180.0]]),
           "route": np.array([[0.0, 20.0], [180.0, 170.0], [300.0, 180.0]])}
    px = _pixels(draw_mission(rec, tmp_path / "large.png"))
    assert px.shape == (round(figure_size_in(365.0, 200.0)[1] * DPI), 1200, 3)
    assert _count(px, ROUTE_COLOUR) > 300


def test_record_without_truth_or_map_is_refused(tmp_path):
    with pytest.raises(FigureRecordError, match="truth"):
        draw_mission({"route": np.zeros((2, 2))}, tmp_path / "none.png")
    bad = _record()
    bad["scout_graph"]["edges"] = np.array([[0, 6]])
    with pytest.raises(FigureRecordError, match="scout_graph.edges"):
        draw_mission(bad, tmp_path / "bad.png")
    assert not (tmp_path / "none.png").exists()
