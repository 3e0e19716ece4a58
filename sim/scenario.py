"""Scenario files: parse and validate the mission YAML (DESIGN.md section 4) into frozen specs."""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import os
import reprlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from scoutworker.recon.config import PlannerConfig

from . import limits
from .errors import MapLoadError, ScenarioError
from .maps import MOVINGAI_SUFFIXES, WorldMap, load_bounded, load_world

log = logging.getLogger(__name__)

FOOTPRINT_KINDS = ("disk", "rectangle")
_TOP_KEYS = ("name", "world", "map_resolution", "scout", "worker", "goals", "planner")
_FOOTPRINT_KEYS = {"disk": ("type", "radius"), "rectangle": ("type", "length", "width")}
_SENSOR_KEYS = ("range", "fov_deg", "fov_rad", "beams")


@dataclass(frozen=True)
class FootprintSpec:
    """A robot footprint: ``disk`` of ``radius_m`` [m], or ``rectangle`` of ``length_m`` (along the
    heading) by ``width_m`` [m], centred on the robot's reference point."""

    kind: str
    radius_m: float | None = None
    length_m: float | None = None
    width_m: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The scenario-file form, ``{type: disk, radius: R}`` or ``{type: rectangle, length, width}``."""
        if self.kind == "disk":
            return {"type": "disk", "radius": self.radius_m}
        return {"type": "rectangle", "length": self.length_m, "width": self.width_m}


@dataclass(frozen=True)
class SensorSpec:
    """The scout's range sensor: ``range_m`` [m], angular field of view ``fov_rad`` [rad] centred
    on the heading (0 < fov <= 2 pi), and ``beams`` rays spread over it."""

    range_m: float
    fov_rad: float
    beams: int


_CORE = PlannerConfig()                   # the core's defaults


@dataclass(frozen=True)
class PlannerParams:
    """Planner tuning (paper, section Method): the scenario's ``planner:`` block, whose defaults are the core's
    (:class:`scoutworker.recon.config.PlannerConfig`). ``bridge_radius_m`` 0.0 means 2 x the sensor range (resolved by
    the planner); ``candidate_spacing_m`` [m] is the viewpoint sampling spacing; ``variant: paper`` the paper as
    written."""

    eta: float = _CORE.eta
    beta: float = _CORE.beta
    gamma: float = _CORE.gamma
    coverage_threshold: float = _CORE.coverage_threshold
    max_reconnect_attempts: int = _CORE.max_reconnect_attempts
    max_iterations: int = _CORE.max_iterations
    heading_bins: int = _CORE.heading_bins
    candidate_spacing_m: float = _CORE.candidate_spacing_m
    candidates_per_update: int = _CORE.candidates_per_update
    bridge_radius_m: float = _CORE.bridge_radius_m
    planning_beams: int = _CORE.planning_beams
    prove_infeasibility: bool = _CORE.prove_infeasibility
    strict_tiers: bool = _CORE.strict_tiers
    geodesic_homes: bool = _CORE.geodesic_homes
    euclidean_way: bool = _CORE.euclidean_way
    geodesic_way: bool = _CORE.geodesic_way
    progress_attempts: bool = _CORE.progress_attempts
    refute_segments: bool = _CORE.refute_segments
    phase1_ends_at_refutation: bool = _CORE.phase1_ends_at_refutation
    phase1_patience_diagonals: float = _CORE.phase1_patience_diagonals
    fine_bridge_headings: bool = _CORE.fine_bridge_headings
    detour_bands: bool = _CORE.detour_bands
    detour_walls_first: bool = _CORE.detour_walls_first
    detour_block_joins: bool = _CORE.detour_block_joins
    seen_corridor_attempts: bool = _CORE.seen_corridor_attempts
    turning_spots: bool = _CORE.turning_spots
    thorough_before_giving_up: bool = _CORE.thorough_before_giving_up
    variant: str = "default"


# name -> (lower bound, lower bound inclusive, upper bound or None); ints are all >= 1.
_PLANNER_BOUNDS = {
    "eta": (0.0, True, None),
    "beta": (0.0, False, None),
    "gamma": (0.0, False, None),
    "coverage_threshold": (0.0, False, 1.0),
    "candidate_spacing_m": (0.0, False, None),
    "bridge_radius_m": (0.0, True, None),
    "phase1_patience_diagonals": (0.0, True, None),
}
# name -> upper bound of the planner's integers (scoutworker.sim.limits)
_PLANNER_INT_LIMITS = {
    "heading_bins": limits.MAX_HEADING_BINS,
    "candidates_per_update": limits.MAX_CANDIDATES_PER_UPDATE,
    "planning_beams": limits.MAX_PLANNING_BEAMS,
    "max_iterations": limits.MAX_ITERATIONS,
    "max_reconnect_attempts": limits.MAX_ITERATIONS,
}
#: ``planner.variant``: ``paper`` follows the paper as written (scoutworker.recon.config.PAPER_VARIANT).
PLANNER_VARIANTS = ("default", "paper")
_PLANNER_FIELDS = {f.name: type(f.default) for f in dataclasses.fields(PlannerParams)}

Pose2D = tuple[float, float, float]


@dataclass(frozen=True)
class Scenario:
    """A validated mission: the ground-truth world, both robots, the ordered goals and the planner
    parameters. Poses are ``(x_m, y_m, yaw_rad)`` and goals ``(x_m, y_m)`` in the map frame;
    ``map_resolution_m`` is the mapper's grid [m]; ``path`` is the scenario file."""

    name: str
    path: Path
    world: WorldMap
    map_resolution_m: float
    scout_starts: tuple[Pose2D, ...]
    scout_footprint: FootprintSpec
    sensor: SensorSpec
    worker_start: Pose2D
    worker_footprint: FootprintSpec
    goals: tuple[tuple[float, float], ...]
    planner: PlannerParams

    def scout_start(self, index: int = 0) -> Pose2D:
        """The scout start pose number ``index`` (``--start-index``); ScenarioError if out of range."""
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(self.scout_starts):
            raise ScenarioError(
                str(self.path), "scout.starts",
                f"start index {_short(index)} is out of range: the scenario has {len(self.scout_starts)} start(s)",
            )
        return self.scout_starts[index]

    def to_dict(self) -> dict[str, Any]:
        """A plain (JSON/msgpack-able) scenario dict; ``scenario_from_dict`` rebuilds an equal Scenario.

        The world map is referred to by its absolute path; the field of view is given as ``fov_rad``
        so the round trip is exact.
        """
        if not self.world.source:
            raise ScenarioError(str(self.path), "world.map", "the world was built in memory: no map file to refer to")
        world: dict[str, Any] = {"map": self.world.source}
        if Path(self.world.source).suffix.lower() in MOVINGAI_SUFFIXES:
            world["resolution"] = self.world.resolution_m
        return {
            "name": self.name,
            "world": world,
            "map_resolution": self.map_resolution_m,
            "scout": {
                "starts": [list(pose) for pose in self.scout_starts],
                "footprint": self.scout_footprint.to_dict(),
                "sensor": {"range": self.sensor.range_m, "fov_rad": self.sensor.fov_rad, "beams": self.sensor.beams},
            },
            "worker": {"start": list(self.worker_start), "footprint": self.worker_footprint.to_dict()},
            "goals": [list(goal) for goal in self.goals],
            "planner": dataclasses.asdict(self.planner),
        }


class _Parser:
    """Field readers that raise ``ScenarioError(label, field, reason)`` on the first bad value."""

    def __init__(self, label: str):
        self.label = label

    def fail(self, field: str, reason: str) -> ScenarioError:
        return ScenarioError(self.label, field, reason)

    def mapping(self, value: Any, field: str, known: tuple[str, ...]) -> dict:
        if not isinstance(value, dict):
            raise self.fail(field, f"must be a mapping, got {_kind(value)}")
        for key in value:
            if key not in known:
                prefix = f"{field}." if field else ""
                raise self.fail(f"{prefix}{key}", f"unknown key (known: {', '.join(known)})")
        return value

    def required(self, block: dict, key: str, field: str) -> Any:
        if key not in block or block[key] is None:
            raise self.fail(field, "required field is missing")
        return block[key]

    def number(self, value: Any, field: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(field, f"must be a number, got {_short(value)}")
        if not math.isfinite(value):
            raise self.fail(field, f"must be finite, got {_short(value)}")
        return float(value)

    def positive(self, value: Any, field: str) -> float:
        number = self.number(value, field)
        if number <= 0:
            raise self.fail(field, f"must be positive, got {_short(value)}")
        return number

    def integer(self, value: Any, field: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(field, f"must be an integer, got {_short(value)}")
        return value

    def vector(self, value: Any, field: str, form: str) -> tuple[float, ...]:
        size = form.count(",") + 1
        if (
            not isinstance(value, (list, tuple))
            or len(value) != size
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)
        ):
            raise self.fail(field, f"must be {size} numbers {form}, got {_short(value)}")
        for v in value:
            if not math.isfinite(v):
                raise self.fail(field, f"must be finite numbers, got {_short(value)}")
        return tuple(float(v) for v in value)

    def footprint(self, value: Any, field: str) -> FootprintSpec:
        if not isinstance(value, dict):
            raise self.fail(field, f"must be a mapping, got {_kind(value)}")
        kind = self.required(value, "type", f"{field}.type")
        if kind not in FOOTPRINT_KINDS:
            raise self.fail(f"{field}.type", f"must be one of {', '.join(FOOTPRINT_KINDS)}, got {_short(kind)}")
        self.mapping(value, field, _FOOTPRINT_KEYS[kind])
        sizes = {
            key: self.positive(self.required(value, key, f"{field}.{key}"), f"{field}.{key}")
            for key in _FOOTPRINT_KEYS[kind][1:]
        }
        if kind == "disk":
            return FootprintSpec("disk", radius_m=sizes["radius"])
        return FootprintSpec("rectangle", length_m=sizes["length"], width_m=sizes["width"])

    def sensor(self, value: Any, field: str) -> SensorSpec:
        block = self.mapping(value, field, _SENSOR_KEYS)
        range_m = self.positive(self.required(block, "range", f"{field}.range"), f"{field}.range")
        beams = self.integer(self.required(block, "beams", f"{field}.beams"), f"{field}.beams")
        if beams < 1:
            raise self.fail(f"{field}.beams", f"must be a positive integer, got {_short(beams)}")
        if beams > limits.MAX_BEAMS:
            raise self.fail(f"{field}.beams",
                            f"must be <= {limits.MAX_BEAMS} (scoutworker.sim.limits), got {_short(beams)}")
        if "fov_deg" in block and "fov_rad" in block:
            raise self.fail(field, "give either fov_deg or fov_rad, not both")
        if "fov_rad" in block:
            fov_rad = self.number(block["fov_rad"], f"{field}.fov_rad")
            if not 0.0 < fov_rad <= 2.0 * math.pi:
                raise self.fail(f"{field}.fov_rad", f"must be in (0, 2 pi] radians, got {_short(block['fov_rad'])}")
        else:
            fov_deg = self.number(block.get("fov_deg", 360.0), f"{field}.fov_deg")
            if not 0.0 < fov_deg <= 360.0:
                raise self.fail(f"{field}.fov_deg", f"must be in (0, 360] degrees, got {_short(block['fov_deg'])}")
            fov_rad = math.radians(fov_deg)
        return SensorSpec(range_m=range_m, fov_rad=fov_rad, beams=beams)

    def planner(self, value: Any, field: str) -> PlannerParams:
        block = self.mapping({} if value is None else value, field, tuple(_PLANNER_FIELDS))
        params = {}
        for key, raw in block.items():
            name = f"{field}.{key}"
            if _PLANNER_FIELDS[key] is str:
                if raw not in PLANNER_VARIANTS:
                    raise self.fail(name, f"must be one of {', '.join(PLANNER_VARIANTS)}, got {_short(raw)}")
                number = raw
            elif _PLANNER_FIELDS[key] is bool:
                if not isinstance(raw, bool):
                    raise self.fail(name, f"must be true or false, got {_short(raw)}")
                number = raw
            elif _PLANNER_FIELDS[key] is int:
                number = self.integer(raw, name)
                least = 0 if key == "max_iterations" else 1           # 0: the budget scales with the map
                if number < least:
                    raise self.fail(name, f"must be >= {least}, got {_short(raw)}")
                most = _PLANNER_INT_LIMITS.get(key)
                if most is not None and number > most:
                    raise self.fail(name, f"must be <= {most} (scoutworker.sim.limits), got {_short(raw)}")
            else:
                number = self.number(raw, name)
                low, inclusive, high = _PLANNER_BOUNDS[key]
                if high is not None and not (low < number <= high):
                    raise self.fail(name, f"must be in ({low:g}, {high:g}], got {_short(raw)}")
                if number < low or (number == low and not inclusive):
                    raise self.fail(name, f"must be {'>=' if inclusive else '>'} {low:g}, got {_short(raw)}")
            params[key] = number
        return PlannerParams(**params)

    def world(self, value: Any, base_dir: Path) -> WorldMap:
        block = self.mapping(value, "world", ("map", "resolution"))
        name = self.required(block, "map", "world.map")
        if not isinstance(name, str) or not name:
            raise self.fail("world.map", f"must be a path to a map file, got {_short(name)}")
        if Path(name).suffix.lower() in MOVINGAI_SUFFIXES:
            self.positive(self.required(block, "resolution", "world.resolution"), "world.resolution")
        elif "resolution" in block:
            raise self.fail("world.resolution", "only for MovingAI maps: a map_server YAML sets its own resolution")
        try:
            return load_world(block, base_dir)
        except MapLoadError as exc:
            raise self.fail("world.map", str(exc)) from exc

    def within_limits(self, world: WorldMap, resolution_m: float, resolution_field: str,
                      scout: FootprintSpec, sensor: SensorSpec, worker: FootprintSpec, planner: PlannerParams) -> None:
        """The bounds of :mod:`scoutworker.sim.limits` that depend on several fields: what the services would
        allocate."""
        width_m, height_m = world.size_m
        cells = limits.grid_cells(width_m, height_m, resolution_m)
        if cells > limits.MAX_GRID_CELLS:
            raise self.fail(resolution_field, f"{resolution_m:g} m cells over the {width_m:g} x {height_m:g} m world "
                                              f"make {cells:.3g} grid cells, more than {limits.MAX_GRID_CELLS:,} "
                                              "(scoutworker.sim.limits); coarsen map_resolution")
        along = limits.scan_cells(sensor.beams, sensor.range_m, resolution_m)
        if along > limits.MAX_SCAN_CELLS:
            raise self.fail("scout.sensor", f"{sensor.beams} beams of {sensor.range_m:g} m at {resolution_m:g} m "
                                            f"cells cross {along:.3g} cells per scan, more than "
                                            f"{limits.MAX_SCAN_CELLS:,} (scoutworker.sim.limits)")
        for field, fp in (("scout.footprint", scout), ("worker.footprint", worker)):
            bins = 1 if fp.kind == "disk" else planner.heading_bins
            masks = limits.footprint_mask_cells(_circumscribed_m(fp), resolution_m, bins)
            # a worker-as-scout run explores with the worker's body, and every turn uses the circumscribed disk
            if masks > limits.MAX_FOOTPRINT_MASK_CELLS:
                raise self.fail(field, f"a circumscribed radius of {_circumscribed_m(fp):g} m, {bins} heading "
                                       f"bin(s) and {resolution_m:g} m "
                                       f"cells makes {masks:.3g} mask cells, more than "
                                       f"{limits.MAX_FOOTPRINT_MASK_CELLS:,} (scoutworker.sim.limits); "
                                       "coarsen map_resolution "
                                       "or use fewer planner.heading_bins")
        if planner.candidate_spacing_m < resolution_m:
            raise self.fail("planner.candidate_spacing_m",
                            f"must be at least the map resolution ({resolution_m:g} m): viewpoints closer than a "
                            f"cell are one viewpoint, got {planner.candidate_spacing_m!r}")

    def placed(self, world: WorldMap, xy: tuple[float, ...], field: str) -> None:
        """Check that a start or goal lies on a free cell of the ground truth."""
        x, y = xy[0], xy[1]
        if not world.contains(x, y):
            raise self.fail(field, f"position ({_short(x)}, {_short(y)}) m lies outside the map")
        row, col = world.cell_of(x, y)
        if world.obstacles[row, col]:
            raise self.fail(field, f"position ({_short(x)}, {_short(y)}) m is on an obstacle cell "
                                   f"(row {row}, col {col})")


def _kind(value: Any) -> str:
    return "nothing" if value is None else type(value).__name__


_REPR = reprlib.Repr()                          # keyword arguments only from Python 3.12
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 2, 4, 4, 4
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = 60, 60, 40


def _short(value: Any) -> str:
    """A bounded ``repr``: an error line stays one short line whatever the value holds (a YAML alias bomb, a
    huge list), and building it costs no more than the few items it shows."""
    return _REPR.repr(value)


def _circumscribed_m(fp: FootprintSpec) -> float:
    return fp.radius_m if fp.kind == "disk" else 0.5 * math.hypot(fp.length_m, fp.width_m)


def _build(doc: Any, base_dir: Path, label: str, path: Path) -> Scenario:
    p = _Parser(label)
    if not isinstance(doc, dict):
        raise p.fail("<root>", f"must be a mapping, got {_kind(doc)}")
    top = p.mapping(doc, "", _TOP_KEYS)
    name = p.required(top, "name", "name")
    if not isinstance(name, str) or not name:
        raise p.fail("name", f"must be a non-empty string, got {_short(name)}")

    world = p.world(p.required(top, "world", "world"), base_dir)
    if top.get("map_resolution") is None:
        map_resolution_m = world.resolution_m
    else:
        map_resolution_m = p.positive(top["map_resolution"], "map_resolution")

    scout = p.mapping(p.required(top, "scout", "scout"), "scout", ("start", "starts", "footprint", "sensor"))
    if "start" in scout and "starts" in scout:
        raise p.fail("scout", "give either start or starts, not both")
    if "starts" in scout:
        starts = scout["starts"]
        if not isinstance(starts, list) or not starts:
            raise p.fail("scout.starts", f"must be a non-empty list of [x, y, yaw], got {_short(starts)}")
        if len(starts) > limits.MAX_STARTS:
            raise p.fail("scout.starts",
                         f"at most {limits.MAX_STARTS} starts (scoutworker.sim.limits), got {len(starts)}")
        start_fields = [f"scout.starts[{i}]" for i in range(len(starts))]
    else:
        starts = [p.required(scout, "start", "scout.start")]
        start_fields = ["scout.start"]
    scout_starts = tuple(p.vector(s, f, "[x, y, yaw]") for s, f in zip(starts, start_fields))
    scout_footprint = p.footprint(p.required(scout, "footprint", "scout.footprint"), "scout.footprint")
    sensor = p.sensor(p.required(scout, "sensor", "scout.sensor"), "scout.sensor")

    worker = p.mapping(p.required(top, "worker", "worker"), "worker", ("start", "footprint"))
    worker_start = p.vector(p.required(worker, "start", "worker.start"), "worker.start", "[x, y, yaw]")
    worker_footprint = p.footprint(p.required(worker, "footprint", "worker.footprint"), "worker.footprint")
    if worker_footprint.kind != "rectangle":
        reason = f"the worker footprint must be a rectangle, got {worker_footprint.kind!r}"
        raise p.fail("worker.footprint.type", reason)

    goals_raw = p.required(top, "goals", "goals")
    if not isinstance(goals_raw, list) or not goals_raw:
        raise p.fail("goals", f"must be a non-empty list of [x, y], got {_short(goals_raw)}")
    if len(goals_raw) > limits.MAX_GOALS:
        raise p.fail("goals", f"at most {limits.MAX_GOALS} goals (scoutworker.sim.limits), got {len(goals_raw)}")
    goals = tuple(p.vector(g, f"goals[{i}]", "[x, y]") for i, g in enumerate(goals_raw))
    planner = p.planner(top.get("planner"), "planner")
    p.within_limits(world, map_resolution_m, "map_resolution" if top.get("map_resolution") is not None
                    else "world", scout_footprint, sensor, worker_footprint, planner)

    for pose, field in zip(scout_starts, start_fields):
        p.placed(world, pose, field)
    p.placed(world, worker_start, "worker.start")
    for i, goal in enumerate(goals):
        p.placed(world, goal, f"goals[{i}]")

    return Scenario(
        name=name, path=path, world=world, map_resolution_m=map_resolution_m,
        scout_starts=scout_starts, scout_footprint=scout_footprint, sensor=sensor,
        worker_start=worker_start, worker_footprint=worker_footprint,
        goals=goals, planner=planner,
    )  # fmt: skip


def scenario_from_dict(d: dict, base_dir: Path, path_label: str) -> Scenario:
    """Validate a scenario dict (the YAML schema, or ``Scenario.to_dict()``) into a Scenario.

    Relative map paths are resolved against ``base_dir``; errors name ``path_label``, and the
    Scenario's ``path`` is ``base_dir / path_label``. Raises ``ScenarioError``.
    """
    base_dir = Path(base_dir)
    return _build(d, base_dir, str(path_label), base_dir / path_label)


#: The scenarios that ship with the package (``scoutworker mission indoor`` from any folder).
SHIPPED_SCENARIOS = Path(__file__).resolve().parent / "scenarios"


def shipped_scenarios() -> dict[str, Path]:
    """Name -> file of every shipped scenario: the paper's and the real-map suite's (``maps/``)."""
    found = {p.stem: p for p in sorted((SHIPPED_SCENARIOS / "maps").glob("*.yaml"))}
    found.update({p.stem: p for p in sorted(SHIPPED_SCENARIOS.glob("*.yaml")) if not p.stem.endswith("_map")})
    return found


def names_a_file(name_or_path) -> bool:
    """Whether a command-line argument is a file rather than the name of a shipped one: an existing file, a YAML
    name, or anything with a folder in it (also for launch manifests)."""
    text = str(name_or_path)
    return Path(text).is_file() or Path(text).suffix in (".yaml", ".yml") or "/" in text or os.sep in text


def scenario_path(name_or_path) -> Path:
    """A scenario file: the path given when it exists or names a file, else the shipped scenario of that name.
    Raises ``ScenarioError`` for a bare name that is neither."""
    path = Path(name_or_path)
    if names_a_file(name_or_path):
        return path
    shipped = shipped_scenarios()
    if str(name_or_path) in shipped:
        return shipped[str(name_or_path)]
    raise ScenarioError(str(name_or_path), "<file>", "no such file, and no shipped scenario of that name (shipped: "
                                                     f"{', '.join(shipped)})")


def parse_override(text: str) -> tuple[str, Any]:
    """``FIELD=VALUE`` (``planner.turning_spots=true``, ``scout.sensor.range=10``): the dotted field of the scenario
    file and the value read as YAML. ValueError for text with no ``=`` or no field."""
    field, sep, value = text.partition("=")
    field = field.strip()
    if not sep or not field or any(not key for key in field.split(".")):
        raise ValueError(f"expected FIELD=VALUE with a dotted field (planner.eta=4), got {text!r}")
    try:
        return field, yaml.safe_load(value)
    except yaml.YAMLError as exc:
        raise ValueError(f"{field}: the value {value!r} is not YAML") from exc


def with_overrides(doc: Any, overrides, label: str) -> Any:
    """A copy of a scenario document with each ``(dotted field, value)`` of ``overrides`` set (blocks made where
    missing); what the value means is checked as for the file itself. ScenarioError where a field's parent is
    not a mapping."""
    if not overrides:
        return doc
    if not isinstance(doc, dict):
        raise ScenarioError(label, "<file>", f"must be a mapping to set {overrides[0][0]}, got {_kind(doc)}")
    doc = copy.deepcopy(doc)
    for field, value in overrides:
        keys = field.split(".")
        block = doc
        for depth, key in enumerate(keys[:-1]):
            inner = block.get(key)
            if inner is None:                                 # absent, or written empty (``planner:``)
                inner = block[key] = {}
            if not isinstance(inner, dict):
                raise ScenarioError(label, ".".join(keys[:depth + 1]), f"must be a mapping to set {field}, got "
                                                                        f"{_kind(inner)}")
            block = inner
        block[keys[-1]] = value
    return doc


def load_scenario(path, overrides=()) -> Scenario:
    """Load and validate a scenario YAML file, or a shipped scenario by name (:func:`scenario_path`); paths inside
    it are relative to the file. ``overrides``: ``(dotted field, value)`` pairs set on the file's document first
    (:func:`with_overrides`; the benches' ``--set``).

    Errors name the file as given, e.g. ``single_passage.yaml: scout.footprint.radius: must be
    positive, got -0.3``. Raises ``ScenarioError``.
    """
    path = scenario_path(path)
    label = str(path)
    try:
        size = path.stat().st_size
        if size > limits.MAX_SCENARIO_BYTES:
            raise ScenarioError(label, "<file>", f"is {size:,} bytes, more than {limits.MAX_SCENARIO_BYTES:,} "
                                                 "(scoutworker.sim.limits)")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise ScenarioError(label, "<file>", "no such file") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(label, "<file>", f"cannot read: {getattr(exc, 'strerror', None) or exc}") from exc
    try:
        doc = load_bounded(text)
    except RecursionError as exc:
        raise ScenarioError(label, "<file>", "collections nested too deeply to read") from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or " ".join(str(exc).split())
        raise ScenarioError(label, "<file>", f"not valid YAML: {where}{problem}") from exc
    scenario = _build(with_overrides(doc, tuple(overrides), label), path.parent, label, path.resolve())
    log.debug("loaded scenario %r from %s: %d goal(s), %d scout start(s)",
              scenario.name, path, len(scenario.goals), len(scenario.scout_starts))
    return scenario
