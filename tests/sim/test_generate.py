"""Tests of scoutworker.sim.generate: writers, determinism, the committed scenarios and their geometry
(scipy.ndimage)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from scoutworker.sim import generate
from scoutworker.sim.maps import load_map_server, load_movingai
from scoutworker.sim.scenario import load_scenario

SCENARIO_DIR = Path(generate.__file__).resolve().parent / "scenarios"
FOUR = ndimage.generate_binary_structure(2, 1)  # 4-connectivity: used to claim "connected"
EIGHT = ndimage.generate_binary_structure(2, 2)  # 8-connectivity: used to claim "not connected"


# --- independent geometry helpers -----------------------------------------------------------------


def clearance_m(grid: np.ndarray, res: float) -> np.ndarray:
    """Distance [m] from each free cell centre to the nearest non-free cell centre (0 on obstacles)."""
    return ndimage.distance_transform_edt(grid == 0) * res


def cell(xy, res: float) -> tuple[int, int]:
    return int(math.floor(xy[1] / res)), int(math.floor(xy[0] / res))


def connected(mask: np.ndarray, points, res: float, structure=FOUR) -> bool:
    """Whether all ``points`` (metres) lie in one component of ``mask``."""
    labels, _ = ndimage.label(mask, structure=structure)
    ids = {int(labels[cell(p, res)]) for p in points}
    return 0 not in ids and len(ids) == 1


def distance_to_polyline(shape, res: float, points) -> np.ndarray:
    rows, cols = shape
    y, x = np.mgrid[0:rows, 0:cols]
    x, y = (x + 0.5) * res, (y + 0.5) * res
    out = np.full(shape, np.inf)
    for a, b in zip(points[:-1], points[1:]):
        ab = np.subtract(b, a)
        t = np.clip(((x - a[0]) * ab[0] + (y - a[1]) * ab[1]) / ab.dot(ab), 0, 1)
        out = np.minimum(out, np.hypot(x - a[0] - t * ab[0], y - a[1] - t * ab[1]))
    return out


def point_to_polyline(p, points) -> float:
    best = math.inf
    for a, b in zip(points[:-1], points[1:]):
        ab, ap = np.subtract(b, a), np.subtract(p, a)
        t = min(max(ap.dot(ab) / ab.dot(ab), 0.0), 1.0)
        best = min(best, float(np.hypot(*(ap - t * ab))))
    return best


def segment_blocked(grid: np.ndarray, res: float, a, b) -> bool:
    """Whether the straight segment a -> b (metres) passes over a non-free cell."""
    n = int(math.hypot(b[0] - a[0], b[1] - a[1]) / (res / 4)) + 2
    x, y = np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n)
    return bool((grid[np.floor(y / res).astype(int), np.floor(x / res).astype(int)] != 0).any())


def rectangle_mask(length_m: float, width_m: float, yaw: float, res: float) -> np.ndarray:
    """Cells whose centre lies in a length x width rectangle centred on the middle cell, turned by yaw."""
    n = math.ceil(math.hypot(length_m, width_m) / 2 / res)
    dy, dx = np.mgrid[-n:n + 1, -n:n + 1] * res
    along, across = dx * math.cos(yaw) + dy * math.sin(yaw), -dx * math.sin(yaw) + dy * math.cos(yaw)
    return (np.abs(along) <= length_m / 2) & (np.abs(across) <= width_m / 2)


def worker_components(grid, res, length_m, width_m, headings: int = 8):
    """Heading-aware worker reachability in (x, y, heading) C-space; returns ``point -> component ids``.

    Layer k is the free space of the rectangle at heading k pi / headings (a centred rectangle is the
    same at heading pi as at 0, so an extra last layer wraps onto the first). Moves: 4-neighbour
    steps within a layer, and turning in place between neighbouring headings where both are free.
    """
    obstacles = grid != 0
    layers = [~ndimage.binary_dilation(obstacles, rectangle_mask(length_m, width_m, k * math.pi / headings, res))
              for k in range(headings)]
    labels, count = ndimage.label(np.stack(layers + layers[:1]), ndimage.generate_binary_structure(3, 1))
    both = (labels[0] > 0) & (labels[-1] > 0)
    links = coo_matrix((np.ones(both.sum()), (labels[0][both], labels[-1][both])), shape=(count + 1, count + 1))
    _, merged = connected_components(links, directed=False)

    def components(xy) -> set[int]:
        ids = labels[(slice(None), *cell(xy, res))]
        return set(merged[ids[ids > 0]].tolist())

    return components


# --- fixtures -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fresh(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fresh")
    assert generate.main(["--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def scenarios():
    return {name: load_scenario(SCENARIO_DIR / f"{name}.yaml") for name in generate.SCENARIO_NAMES}


def files_of(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if p.suffix in (".yaml", ".pgm", ".map")}


# --- writers ---------------------------------------------------------------------------------------

GRID = np.array([[0, 100, -1, 0], [100, 0, 0, 0], [0, 0, 100, 100]], dtype=np.int8)  # row 0 = bottom


def test_map_server_writer_is_trinary_p5_top_row_first(tmp_path):
    yaml_path, pgm_path = generate.write_map_server(GRID, 0.5, tmp_path / "m.yaml", (1.0, -2.0))
    assert pgm_path == tmp_path / "m.pgm"
    assert pgm_path.read_bytes() == b"P5\n4 3\n255\n" + bytes([254, 254, 0, 0, 0, 254, 254, 254, 254, 0, 205, 254])
    assert yaml.safe_load(yaml_path.read_text()) == {
        "image": "m.pgm", "mode": "trinary", "resolution": 0.5, "origin": [1.0, -2.0, 0.0], "negate": 0,
        "occupied_thresh": 0.65, "free_thresh": 0.196}
    loaded = load_map_server(yaml_path)
    assert np.array_equal(loaded.data, GRID) and loaded.origin_xy_m == (1.0, -2.0)


def test_movingai_writer_last_row_is_bottom_unknown_blocked(tmp_path):
    path = generate.write_movingai(GRID, tmp_path / "m.map")
    assert path.read_text() == "type octile\nheight 3\nwidth 4\nmap\n..@@\n@...\n.@@.\n"
    assert np.array_equal(load_movingai(path, 0.5).data, np.where(GRID == 0, 0, 100))


def test_canvas_snaps_rectangles_to_cells_and_walls_the_border():
    canvas = generate.Canvas.blank(2.0, 1.0, 0.2, 0.2)
    canvas.fill((0.59, 0.41, 1.01, 0.61))
    expected = np.zeros((5, 10), dtype=np.int8)
    expected[[0, -1], :] = expected[:, [0, -1]] = 100
    expected[2, 3:5] = 100
    assert np.array_equal(canvas.data, expected)


def test_scatter_boxes_keeps_gap_and_reserved_cells_and_fails_loudly():
    canvas = generate.Canvas.blank(20.0, 20.0, 0.2, 0.2)
    before = canvas.data.copy()
    reserved = canvas.rect_mask((0.0, 0.0, 10.0, 20.0))
    rng = np.random.default_rng(0)
    boxes = generate.scatter_boxes(canvas, rng, reserved, 3, size_m=((1.0, 1.0), (1.0, 1.0)), gap_m=1.0)
    added = canvas.data != before
    labels, count = ndimage.label(added, EIGHT)
    assert len(boxes) == count == 3 and added.sum() == 3 * 25  # three separate 5 x 5 cell boxes
    assert not (added & reserved).any()
    for k in range(1, 4):  # each box keeps the gap (less two snapping cells) to every other obstacle
        others = (canvas.data != 0) & (labels != k)
        assert ndimage.distance_transform_edt(~others)[labels == k].min() * 0.2 >= 1.0 - 2 * 0.2
    with pytest.raises(generate.GenerationError, match="placed only"):
        generate.scatter_boxes(canvas, rng, reserved, 500, size_m=((3.0, 3.0), (3.0, 3.0)), gap_m=1.0)


# --- determinism and the committed files ----------------------------------------------------------


def test_generation_is_byte_identical(fresh, tmp_path):
    assert generate.main(["--out", str(tmp_path)]) == 0
    assert files_of(tmp_path) == files_of(fresh)


def test_committed_files_equal_a_fresh_generation(fresh):
    committed, new = files_of(SCENARIO_DIR), files_of(fresh)
    assert sorted(committed) == sorted(new)
    for name in new:
        assert committed[name] == new[name], f"{name} differs from `python -m scoutworker.sim.generate`: regenerate it"


def test_cli_writes_only_the_named_scenarios(tmp_path):
    assert generate.main(["--out", str(tmp_path), "infeasible"]) == 0
    assert sorted(files_of(tmp_path)) == ["infeasible.yaml", "infeasible_map.pgm", "infeasible_map.yaml"]
    with pytest.raises(SystemExit) as exc:
        generate.main(["--out", str(tmp_path), "nowhere"])
    assert exc.value.code == 2
    with pytest.raises(generate.GenerationError, match="unknown scenario 'nowhere'"):
        generate.build("nowhere")


@pytest.mark.parametrize("name", generate.SCENARIO_NAMES)
def test_scenario_file_layout(name):
    text = (SCENARIO_DIR / f"{name}.yaml").read_text()
    assert text.startswith("# Generated by `python -m scoutworker.sim.generate`")
    doc = yaml.safe_load(text)
    assert list(doc) == ["name", "world", "map_resolution", "scout", "worker", "goals", "planner"]
    assert doc["name"] == name
    paper = {"eta": 5.0, "beta": 1.0, "gamma": 0.7, "coverage_threshold": 0.98, "max_reconnect_attempts": 8}
    # the paper's parameters everywhere; the car-scale scenario also spaces its viewpoints for the car
    urban = dict(paper, candidate_spacing_m=4.0, max_iterations=600)
    assert doc["planner"] == (urban if name == "urban_large" else paper)
    if name == "urban_large":
        assert doc["world"] == {"map": "urban_large.map", "resolution": 0.3}
    else:
        assert doc["world"] == {"map": f"{name}_map.yaml"}
        header = "# Generated by `python -m scoutworker.sim.generate`"
        assert (SCENARIO_DIR / f"{name}_map.yaml").read_text().startswith(header)


@pytest.mark.parametrize("name", generate.SCENARIO_NAMES)
def test_committed_map_equals_the_generated_grid(name, scenarios):
    built = generate.build(name)
    world = scenarios[name].world
    assert np.array_equal(world.data, built.canvas.data)
    assert world.resolution_m == built.canvas.resolution_m == scenarios[name].map_resolution_m


@pytest.mark.parametrize("name", generate.SCENARIO_NAMES)
def test_outer_wall_and_pose_clearance(name, scenarios):
    scn = scenarios[name]
    grid, res = scn.world.data, scn.world.resolution_m
    assert (grid[[0, -1], :] == 100).all() and (grid[:, [0, -1]] == 100).all()
    clear = clearance_m(grid, res)

    def circumscribed(fp):
        return fp.radius_m if fp.kind == "disk" else math.hypot(fp.length_m, fp.width_m) / 2

    for pose in scn.scout_starts:
        assert clear[cell(pose, res)] > circumscribed(scn.scout_footprint)
    for xy in [scn.worker_start, *scn.goals]:
        assert clear[cell(xy, res)] > circumscribed(scn.worker_footprint)


def test_paper_footprints_and_sensors(scenarios):
    for name in ("single_passage", "double_passage", "infeasible", "multi_start"):
        scn = scenarios[name]
        assert (scn.scout_footprint.radius_m, scn.worker_footprint.length_m, scn.worker_footprint.width_m) == (
            0.3, 3.0, 2.0)
        assert (scn.sensor.range_m, scn.sensor.fov_rad, scn.sensor.beams) == (5.0, 2 * math.pi, 360)
    urban = scenarios["urban_large"]
    assert urban.world.shape == (1217, 1217) and len(urban.goals) == 7
    assert (urban.scout_footprint.length_m, urban.scout_footprint.width_m, urban.sensor.beams) == (4.85, 2.2, 90)
    assert scenarios["indoor"].world.shape == (500, 500) and scenarios["indoor"].sensor.beams == 180


# --- geometry ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["single_passage", "double_passage"])
def test_passages_block_the_straight_route_and_a_detour_exists(name, scenarios):
    scn = scenarios[name]
    grid, res = scn.world.data, scn.world.resolution_m
    clear = clearance_m(grid, res)
    route = [scn.worker_start[:2], *scn.goals]
    band = distance_to_polyline(grid.shape, res, route) <= 5.0
    worker_half_width = scn.worker_footprint.width_m / 2
    worker_circumscribed = math.hypot(scn.worker_footprint.length_m, scn.worker_footprint.width_m) / 2
    assert not connected((clear > worker_half_width) & band, route, res, EIGHT)
    assert connected(clear > worker_circumscribed + 2 * res, route, res)
    assert connected((clear > scn.scout_footprint.radius_m + res) & band, route, res)
    assert connected(clear > scn.scout_footprint.radius_m + res, [scn.scout_starts[0], *route], res)


def test_double_passage_wide_gaps_are_on_opposite_sides(scenarios):
    gaps = generate.build("double_passage").features["wide_gaps"]
    assert [round((g[1] + g[3]) / 2, 3) for g in gaps] == [26.1, 3.9]
    grid = scenarios["double_passage"].world.data
    for x0, y0, x1, y1 in gaps:  # every wide gap is open ground through the wall
        assert (grid[round(y0 / 0.2):round(y1 / 0.2), round(x0 / 0.2):round(x1 / 0.2)] == 0).all()


def test_infeasible_has_no_worker_route_but_the_scout_passes(scenarios):
    scn = scenarios["infeasible"]
    grid, res = scn.world.data, scn.world.resolution_m
    clear = clearance_m(grid, res)
    route = [scn.worker_start[:2], *scn.goals]
    assert not connected(clear > scn.worker_footprint.width_m / 2, route, res, EIGHT)
    assert connected(clear > scn.scout_footprint.radius_m + res, [scn.scout_starts[0], *route], res)


def test_multi_start_corridor_is_free_and_starts_recede(scenarios):
    scn = scenarios["multi_start"]
    grid, res = scn.world.data, scn.world.resolution_m
    route = [scn.worker_start[:2], *scn.goals]
    assert len(scn.goals) == 3 and len(scn.scout_starts) == 5
    corridor = distance_to_polyline(grid.shape, res, route) <= scn.worker_footprint.width_m / 2 + 1.4
    assert (grid[corridor] == 0).all()
    assert (grid == 100).sum() > 0.05 * grid.size  # the clutter is real
    distances = [point_to_polyline(p[:2], route) for p in scn.scout_starts]
    assert distances == sorted(distances)
    assert np.allclose(distances, [3, 10, 18, 26, 34], atol=1.0), distances
    clear = clearance_m(grid, res)
    assert connected(clear > scn.scout_footprint.radius_m + res, [*scn.scout_starts, *route], res)


def test_indoor_worker_enters_goal_rooms_only_through_double_doors(scenarios):
    scn = scenarios["indoor"]
    grid, res = scn.world.data, scn.world.resolution_m
    length, width = scn.worker_footprint.length_m, scn.worker_footprint.width_m
    reach = worker_components(grid, res, length, width)
    start = reach(scn.worker_start)
    assert start and all(start & reach(goal) for goal in scn.goals)
    built = generate.build("indoor")
    assert all(round(d[2] - d[0], 3) == 0.8 or round(d[3] - d[1], 3) == 0.8 for d in built.features["doors"])
    goal_doors = [d for d in built.features["double_doors"] for g in scn.goals
                  if abs((d[0] + d[2]) / 2 - g[0]) < 0.2 and abs((d[1] + d[3]) / 2 - g[1]) < 6.5]
    assert len(goal_doors) == len(scn.goals) == 4 and all(round(d[2] - d[0], 3) == 1.6 for d in goal_doors)
    closed = grid.copy()
    for x0, y0, x1, y1 in goal_doors:
        closed[round(y0 / res):round(y1 / res), round(x0 / res):round(x1 / res)] = 100
    reach = worker_components(closed, res, length, width)
    start = reach(scn.worker_start)
    assert start and not any(start & reach(goal) for goal in scn.goals)
    scout_ok = clearance_m(closed, res) > scn.scout_footprint.radius_m + res
    assert connected(scout_ok, [scn.scout_starts[0], *scn.goals], res)


def test_indoor_goals_are_not_straight_line_visible(scenarios):
    scn = scenarios["indoor"]
    route = [scn.worker_start[:2], *scn.goals]
    assert all(segment_blocked(scn.world.data, 0.1, a, b) for a, b in zip(route[:-1], route[1:]))


def test_urban_goals_connected_for_worker_and_route_crosses_buildings(scenarios):
    scn = scenarios["urban_large"]
    grid, res = scn.world.data, scn.world.resolution_m
    route = [scn.worker_start[:2], *scn.goals]
    circumscribed = math.hypot(scn.worker_footprint.length_m, scn.worker_footprint.width_m) / 2
    assert connected(clearance_m(grid, res) > circumscribed + res, [scn.scout_starts[0], *route], res)
    blocked = [segment_blocked(grid, res, a, b) for a, b in zip(route[:-1], route[1:])]
    assert sum(blocked) >= 4, blocked
    works = generate.build("urban_large").features["road_works"]
    assert len(works) == 4 and all((grid[cell(((r[0] + r[2]) / 2, (r[1] + r[3]) / 2), res)] == 100) for r in works)
