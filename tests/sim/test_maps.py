"""Tests of scoutworker.sim.maps: map_server and MovingAI loaders, the world block, WorldMap geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from scoutworker.sim.errors import MapLoadError
from scoutworker.sim.maps import FREE, OCCUPIED, UNKNOWN, WorldMap, load_map_server, load_movingai, load_world

U, F, O = UNKNOWN, FREE, OCCUPIED


def _pgm_pixels(path) -> np.ndarray:
    """Decode a binary 8-bit PGM (P5) by hand, independently of Pillow: (rows, cols) uint8, top row first."""
    raw = path.read_bytes()
    tokens, pos = [], 0
    while len(tokens) < 4:
        if raw[pos : pos + 1] == b"#":
            pos = raw.index(b"\n", pos) + 1
        elif raw[pos : pos + 1].isspace():
            pos += 1
        else:
            end = pos
            while not raw[end : end + 1].isspace():
                end += 1
            tokens.append(raw[pos:end])
            pos = end
    assert tokens[0] == b"P5" and tokens[3] == b"255"
    width, height = int(tokens[1]), int(tokens[2])
    return np.frombuffer(raw[pos + 1 :], dtype=np.uint8).reshape(height, width)


# --- the real maps ----------------------------------------------------------------------------------


def test_nav2_sandbox_geometry_and_counts(shared_maps):
    world = load_map_server(shared_maps / "nav2_tb3_sandbox.yaml")
    pixels = _pgm_pixels(shared_maps / "nav2_tb3_sandbox.pgm")
    assert world.shape == (384, 384) and world.data.dtype == np.int8
    assert world.resolution_m == 0.05
    assert world.origin_xy_m == (-10.0, -10.0) and world.origin_yaw_rad == 0.0
    assert world.size_m == pytest.approx((19.2, 19.2))
    assert world.source == str((shared_maps / "nav2_tb3_sandbox.yaml").resolve())
    # map_saver writes only 254 (free), 0 (occupied) and 205 (unknown).
    assert sorted(np.unique(pixels).tolist()) == [0, 205, 254]
    assert int((pixels == 254).sum()) == 7903 == int((world.data == FREE).sum())
    assert int((pixels == 0).sum()) == 870 == int((world.data == OCCUPIED).sum())
    assert int((pixels == 205).sum()) == 138683 == int((world.data == UNKNOWN).sum())
    assert np.array_equal(world.obstacles, world.data != FREE)


def test_nav2_sandbox_orientation(shared_maps):
    world = load_map_server(shared_maps / "nav2_tb3_sandbox.yaml")
    with Image.open(shared_maps / "nav2_tb3_sandbox.pgm") as image:
        top_wall = image.getpixel((178, 132))  # the first wall pixel from the image top
        mirrored = image.getpixel((178, 383 - 132))
        free = image.getpixel((180, 133))
        low_wall = image.getpixel((221, 236))  # the last wall pixel towards the image bottom
    assert (top_wall, mirrored, free, low_wall) == (0, 205, 254, 0)
    assert world.data[251, 178] == OCCUPIED  # near the image top -> a high row
    assert world.data[132, 178] == UNKNOWN
    assert world.data[250, 180] == FREE
    assert world.data[147, 221] == OCCUPIED
    assert np.array_equal(world.data == FREE, np.flipud(_pgm_pixels(shared_maps / "nav2_tb3_sandbox.pgm") == 254))


def test_nav2_sandbox_cell_of_known_coordinates(shared_maps):
    world = load_map_server(shared_maps / "nav2_tb3_sandbox.yaml")
    assert world.cell_of(-9.99, -9.99) == (0, 0)
    assert world.cell_of(-0.975, 2.525) == (250, 180)  # centre of the free pixel (180, 133)
    assert world.cell_center_m(250, 180) == pytest.approx((-0.975, 2.525))
    assert world.cell_of(9.19, 9.19) == (383, 383)
    rows, cols = world.cell_of(np.array([-9.99, -0.975, 9.19]), np.array([-9.99, 2.525, 9.19]))
    assert rows.tolist() == [0, 250, 383] and cols.tolist() == [0, 180, 383]
    assert world.contains(9.19, 9.19) and not world.contains(9.21, 0.0) and not world.contains(0.0, -10.01)


def test_movingai_room(shared_maps):
    path = shared_maps / "movingai_room-64-64-8.map"
    world = load_movingai(path, 0.25)
    lines = path.read_text().splitlines()
    body = lines[4:]
    assert lines[:4] == ["type octile", "height 64", "width 64", "map"] and len(body) == 64
    assert world.shape == (64, 64) and world.resolution_m == 0.25 and world.origin_xy_m == (0.0, 0.0)
    assert int((world.data == FREE).sum()) == sum(row.count(".") for row in body) == 3232
    assert int((world.data == OCCUPIED).sum()) == sum(row.count("@") for row in body) == 864
    # The file's first row is the top of the world: grid row 63.
    as_text = np.array(list(".@"))
    assert "".join(as_text[(world.data[63] == OCCUPIED).astype(int)]) == body[0]
    assert "".join(as_text[(world.data[0] == OCCUPIED).astype(int)]) == body[63]
    assert body[0][3] == "." and world.cell_of(3 * 0.25 + 0.1, 63 * 0.25 + 0.1) == (63, 3)
    assert world.data[63, 3] == FREE and world.data[63, 2] == OCCUPIED


# --- tiny map_server maps, every mode ----------------------------------------------------------------


def test_trinary_thresholds_and_flip(write_map):
    # occ = 1 - v / 255: 0 -> 1.0, 89 -> 0.651, 90 -> 0.647, 191 -> 0.251, 192 -> 0.247, 255 -> 0.0.
    world = load_map_server(write_map([[0, 89, 90], [191, 192, 255]]))
    assert world.data.tolist() == [[U, F, F], [O, O, U]]
    assert world.resolution_m == 0.5 and world.shape == (2, 3)


def test_trinary_is_the_default_mode(write_map):
    default = load_map_server(write_map([[0, 128, 255]], name="a"))
    trinary = load_map_server(write_map([[0, 128, 255]], name="b", mode="trinary"))
    assert default.data.tolist() == trinary.data.tolist() == [[O, U, F]]


def test_trinary_negate(write_map):
    # occ = v / 255: 63 -> 0.247, 64 -> 0.251, 165 -> 0.647, 166 -> 0.651.
    world = load_map_server(write_map([[63, 64, 165], [166, 0, 255]], negate=1))
    assert world.data.tolist() == [[O, F, O], [F, U, U]]
    assert load_map_server(write_map([[63, 64, 165], [166, 0, 255]], name="b", negate="true")).data.tolist() == (
        world.data.tolist()
    )


def test_trinary_thresholds_are_strict(write_map):
    # v = 51 gives shade 0.2 exactly: occ 0.8 is not > 0.8 and, negated, occ 0.2 is not < 0.2.
    plain = load_map_server(write_map([[50, 51]], occupied_thresh=0.8, free_thresh=0.1))
    negated = load_map_server(write_map([[50, 51]], name="n", negate=1, occupied_thresh=0.9, free_thresh=0.2))
    assert plain.data.tolist() == [[O, U]]
    assert negated.data.tolist() == [[F, U]]


def test_trinary_averages_colour_channels(write_map):
    # Means: (255, 255, 0) -> 170 (occ 0.333: unknown), (0, 255, 0) -> 85 (occ 0.667: occupied);
    # a luminance conversion would call the first free and the second unknown.
    pixels = [[[255, 255, 0], [0, 255, 0], [255, 255, 255]]]
    world = load_map_server(write_map(pixels, image_format="PNG"))
    assert world.data.tolist() == [[U, O, F]]


def test_trinary_averages_alpha_in(write_map):
    # RGBA means include opacity: (255, 255, 255, 0) -> 191.25 (occ 0.25: unknown at free 0.196).
    rgba = [[[255, 255, 255, 0], [255, 255, 255, 255], [0, 0, 0, 0]]]
    assert load_map_server(write_map(rgba, image_format="PNG", free_thresh=0.196)).data.tolist() == [[U, F, O]]
    # Grey + alpha counts grey three times: (3 * 255 + 128) / 4 = 223.25 -> occ 0.1245, free.
    la = [[[255, 128], [0, 255]]]
    assert load_map_server(write_map(la, name="la", image_format="PNG", free_thresh=0.196)).data.tolist() == [[F, O]]


def test_scale_mode(write_map):
    # occ 0.0 -> free, 1.0 -> occupied, 0.6078 -> rint(89.46) = 89, 0.2941 -> rint(11.03) = 11.
    world = load_map_server(write_map([[0, 100, 180, 255]], mode="scale", occupied_thresh=0.65, free_thresh=0.25))
    assert world.data.tolist() == [[O, 89, 11, F]]
    assert world.obstacles.tolist() == [[True, True, True, False]]


def test_scale_mode_alpha_marks_unknown_and_is_not_averaged(write_map):
    rgba = [[[100, 100, 100, 255], [100, 100, 100, 254], [255, 255, 255, 255], [0, 0, 0, 0]]]
    world = load_map_server(write_map(rgba, image_format="PNG", mode="scale"))
    assert world.data.tolist() == [[89, U, F, U]]


def test_scale_mode_negate(write_map):
    # Negated: occ = v / 255; 155 -> 0.6078 -> 89.
    assert load_map_server(write_map([[155, 255, 0]], mode="scale", negate=1)).data.tolist() == [[89, O, F]]


def test_raw_mode(write_map):
    pixels = [[101, 254, 255], [0, 37, 100]]
    world = load_map_server(write_map(pixels, mode="raw"))
    assert world.data.tolist() == [[F, 37, O], [U, U, U]]
    # negate does not apply to raw values.
    assert load_map_server(write_map(pixels, name="n", mode="raw", negate=1)).data.tolist() == world.data.tolist()
    # Colour channels are averaged and rounded: (10, 20, 31) -> 20.33 -> 20.
    rgb = load_map_server(write_map([[[10, 20, 31], [99, 100, 102]]], name="rgb", image_format="PNG", mode="raw"))
    assert rgb.data.tolist() == [[20, O]]


def test_sixteen_bit_grey_png(write_map, tmp_path):
    yaml_path = write_map([[0]], name="deep", image="deep16.png")
    Image.fromarray(np.array([[0, 65535, 32768, 60000]], dtype=np.uint16)).save(tmp_path / "deep16.png")
    # occ = 1 - v / 65535: 1.0, 0.0, 0.49999, 0.0845.
    assert load_map_server(yaml_path).data.tolist() == [[O, F, U, F]]


def test_origin_and_yaw_are_read(write_map):
    world = load_map_server(write_map([[255]], origin=[-1.5, 2.0, 0.25], resolution=0.1))
    assert world.origin_xy_m == (-1.5, 2.0) and world.origin_yaw_rad == 0.25 and world.resolution_m == 0.1


def test_image_path_is_relative_to_the_yaml(write_map, tmp_path, monkeypatch):
    yaml_path = write_map([[255, 0]], folder=tmp_path / "maps" / "deep")
    monkeypatch.chdir(tmp_path)
    assert load_map_server(yaml_path.relative_to(tmp_path)).data.tolist() == [[F, O]]
    image = str(tmp_path / "maps" / "deep" / "tiny.pgm")
    absolute = write_map([[0, 0]], name="abs", folder=tmp_path / "other", image=image)
    assert load_map_server(absolute).data.tolist() == [[F, O]]


@pytest.mark.parametrize("key", ["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"])
def test_missing_key_is_named(write_map, key):
    yaml_path = write_map([[255]], **{key: None})
    with pytest.raises(MapLoadError) as info:
        load_map_server(yaml_path)
    assert str(info.value) == f"{yaml_path}: missing key '{key}'"


@pytest.mark.parametrize(
    ("fields", "reason"),
    [
        ({"mode": "binary"}, "key 'mode' must be one of trinary, scale, raw, got 'binary'"),
        ({"origin": [0.0, 0.0]}, "key 'origin' must be 3 numbers [x, y, yaw], got [0.0, 0.0]"),
        ({"resolution": -0.5}, "key 'resolution' must be positive, got -0.5"),
        ({"free_thresh": "low"}, "key 'free_thresh' must be a number, got 'low'"),
        ({"negate": 0.5}, "key 'negate' must be an integer or a boolean, got 0.5"),
    ],
)
def test_bad_values_are_named(write_map, fields, reason):
    yaml_path = write_map([[255]], **fields)
    with pytest.raises(MapLoadError) as info:
        load_map_server(yaml_path)
    assert str(info.value) == f"{yaml_path}: {reason}"


def test_missing_or_broken_files(write_map, tmp_path):
    yaml_path = write_map([[255]], image="nowhere.pgm")
    with pytest.raises(MapLoadError) as info:
        load_map_server(yaml_path)
    assert str(info.value) == f"{yaml_path}: image file {tmp_path / 'nowhere.pgm'} does not exist"
    (tmp_path / "junk.pgm").write_bytes(b"not an image")
    with pytest.raises(MapLoadError, match=r"cannot read image .*junk\.pgm"):
        load_map_server(write_map([[255]], name="j", image="junk.pgm"))
    with pytest.raises(MapLoadError, match=r"cannot read map YAML"):
        load_map_server(tmp_path / "absent.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(MapLoadError, match=r"map YAML must be a mapping, got list$"):
        load_map_server(tmp_path / "list.yaml")


# --- MovingAI ---------------------------------------------------------------------------------------


def _write_movingai(tmp_path, body: str, header: str = "type octile\nheight 3\nwidth 2\nmap\n"):
    path = tmp_path / "tiny.map"
    path.write_bytes((header + body).encode("latin-1"))
    return path


def test_movingai_tiny_exact(tmp_path):
    world = load_movingai(_write_movingai(tmp_path, "@.\nG.\nTW\n"), 0.5)
    assert world.data.tolist() == [[O, O], [F, F], [O, F]]
    assert world.shape == (3, 2) and world.size_m == (1.0, 1.5)
    assert world.cell_of(0.25, 0.25) == (0, 0) and world.data[0, 0] == O  # the 'T' in the last file row
    assert world.cell_of(0.75, 1.25) == (2, 1) and world.data[2, 1] == F  # the '.' in the first file row
    assert world.data.dtype == np.int8


def test_movingai_crlf_and_trailing_blank_lines(tmp_path):
    path = _write_movingai(tmp_path, "@.\r\nG.\r\nTW\r\n\r\n\n", header="type octile\r\nheight 3\r\nwidth 2\r\nmap\r\n")
    assert load_movingai(path, 1).data.tolist() == [[O, O], [F, F], [O, F]]


@pytest.mark.parametrize(
    ("body", "header", "reason"),
    [
        ("@.\nGx\nTW\n", None, "line 6, column 2: unknown terrain character 'x' (free: . G; blocked: @ O T S W)"),
        ("@.\nG.\n", None, "header says height 3, found 2 map rows"),
        ("@.\nG..\nTW\n", None, "line 6: header says width 2, row has 3 characters"),
        ("@.\n", "type tile\nheight 1\nwidth 2\nmap\n", "map type must be 'octile', got 'tile'"),
        ("@.\n", "type octile\nheight 1\nmap\n", "header has no 'width' line"),
        ("@.\n", "type octile\nheight one\nwidth 2\nmap\n", "height must be a positive integer, got 'one'"),
        ("@.\n", "type octile\nheight 1\nwidth 2\nsize 3\n", "line 4: expected 'type octile', 'height H', "
         "'width W' or 'map', got 'size 3'"),
        ("@.\n", "type octile\nheight 2000000\nwidth 2000000\nmap\n",
         "header says 2000000 x 2000000 cells, more than 100,000,000 (scoutworker.sim.limits)"),
    ],
)  # fmt: skip
def test_movingai_errors(tmp_path, body, header, reason):
    path = _write_movingai(tmp_path, body, header or "type octile\nheight 3\nwidth 2\nmap\n")
    with pytest.raises(MapLoadError) as info:
        load_movingai(path, 0.5)
    assert str(info.value) == f"{path}: {reason}"


def test_movingai_bad_resolution_and_missing_file(tmp_path):
    path = _write_movingai(tmp_path, "@.\nG.\nTW\n")
    with pytest.raises(MapLoadError) as info:
        load_movingai(path, 0.0)
    assert str(info.value) == f"{path}: resolution must be a positive number of metres, got 0.0"
    with pytest.raises(MapLoadError) as info:
        load_movingai(tmp_path / "none.map", 1.0)
    assert str(info.value) == f"{tmp_path / 'none.map'}: map file does not exist"


# --- the scenario world block --------------------------------------------------------------------------


def test_load_world_dispatches_on_suffix(tmp_path, write_map):
    write_map([[255, 0]], name="ms")
    _write_movingai(tmp_path, "@.\nG.\nTW\n")
    assert load_world({"map": "ms.yaml"}, tmp_path).data.tolist() == [[F, O]]
    assert load_world({"map": "tiny.map", "resolution": 0.2}, tmp_path).resolution_m == 0.2


@pytest.mark.parametrize(
    ("spec", "reason"),
    [
        ({"map": "tiny.map"}, "{base}/tiny.map: a MovingAI map needs 'resolution' [m]"),
        ({"map": "ms.yaml", "resolution": 0.1},
         "{base}/ms.yaml: 'resolution' is only for MovingAI maps; map_server YAML sets its own"),
        ({"map": "pic.png"}, "{base}/pic.png: unknown map format '.png' (map_server: .yaml, .yml; MovingAI: .map)"),
        ({"map": "ms.yaml", "size": 3}, "world spec has unknown key 'size' (known: map, resolution)"),
        ({"resolution": 0.1}, "world spec needs 'map', a path to a map file, got None"),
    ],
)  # fmt: skip
def test_load_world_errors(tmp_path, spec, reason):
    with pytest.raises(MapLoadError) as info:
        load_world(spec, tmp_path)
    assert str(info.value) == reason.format(base=tmp_path)


# --- WorldMap --------------------------------------------------------------------------------------------


def test_world_map_geometry_and_contains():
    world = WorldMap(np.array([[0, 100, 0], [-1, 0, 0]], dtype=np.int8), 0.5, (1.0, -1.0))
    assert world.shape == (2, 3) and world.size_m == (1.5, 1.0)
    assert world.cell_of(1.0, -1.0) == (0, 0) and world.cell_of(2.49, -0.01) == (1, 2)
    assert world.cell_of(0.99, -1.01) == (-1, -1)
    xs = np.array([1.0, 2.49, 2.5, 0.99, 1.2, np.nan])
    inside = world.contains(xs, np.array([-1.0, -0.01, -0.5, -0.5, 0.0, 0.0]))
    assert inside.tolist() == [True, True, False, False, False, False]
    assert world.obstacles.tolist() == [[False, True, False], [True, False, False]]
    with pytest.raises(ValueError):
        world.cell_of(np.nan, 0.0)


def test_world_map_rotated_origin():
    # yaw = +90 degrees: the column axis points along world +y, the row axis along world -x.
    world = WorldMap(np.zeros((2, 3), dtype=np.int8), 1.0, (1.0, 2.0), math.pi / 2)
    assert world.cell_center_m(0, 1) == pytest.approx((0.5, 3.5))
    assert world.cell_of(0.5, 3.5) == (0, 1)
    assert world.cell_of(-0.5, 4.5) == (1, 2)
    assert world.contains(0.5, 3.5) and not world.contains(1.5, 3.5)


def test_world_map_is_read_only_and_compares_cells():
    source = np.zeros((2, 2), dtype=np.int8)
    world = WorldMap(source, 1.0, (0.0, 0.0))
    with pytest.raises(ValueError):
        world.data[0, 0] = 100
    source[0, 0] = 100  # the map holds its own copy
    assert world.data[0, 0] == FREE
    source[0, 0] = 0
    assert world == WorldMap(np.zeros((2, 2), dtype=np.int16), 1.0, (0, 0))
    assert world != WorldMap(np.array([[0, 0], [0, 100]]), 1.0, (0.0, 0.0))
    assert world != WorldMap(source, 1.0, (0.0, 0.0), source="x.yaml")


@pytest.mark.parametrize(
    ("args", "reason"),
    [
        ((np.zeros(3, dtype=np.int8), 1.0, (0.0, 0.0)), "map data must be a non-empty 2-D array, got shape (3,)"),
        ((np.full((1, 1), 0.5), 1.0, (0.0, 0.0)), "map data must be integer cell values, got dtype float64"),
        ((np.full((1, 1), 101), 1.0, (0.0, 0.0)), "map cell values must lie in [-1, 100], got [101, 101]"),
        ((np.zeros((1, 1), dtype=np.int8), 0.0, (0.0, 0.0)), "map resolution must be positive and finite, got 0.0 m"),
    ],
)
def test_world_map_rejects_bad_data(args, reason):
    with pytest.raises(MapLoadError) as info:
        WorldMap(*args)
    assert str(info.value) == reason


@pytest.mark.parametrize("text", [
    "name: x\ngoals: [[1.0, 2.0], [3, 4]]\n", "a: &x [1]\nb: *x\n", "{a: 1, a: 2}", "", "- - [1, {b: c}]\n",
    "a: " + "[" * 32 + "]" * 32, "a: [1, 2", "a: b: c", "[" * 100_000, "- " * 40 + "x",
    "a: !!python/object:os.system x", "key: 'unterminated", "\ufeffa: 1\n", "a:\n  - 1\n - 2\n",
    "[" * 32 + "1" + "]" * 32, "[" * 31 + "1" + "]" * 31, "a: " + "[" * 31 + "1" + "]" * 31,
    "[" * 31 + "{a: 1}" + "]" * 31, "[" * 31 + "*x" + "]" * 31, "[" * 31 + "[]" + "]" * 31,
    "a:\tb", "goals: [[1.0,\t2.0]]", "a: 1\t# c", "a: {b:\tc}", "a: 'x\ty'",
])
def test_bounded_yaml_reads_and_refuses_as_the_pure_loader_does(text):
    """libyaml's fast path gives the pure-Python loader's document, or its error word for word: the nesting limit (32)
    counted as it counts it (a scalar one deeper than its collection), tabs refused where it refuses them."""
    import yaml

    from scoutworker.sim.maps import BoundedLoader, load_bounded

    def read(load):
        try:
            return "ok", load(text)
        except yaml.YAMLError as exc:
            return "error", str(exc)

    assert read(load_bounded) == read(lambda t: yaml.load(t, Loader=BoundedLoader))
