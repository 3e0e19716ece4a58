"""The record a mission picture draws (:func:`scoutworker.figures.mission.draw_mission`), from the mission's
messages: built here once, for a mission run in one process (:func:`scoutworker.mission.figure_record`) and for one
read back from a recording (:func:`scoutworker.figures.recording.figure_record_from_mcap`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from scoutworker.protocol.messages import MissionStatus, RouteStatus, ScoutGraph, WorkerComponents

__all__ = ["record_from_messages"]


def record_from_messages(graph: ScoutGraph | None, components: WorkerComponents | None,
                         route: RouteStatus | None, status: MissionStatus | None) -> dict[str, Any]:
    """The fields of the record that the mission's last scout graph, worker components, route status (the final
    one) and mission status give: ``scout_graph``, ``worker_components``, ``status`` (``"validated"`` only for a
    validated route, as in the result JSON), ``route``, ``route_length_m``, ``unresolved``, and with a status
    ``scout_path`` (the visited viewpoints) and ``scout_distance_m``."""
    validated = route is not None and route.status == "validated"
    record: dict[str, Any] = {
        "scout_graph": ({"poses": graph.poses, "edges": graph.edges, "visited": graph.visited}
                        if graph is not None else None),
        "worker_components": ({"node_ids": components.node_ids, "labels": components.labels,
                               "edges": components.edges} if components is not None else None),
        "status": "validated" if validated else "unresolved",
        "route": route.route if validated else None,
        "route_length_m": route.route_length_m if validated else None,
        "unresolved": route.unresolved if route is not None else np.zeros((0, 2), dtype=np.int64),
    }
    if status is not None:
        record["scout_path"] = status.scout_path
        record["scout_distance_m"] = status.scout_distance_m
    return record
