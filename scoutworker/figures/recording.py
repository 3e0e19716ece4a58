"""The mission picture rebuilt from an MCAP recording alone (``scoutworker plot session.mcap -o mission.png``).

:func:`figure_record_from_mcap` reads only the recording (the official ``mcap`` reader through
:func:`scoutworker.services.recorder.iter_recorded`, payloads decoded with :func:`scoutworker.protocol.codec.decode`)
and returns the record :func:`scoutworker.figures.mission.draw_mission` draws:

- ``map``: every ``MapPatch`` of the mission applied in map-version order to an all-unknown grid
  of the patches' shape, resolution [m] and origin [m] (row 0 at the bottom);
- ``scout_graph``: the whole scout graph rebuilt from the whole graphs and deltas recorded
  (:class:`scoutworker.protocol.graphs.ScoutGraphMirror`), as of the last one that applied;
- ``worker_components``: the last ``WorkerComponents``;
- ``route``, ``unresolved``, ``status``: the final ``RouteStatus`` (else the last one; ``status``
  is ``"validated"`` only for a validated route, as in the result JSON);
- ``scout_path``, ``scout_distance_m``: the last ``MissionStatus``;
- ``scenario``, ``method``, ``goals``, ``scout_start``, ``worker_start``: the ``MissionSpec``, and
  ``truth`` only when the scenario's world map file exists on this machine (a recording copied
  from the robot draws without it).

A recorder started after the mission was published has no ``MissionSpec``; the picture then has
the map, graphs and route only, and the scout graph from the first whole graph it recorded (the planner sends one
every :data:`~scoutworker.protocol.graphs.WHOLE_EVERY` messages, and after a snapshot query). Node ids of the
scout graph are the planner's indices into its poses (``PlannerNode`` publishes ``0..n-1``), as in
:func:`scoutworker.mission.figure_record`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from scoutworker.figures.record import record_from_messages
from scoutworker.protocol.codec import decode, type_tag
from scoutworker.protocol.errors import DecodeError
from scoutworker.protocol.graphs import ScoutGraphMirror
from scoutworker.protocol.messages import (
    LEGACY_TYPES,
    MapPatch,
    MissionSpec,
    MissionStatus,
    RouteStatus,
    ScoutGraph,
    WorkerComponents,
)
from scoutworker.recon.grid import UNKNOWN
from scoutworker.services.recorder import RecorderError, iter_recorded

__all__ = ["RecordingContentError", "figure_record_from_mcap", "pick_mission", "plot_recording", "recorded_missions"]

logger = logging.getLogger(__name__)

#: The message types a picture is built from, at either protocol version; other channels (scans, goals) are not
#: decoded.
_DRAWN = (MissionSpec, MapPatch, ScoutGraph, WorkerComponents, RouteStatus, MissionStatus)


class RecordingContentError(RecorderError):
    """A readable recording that holds nothing to draw for the mission asked for."""

    def __init__(self, path: Path, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}")


@dataclass
class _MissionTraffic:
    """What one mission of a recording published, in log-time order."""

    spec: MissionSpec | None = None
    patches: list[MapPatch] = field(default_factory=list)
    graph: ScoutGraph | None = None            # the whole graph, from the whole graphs and deltas recorded
    components: WorkerComponents | None = None
    route: RouteStatus | None = None           # the final one once seen, else the last
    status: MissionStatus | None = None
    graphs: ScoutGraphMirror = field(default_factory=ScoutGraphMirror)
    gaps: int = 0                              # scout graph deltas on a message the recording lacks

    def add(self, msg: Any) -> None:
        if isinstance(msg, MapPatch):
            self.patches.append(msg)
        elif isinstance(msg, MissionSpec):
            if self.spec is None:               # services ignore a repeated spec: so do we
                self.spec = msg
        elif isinstance(msg, ScoutGraph):
            # a delta on one the recording lacks (recorded from mid-mission) waits for the next whole graph
            graph = self.graphs.apply(msg)
            if graph is None and not self.graphs.stale(msg):
                self.gaps += 1
            self.graph = graph or self.graph
        elif isinstance(msg, WorkerComponents):
            self.components = msg
        elif isinstance(msg, RouteStatus):
            if self.route is None or not self.route.final or msg.final:
                self.route = msg
        elif isinstance(msg, MissionStatus):
            self.status = msg


def recorded_missions(path: Path, classes: tuple[type, ...]) -> tuple[dict[str, list[tuple[int, Any]]], list[str]]:
    """The messages of ``classes`` (either protocol version) that ``path`` recorded, decoded: mission name ->
    ``[(log time, message)]`` in log-time order, and the mission names in the order of their first ``MissionSpec``.
    Channels of other types are not decoded; an undecodable payload is counted and left out."""
    tags = frozenset([type_tag(cls) for cls in classes] + [tag for tag, cls in LEGACY_TYPES.items() if cls in classes])
    missions: dict[str, list[tuple[int, Any]]] = {}
    spec_order: list[str] = []
    undecodable = 0
    for channel, message in iter_recorded(path):
        if channel.metadata.get("type") not in tags:
            continue
        try:
            msg = decode(message.data)
        except DecodeError as exc:
            undecodable += 1
            logger.debug("%s: skipped an undecodable payload on %s: %s", path, channel.topic, exc)
            continue
        if isinstance(msg, MissionSpec) and msg.mission not in spec_order:
            spec_order.append(msg.mission)
        missions.setdefault(msg.mission, []).append((int(message.log_time), msg))
    if undecodable:
        logger.warning("%s: skipped %d undecodable payloads", path, undecodable)
    return missions, spec_order


def pick_mission(path: Path, missions: dict, spec_order: list[str], mission: str | None, nothing: str) -> str:
    """The mission asked for, or by default the first whose ``MissionSpec`` was recorded, else the only one.

    Raises
    ------
    RecordingContentError
        The mission is not recorded (``nothing``: the reason when no mission is), or several are and no
        ``MissionSpec`` chooses one.
    """
    if mission is None:
        if spec_order:
            mission = spec_order[0]
        elif len(missions) == 1:
            mission = next(iter(missions))
        elif not missions:
            raise RecordingContentError(path, nothing)
        else:
            raise RecordingContentError(path, f"several missions ({', '.join(sorted(missions))}) and no "
                                              "MissionSpec: name one (--mission)")
        if len(missions) > 1:
            logger.info("%s holds missions %s; taking %r", path, ", ".join(sorted(missions)), mission)
    if mission not in missions:
        raise RecordingContentError(path, f"no messages of mission {mission!r} "
                                          f"(recorded: {', '.join(sorted(missions)) or 'none'})")
    return mission


def _explored_map(patches: list[MapPatch], path: Path) -> dict[str, Any] | None:
    """The grid of the patches applied in version order (a stable sort: a repeated version's last copy wins)."""
    if not patches:
        return None
    ordered = sorted(patches, key=lambda p: p.version)
    last = ordered[-1]
    geometry = (last.rows, last.cols, last.resolution_m, tuple(last.origin_xy_m))
    cells = np.full((last.rows, last.cols), UNKNOWN, dtype=np.int8)
    skipped = 0
    for patch in ordered:
        if (patch.rows, patch.cols, patch.resolution_m, tuple(patch.origin_xy_m)) != geometry:
            skipped += 1
            continue
        h, w = patch.cells.shape
        cells[patch.row0:patch.row0 + h, patch.col0:patch.col0 + w] = patch.cells
    if skipped:
        logger.warning("%s: skipped %d map patches of another grid geometry than version %d", path, skipped,
                       last.version)
    versions = np.unique([p.version for p in ordered])
    if versions[0] != 1 or len(versions) != versions[-1]:
        logger.warning("%s: map versions %d..%d have gaps (%d distinct); the map may be incomplete", path,
                       versions[0], versions[-1], len(versions))
    return {"cells": cells, "resolution_m": last.resolution_m, "origin_xy_m": tuple(last.origin_xy_m)}


def _pose(value: Any) -> tuple[float, ...] | None:
    try:
        pose = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        return None
    return pose if len(pose) in (2, 3) else None


def _scenario_fields(spec: MissionSpec) -> dict[str, Any]:
    """Name, method, goals and starts from the spec's scenario dict; ``truth`` if its map file is here."""
    sc = spec.scenario
    scout, worker = sc.get("scout") or {}, sc.get("worker") or {}
    starts = scout.get("starts") or ([scout["start"]] if "start" in scout else [])
    out: dict[str, Any] = {"scenario": sc.get("name", spec.mission), "method": spec.method,
                           "worker_start": _pose(worker.get("start"))}
    if 0 <= spec.scout_start_index < len(starts):
        out["scout_start"] = _pose(starts[spec.scout_start_index])
    try:
        out["goals"] = np.asarray(sc.get("goals", []), dtype=float).reshape(-1, 2)
    except (TypeError, ValueError):
        logger.warning("mission %r: goals %r are not a list of [x, y]; drawing none", spec.mission, sc.get("goals"))
    world = sc.get("world") or {}
    map_file = world.get("map") if isinstance(world, dict) else None
    if isinstance(map_file, str) and Path(map_file).is_file():
        from scoutworker.services.nodes import scenario_of
        from scoutworker.sim.errors import SimError
        try:
            truth = scenario_of(spec).world
        except SimError as exc:
            logger.warning("mission %r: cannot load the ground truth: %s", spec.mission, exc)
        else:
            out["truth"] = {"obstacles": truth.obstacles, "resolution_m": truth.resolution_m,
                            "origin_xy_m": tuple(truth.origin_xy_m)}
    else:
        logger.info("mission %r: world map %r is not on this machine; drawing without ground truth",
                    spec.mission, map_file)
    return out


def figure_record_from_mcap(path: str | Path, *, mission: str | None = None) -> dict[str, Any]:
    """The :func:`scoutworker.figures.mission.draw_mission` record of one mission of the recording at ``path``.

    Parameters
    ----------
    path
        A recording file or the stem of a split set; a file whose recorder was killed is read
        up to its last complete chunk.
    mission
        Mission name; by default the first mission whose ``MissionSpec`` was recorded, else the
        only mission in the file.

    Raises
    ------
    RecordingNotFoundError, CorruptRecordingError
        No such recording, or not an MCAP file.
    RecordingContentError
        The mission is not in the recording, the recording holds several missions but no
        ``MissionSpec`` to choose one, or there is neither a map patch nor a ground truth to draw.
    """
    path = Path(path)
    missions, spec_order = recorded_missions(path, _DRAWN)
    mission = pick_mission(path, missions, spec_order, mission,
                           "nothing to draw: no mission, map, graph, route or status message recorded")
    traffic = _MissionTraffic()
    for _, msg in missions[mission]:
        traffic.add(msg)
    if traffic.gaps:
        logger.warning("%s: %d scout graph deltas of mission %r follow a message the recording lacks; the graph "
                       "drawn is the last one whole", path, traffic.gaps, mission)
    record: dict[str, Any] = {"scenario": mission}
    if traffic.spec is not None:
        record.update(_scenario_fields(traffic.spec))
    record["map"] = _explored_map(traffic.patches, path)
    if record["map"] is None and record.get("truth") is None:
        raise RecordingContentError(path, f"mission {mission!r}: no map patch and no ground truth to draw")
    record.update(record_from_messages(traffic.graph, traffic.components, traffic.route, traffic.status))
    return record


def plot_recording(path: str | Path, output: str | Path, *, mission: str | None = None,
                   title: str | None = None) -> Path:
    """Draw the mission of recording ``path`` to the PNG ``output``; returns ``output``.

    Raises what :func:`figure_record_from_mcap` and :func:`scoutworker.figures.mission.draw_mission` raise.
    """
    from scoutworker.figures.mission import draw_mission
    return draw_mission(figure_record_from_mcap(path, mission=mission), output, title=title)
