"""Ground-truth world maps: ROS map_server YAML + image and MovingAI ``.map`` loaders."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from scoutworker.recon.cells import FREE as _FREE
from scoutworker.recon.cells import OCCUPIED as _OCCUPIED
from scoutworker.recon.cells import UNKNOWN as _UNKNOWN

from . import limits
from .errors import MapLoadError

log = logging.getLogger(__name__)

# Ternary cell values, as in ``nav_msgs/OccupancyGrid`` (scale mode adds 1..99): the core's, as plain ints
UNKNOWN, FREE, OCCUPIED = int(_UNKNOWN), int(_FREE), int(_OCCUPIED)

MAP_MODES = ("trinary", "scale", "raw")
MOVINGAI_FREE = b".G"
MOVINGAI_BLOCKED = b"@OTSW"

# nav2_map_server reads images with (Graphics)Magick built with 16-bit quanta: an 8-bit sample v is
# the quantum 257 * v and shades are quantum / 65535. Doing the same keeps threshold ties identical.
_QUANTUM_MAX = 65535.0
_QUANTUM_PER_8BIT = 257.0
_SIXTEEN_BIT_MODES = ("I;16", "I;16B", "I;16L", "I;16N", "I")
_MAP_YAML_KEYS = ("image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate")


@dataclass(frozen=True, eq=False)
class WorldMap:
    """A ground-truth occupancy grid in the map frame (ROS REP-103, metres, radians).

    ``data[row, col]`` is int8 ``UNKNOWN``/``FREE``/``OCCUPIED`` (or 1..99 from scale mode); row 0 is
    the bottom row, so y grows with the row index, as in ``nav_msgs/OccupancyGrid``. Cell ``(r, c)``
    covers ``x in [c, c + 1) * resolution_m`` and ``y in [r, r + 1) * resolution_m`` measured from
    ``origin_xy_m``, the world position [m] of the lower-left corner of cell (0, 0); the grid is
    rotated by ``origin_yaw_rad`` about that corner. ``source`` is the absolute path of the file
    the map came from ("" for a map built in memory). ``data`` is a read-only copy.
    """

    data: np.ndarray
    resolution_m: float
    origin_xy_m: tuple[float, float]
    origin_yaw_rad: float = 0.0
    source: str = ""

    def __post_init__(self):
        data = np.asarray(self.data)
        if data.ndim != 2 or data.size == 0:
            raise MapLoadError(f"map data must be a non-empty 2-D array, got shape {data.shape}")
        if not np.issubdtype(data.dtype, np.integer):
            raise MapLoadError(f"map data must be integer cell values, got dtype {data.dtype}")
        if data.min() < UNKNOWN or data.max() > OCCUPIED:
            raise MapLoadError(
                f"map cell values must lie in [{UNKNOWN}, {OCCUPIED}], "
                f"got [{int(data.min())}, {int(data.max())}]"
            )
        cells = np.array(data, dtype=np.int8, order="C")  # a private copy, so the map stays frozen
        cells.flags.writeable = False
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise MapLoadError(f"map resolution must be positive and finite, got {self.resolution_m!r} m")
        origin = tuple(float(v) for v in self.origin_xy_m)
        if len(origin) != 2 or not all(math.isfinite(v) for v in origin):
            raise MapLoadError(f"map origin must be 2 finite numbers, got {self.origin_xy_m!r}")
        if not math.isfinite(self.origin_yaw_rad):
            raise MapLoadError(f"map origin yaw must be finite, got {self.origin_yaw_rad!r} rad")
        object.__setattr__(self, "data", cells)
        object.__setattr__(self, "resolution_m", float(self.resolution_m))
        object.__setattr__(self, "origin_xy_m", origin)
        object.__setattr__(self, "origin_yaw_rad", float(self.origin_yaw_rad))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, WorldMap):
            return NotImplemented
        return (
            self.resolution_m == other.resolution_m
            and self.origin_xy_m == other.origin_xy_m
            and self.origin_yaw_rad == other.origin_yaw_rad
            and self.source == other.source
            and np.array_equal(self.data, other.data)
        )

    __hash__ = None  # mutable-looking payload: equality compares cell values

    def __repr__(self) -> str:
        return (
            f"WorldMap(shape={self.shape}, resolution_m={self.resolution_m}, "
            f"origin_xy_m={self.origin_xy_m}, origin_yaw_rad={self.origin_yaw_rad}, source={self.source!r})"
        )

    @cached_property
    def obstacles(self) -> np.ndarray:
        """Ground-truth obstacle mask, bool ``[rows, cols]``: every cell that is not ``FREE``."""
        mask = self.data != FREE
        mask.flags.writeable = False
        return mask

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the grid."""
        return self.data.shape

    @property
    def size_m(self) -> tuple[float, float]:
        """``(width_m, height_m)`` of the grid [m]."""
        rows, cols = self.data.shape
        return cols * self.resolution_m, rows * self.resolution_m

    def _local_xy(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates [m] relative to the grid's lower-left corner, in the grid's axes."""
        dx = np.asarray(x_m, dtype=np.float64) - self.origin_xy_m[0]
        dy = np.asarray(y_m, dtype=np.float64) - self.origin_xy_m[1]
        if self.origin_yaw_rad != 0.0:
            c, s = math.cos(self.origin_yaw_rad), math.sin(self.origin_yaw_rad)
            dx, dy = c * dx + s * dy, -s * dx + c * dy
        return dx, dy

    def cell_of(self, x_m, y_m):
        """The ``(row, col)`` cell holding world point(s) ``(x_m, y_m)`` [m], by floor, like Nav2's worldToMap.

        Scalars give a pair of ``int``; arrays give a pair of ``intp`` arrays of the broadcast shape.
        Points outside the grid give indices outside ``[0, rows) x [0, cols)``: check ``contains``.
        """
        lx, ly = self._local_xy(x_m, y_m)
        if not (np.isfinite(lx).all() and np.isfinite(ly).all()):
            raise ValueError("cell_of needs finite coordinates")
        row = np.floor(ly / self.resolution_m).astype(np.intp)
        col = np.floor(lx / self.resolution_m).astype(np.intp)
        if row.ndim == 0:
            return int(row), int(col)
        return row, col

    def contains(self, x_m, y_m):
        """Whether world point(s) ``(x_m, y_m)`` [m] lie on the grid; ``bool`` or a bool array."""
        lx, ly = self._local_xy(x_m, y_m)
        rows, cols = self.data.shape
        with np.errstate(invalid="ignore"):
            row = np.floor(ly / self.resolution_m)
            col = np.floor(lx / self.resolution_m)
            inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        return bool(inside) if inside.ndim == 0 else inside

    def cell_center_m(self, row, col):
        """World coordinates ``(x_m, y_m)`` [m] of the centre of cell(s) ``(row, col)``."""
        lx = (np.asarray(col, dtype=np.float64) + 0.5) * self.resolution_m
        ly = (np.asarray(row, dtype=np.float64) + 0.5) * self.resolution_m
        c, s = math.cos(self.origin_yaw_rad), math.sin(self.origin_yaw_rad)
        x = self.origin_xy_m[0] + c * lx - s * ly
        y = self.origin_xy_m[1] + s * lx + c * ly
        if x.ndim == 0:
            return float(x), float(y)
        return x, y


# --- ROS map_server -------------------------------------------------------------------------------


def _number(doc: dict, key: str, where: Path) -> float:
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MapLoadError(f"{where}: key '{key}' must be a number, got {value!r}")
    return float(value)


class BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader refusing collections nested deeper than ``limits.MAX_SCENARIO_NESTING`` (a file of
    100 000 ``[`` would otherwise end in RecursionError)."""

    def compose_node(self, parent, index):
        self._depth = getattr(self, "_depth", 0) + 1
        try:
            if self._depth > limits.MAX_SCENARIO_NESTING:
                mark = self.peek_event().start_mark
                raise yaml.YAMLError(f"line {mark.line + 1}, column {mark.column + 1}: collections nested "
                                     f"deeper than {limits.MAX_SCENARIO_NESTING} (scoutworker.sim.limits)")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


_C_LOADER = getattr(yaml, "CSafeLoader", None)   # libyaml's, shipped in PyYAML's wheels; absent in a bare build
_OPEN = (yaml.SequenceStartEvent, yaml.MappingStartEvent)
_CLOSE = (yaml.SequenceEndEvent, yaml.MappingEndEvent)
_LEAF = (yaml.ScalarEvent, yaml.AliasEvent)


def load_bounded(text: str) -> Any:
    """``text`` parsed as YAML with :class:`BoundedLoader`'s limit on nesting, with libyaml where PyYAML has it.

    libyaml reads a large document (a scenario of many goals) some twenty times faster than the pure-Python loader.
    Its composer is in C, so the nesting is counted first on its event stream (flat: no recursion), and the
    document is composed only once that is within the limit, counted as the pure loader counts it (every node, a
    scalar one deeper than its collection). A document too deep or not valid is read again by the pure loader, for
    its error (a bad file is read twice; the nesting limit stops the second read as early as the first), and so is
    one holding a tab, which libyaml accepts as a separator where the pure loader refuses it: each document loads,
    or is refused, as it was by the pure loader alone."""
    if _C_LOADER is None or "\t" in text:            # libyaml takes tabs as separators where PyYAML refuses them
        return yaml.load(text, Loader=BoundedLoader)
    depth = 0                                      # collections open: the depth BoundedLoader gives a node in them
    try:
        for event in yaml.parse(text, Loader=_C_LOADER):
            if isinstance(event, _OPEN):
                depth += 1
                if depth > limits.MAX_SCENARIO_NESTING:
                    break
            elif isinstance(event, _CLOSE):
                depth -= 1
            elif isinstance(event, _LEAF) and depth >= limits.MAX_SCENARIO_NESTING:
                break                              # a scalar or alias is a node one deeper than its collection
        else:
            return yaml.load(text, Loader=_C_LOADER)
    except yaml.YAMLError:
        pass
    # Too deep, or not valid: the pure loader says where and what, in its own words (libyaml's are terser: "did
    # not find expected ','" where it says "expected ',' or ']', but got '<stream end>'"), and stops at the limit.
    return yaml.load(text, Loader=BoundedLoader)


def _read_map_yaml(yaml_path: Path) -> dict[str, Any]:
    """The parsed and type-checked keys of a map_server YAML, mirroring nav2 ``loadMapYaml``."""
    try:
        size = yaml_path.stat().st_size
        if size > limits.MAX_SCENARIO_BYTES:
            raise MapLoadError(f"{yaml_path}: map YAML is {size:,} bytes, more than {limits.MAX_SCENARIO_BYTES:,} "
                               "(scoutworker.sim.limits)")
        doc = load_bounded(yaml_path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise MapLoadError(f"{yaml_path}: cannot read map YAML: {exc.strerror or exc}") from exc
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        detail = " ".join(str(exc).split())
        raise MapLoadError(f"{yaml_path}: not a valid YAML file: {detail}") from exc
    if not isinstance(doc, dict):
        raise MapLoadError(f"{yaml_path}: map YAML must be a mapping, got {type(doc).__name__}")
    for key in _MAP_YAML_KEYS:
        if key not in doc:
            raise MapLoadError(f"{yaml_path}: missing key '{key}'")
    image = doc["image"]
    if not isinstance(image, str) or not image:
        raise MapLoadError(f"{yaml_path}: key 'image' must be a non-empty path, got {image!r}")
    resolution = _number(doc, "resolution", yaml_path)
    if not (math.isfinite(resolution) and resolution > 0):
        raise MapLoadError(f"{yaml_path}: key 'resolution' must be positive, got {resolution!r}")
    origin = doc["origin"]
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in origin)
    ):
        raise MapLoadError(f"{yaml_path}: key 'origin' must be 3 numbers [x, y, yaw], got {origin!r}")
    negate = doc["negate"]
    if not isinstance(negate, (int, bool)):
        raise MapLoadError(f"{yaml_path}: key 'negate' must be an integer or a boolean, got {negate!r}")
    mode = doc.get("mode", "trinary")
    if mode not in MAP_MODES:
        raise MapLoadError(f"{yaml_path}: key 'mode' must be one of {', '.join(MAP_MODES)}, got {mode!r}")
    return {
        "image_path": yaml_path.parent / image,  # an absolute image path replaces the folder
        "resolution_m": resolution,
        "origin": tuple(float(v) for v in origin),
        "negate": bool(negate),
        "mode": mode,
        "occupied_thresh": _number(doc, "occupied_thresh", yaml_path),
        "free_thresh": _number(doc, "free_thresh", yaml_path),
    }


def _image_quanta(image: Image.Image) -> tuple[np.ndarray, np.ndarray | None]:
    """Per pixel, the sum of the R, G, B quanta (16-bit scale) and the alpha quanta (or None).

    A grey pixel counts as R = G = B, as Magick reports it. Alpha is opacity (65535 = opaque).
    """
    if image.mode in _SIXTEEN_BIT_MODES:
        grey = np.clip(np.asarray(image, dtype=np.float64), 0.0, _QUANTUM_MAX)
        return 3.0 * grey, None
    if image.mode == "1":
        image = image.convert("L")
    if "transparency" in image.info or image.mode in ("PA", "La", "RGBa"):
        image = image.convert("RGBA")
    elif image.mode not in ("L", "LA", "RGB", "RGBA"):
        image = image.convert("RGB")
    pixels = np.asarray(image, dtype=np.float64) * _QUANTUM_PER_8BIT
    if image.mode == "L":
        return 3.0 * pixels, None
    if image.mode == "LA":
        return 3.0 * pixels[..., 0], pixels[..., 1]
    alpha = pixels[..., 3] if image.mode == "RGBA" else None
    return pixels[..., :3].sum(axis=-1), alpha


def occupancy_from_image(
    image: Image.Image,
    *,
    mode: str = "trinary",
    negate: bool = False,
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.25,
) -> np.ndarray:
    """Cell values int8 ``[rows, cols]`` (row 0 = image bottom) of an image, as nav2 ``loadMapFromFile``.

    ``shade`` is the mean of the colour channels (plus opacity in trinary mode when the image has
    alpha) on [0, 1]; ``occ = shade`` if ``negate`` else ``1 - shade``. Trinary: ``occ >
    occupied_thresh`` is OCCUPIED, else ``occ < free_thresh`` is FREE, else UNKNOWN. Scale: a pixel
    that is not fully opaque is UNKNOWN, thresholds as trinary, values between map linearly to
    ``rint`` of 0..100. Raw: ``round(shade * 255)`` if it is in 0..100, else UNKNOWN (negate ignored).
    """
    if mode not in MAP_MODES:
        raise MapLoadError(f"map mode must be one of {', '.join(MAP_MODES)}, got {mode!r}")
    colour_sum, alpha = _image_quanta(image)
    channels = 3
    if mode == "trinary" and alpha is not None:
        colour_sum = colour_sum + alpha
        channels += 1
    shade = (colour_sum / channels) / _QUANTUM_MAX
    occ = shade if negate else 1.0 - shade
    if mode == "raw":
        value = np.floor(shade * 255.0 + 0.5)  # std::round, half away from zero (value >= 0)
        cells = np.where((value >= FREE) & (value <= OCCUPIED), value, UNKNOWN)
    else:
        if mode == "trinary":
            between = np.full(occ.shape, UNKNOWN, dtype=np.float64)
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                between = np.rint((occ - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
            between = np.where(np.isfinite(between), between, UNKNOWN)  # equal thresholds: 0 / 0
        cells = np.where(occupied_thresh < occ, OCCUPIED, np.where(occ < free_thresh, FREE, between))
        if mode == "scale" and alpha is not None:
            cells = np.where(alpha != _QUANTUM_MAX, UNKNOWN, cells)
    # Image row 0 is the top; OccupancyGrid row 0 is the bottom.
    return np.flipud(cells.astype(np.int8))


def _check_file_size(path: Path, label: Path) -> None:
    """MapLoadError when the file is larger than ``limits.MAX_MAP_FILE_BYTES`` (FileNotFoundError if absent)."""
    size = Path(path).stat().st_size
    if size > limits.MAX_MAP_FILE_BYTES:
        raise MapLoadError(f"{label}: {path} is {size:,} bytes, more than {limits.MAX_MAP_FILE_BYTES:,} "
                           "(scoutworker.sim.limits)")


def load_map_server(yaml_path) -> WorldMap:
    """Load a ROS ``map_server`` map (YAML + PGM/PNG/BMP/... image), following nav2 ``map_io``.

    Required keys: ``image`` (relative to the YAML), ``resolution`` [m/cell], ``origin`` [x, y, yaw]
    (pose of the lower-left pixel [m, m, rad]), ``negate``, ``occupied_thresh``, ``free_thresh``;
    optional ``mode`` (``trinary`` default, ``scale``, ``raw``). Raises ``MapLoadError``.
    """
    yaml_path = Path(yaml_path)
    params = _read_map_yaml(yaml_path)
    image_path = params["image_path"]
    try:
        _check_file_size(image_path, yaml_path)
        with Image.open(image_path) as image:
            width, height = image.size                        # from the header: nothing decoded yet
            if width * height > limits.MAX_WORLD_CELLS:
                raise MapLoadError(f"{yaml_path}: image {image_path} is {width} x {height} pixels, more than "
                                   f"{limits.MAX_WORLD_CELLS:,} cells (scoutworker.sim.limits)")
            image.load()
            data = occupancy_from_image(
                image,
                mode=params["mode"],
                negate=params["negate"],
                occupied_thresh=params["occupied_thresh"],
                free_thresh=params["free_thresh"],
            )
    except FileNotFoundError as exc:
        raise MapLoadError(f"{yaml_path}: image file {image_path} does not exist") from exc
    except (UnidentifiedImageError, Image.DecompressionBombError, OSError, ValueError) as exc:
        detail = " ".join(str(exc).split())
        raise MapLoadError(f"{yaml_path}: cannot read image {image_path}: {detail}") from exc
    x, y, yaw = params["origin"]
    world = WorldMap(data, params["resolution_m"], (x, y), yaw, str(yaml_path.resolve()))
    log.debug(
        "loaded map_server map %s: %d x %d cells at %.3f m (%s)",
        yaml_path, data.shape[1], data.shape[0], params["resolution_m"], params["mode"],
    )
    return world


# --- MovingAI -------------------------------------------------------------------------------------

_MOVINGAI_CODE = np.full(256, -128, dtype=np.int8)  # -128 marks a character that is not terrain
_MOVINGAI_CODE[np.frombuffer(MOVINGAI_FREE, dtype=np.uint8)] = FREE
_MOVINGAI_CODE[np.frombuffer(MOVINGAI_BLOCKED, dtype=np.uint8)] = OCCUPIED


def _movingai_header(lines: list[bytes], map_path: Path) -> tuple[int, int, int]:
    """``(height, width, index of the first map row)`` from the ``type/height/width/map`` header."""
    header: dict[str, str] = {}
    for index, raw in enumerate(lines[:4]):
        tokens = raw.decode("ascii", errors="replace").split()
        if tokens == ["map"]:
            break
        if len(tokens) != 2 or tokens[0] not in ("type", "height", "width") or tokens[0] in header:
            raise MapLoadError(
                f"{map_path}: line {index + 1}: expected 'type octile', 'height H', 'width W' or 'map', "
                f"got {raw.decode('ascii', errors='replace')!r}"
            )
        header[tokens[0]] = tokens[1]
    else:
        raise MapLoadError(f"{map_path}: no 'map' line after the header")
    for key in ("type", "height", "width"):
        if key not in header:
            raise MapLoadError(f"{map_path}: header has no '{key}' line")
    if header["type"] != "octile":
        raise MapLoadError(f"{map_path}: map type must be 'octile', got {header['type']!r}")
    size = {}
    for key in ("height", "width"):
        if not header[key].isdigit() or int(header[key]) < 1:
            raise MapLoadError(f"{map_path}: {key} must be a positive integer, got {header[key]!r}")
        size[key] = int(header[key])
    return size["height"], size["width"], index + 1


def load_movingai(map_path, resolution_m: float) -> WorldMap:
    """Load a MovingAI benchmark ``.map`` (octile) with cells of ``resolution_m`` [m], origin (0, 0).

    ``.`` and ``G`` are free; ``@ O T S W`` are OCCUPIED. The file's last row is the grid's bottom
    row, so file row r, column c covers x in [c, c + 1) * res, y in [H - 1 - r, H - r) * res.
    """
    map_path = Path(map_path)
    if isinstance(resolution_m, bool) or not isinstance(resolution_m, (int, float)) or not (
        math.isfinite(resolution_m) and resolution_m > 0
    ):
        raise MapLoadError(f"{map_path}: resolution must be a positive number of metres, got {resolution_m!r}")
    try:
        _check_file_size(map_path, map_path)
        raw = map_path.read_bytes()
    except FileNotFoundError as exc:
        raise MapLoadError(f"{map_path}: map file does not exist") from exc
    except OSError as exc:
        raise MapLoadError(f"{map_path}: cannot read map file: {exc.strerror or exc}") from exc
    # the header first, from its own few lines: the file is split into rows only once its size fits the grid
    head = [line[:-1] if line.endswith(b"\r") else line for line in raw.split(b"\n", 4)[:4]]
    height, width, first = _movingai_header(head, map_path)
    if height * width > limits.MAX_WORLD_CELLS:
        raise MapLoadError(f"{map_path}: header says {width} x {height} cells, more than {limits.MAX_WORLD_CELLS:,} "
                           "(scoutworker.sim.limits)")
    most = (width + 2) * (height + 1) + sum(len(line) + 2 for line in head) + 4096   # CRLF rows, blank lines
    if len(raw) > most:
        raise MapLoadError(f"{map_path}: {len(raw):,} bytes, more than a {width} x {height} map can hold")
    lines = [line[:-1] if line.endswith(b"\r") else line for line in raw.split(b"\n")]
    rows = lines[first:]
    while rows and not rows[-1].strip():
        rows.pop()
    if len(rows) != height:
        raise MapLoadError(f"{map_path}: header says height {height}, found {len(rows)} map rows")
    lengths = np.fromiter((len(row) for row in rows), dtype=np.intp, count=height)
    bad_rows = np.flatnonzero(lengths != width)
    if bad_rows.size:
        r = int(bad_rows[0])
        raise MapLoadError(
            f"{map_path}: line {first + r + 1}: header says width {width}, row has {int(lengths[r])} characters"
        )
    chars = np.frombuffer(b"".join(rows), dtype=np.uint8).reshape(height, width)
    cells = _MOVINGAI_CODE[chars]
    bad = np.argwhere(cells == -128)
    if bad.size:
        r, c = (int(v) for v in bad[0])
        byte = int(chars[r, c])
        char = chr(byte) if 32 < byte < 127 else f"\\x{byte:02x}"
        raise MapLoadError(
            f"{map_path}: line {first + r + 1}, column {c + 1}: unknown terrain character '{char}' "
            f"(free: . G; blocked: @ O T S W)"
        )
    world = WorldMap(np.flipud(cells), float(resolution_m), (0.0, 0.0), 0.0, str(map_path.resolve()))
    log.debug("loaded MovingAI map %s: %d x %d cells at %.3f m", map_path, width, height, resolution_m)
    return world


# --- scenario `world:` block ------------------------------------------------------------------------

MAP_SERVER_SUFFIXES = (".yaml", ".yml")
MOVINGAI_SUFFIXES = (".map",)


def load_world(spec: dict, base_dir: Path) -> WorldMap:
    """Load the world of a scenario ``world:`` block, ``{map: PATH}`` or ``{map: PATH.map, resolution: R}``.

    ``PATH`` is relative to ``base_dir``. ``.yaml``/``.yml`` is a map_server map (its YAML holds
    the resolution); ``.map`` is MovingAI and needs ``resolution`` [m]. Raises ``MapLoadError``.
    """
    if not isinstance(spec, dict):
        raise MapLoadError(f"world spec must be a mapping, got {type(spec).__name__}")
    unknown = sorted(set(spec) - {"map", "resolution"}, key=str)
    if unknown:
        raise MapLoadError(f"world spec has unknown key '{unknown[0]}' (known: map, resolution)")
    name = spec.get("map")
    if not isinstance(name, str) or not name:
        raise MapLoadError(f"world spec needs 'map', a path to a map file, got {name!r}")
    path = Path(base_dir) / name  # an absolute map path replaces base_dir
    suffix = path.suffix.lower()
    if suffix in MAP_SERVER_SUFFIXES:
        if "resolution" in spec:
            raise MapLoadError(f"{path}: 'resolution' is only for MovingAI maps; map_server YAML sets its own")
        return load_map_server(path)
    if suffix in MOVINGAI_SUFFIXES:
        if "resolution" not in spec:
            raise MapLoadError(f"{path}: a MovingAI map needs 'resolution' [m]")
        return load_movingai(path, spec["resolution"])
    raise MapLoadError(
        f"{path}: unknown map format {suffix or '(no suffix)'!r} "
        f"(map_server: {', '.join(MAP_SERVER_SUFFIXES)}; MovingAI: {', '.join(MOVINGAI_SUFFIXES)})"
    )
