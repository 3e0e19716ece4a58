"""A recording as Foxglove shows it: ``scoutworker export --foxglove IN.mcap OUT.mcap``.

Our recordings hold msgpack payloads of our own messages, which Foxglove cannot draw. This writes one mission of
a recording again with Foxglove's well-known schemas, drawn by :class:`scoutworker.services.foxglove.scene.
FoxgloveScene` (the live service draws with it too; its text lists the topics), so that the 3D panel and the log
panel show it with no set-up. Every message keeps the log time of the message it comes from. The output is
written beside its final name and moved there once complete, so a failed export leaves no file behind.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

from scoutworker.figures.recording import pick_mission, recorded_missions
from scoutworker.services.foxglove.scene import DRAWN, TOPICS, FoxgloveScene, foxglove_modules

__all__ = ["ExportSummary", "TOPICS", "export_foxglove"]

logger = logging.getLogger(__name__)


@dataclass
class ExportSummary:
    """Messages written per output topic, and the mission exported."""

    mission: str
    written: dict[str, int] = field(default_factory=dict)


def export_foxglove(source: str | Path, output: str | Path, *, mission: str | None = None,
                    map_period_s: float = 1.0, overwrite: bool = False) -> ExportSummary:
    """Write mission ``mission`` (default: the first whose ``MissionSpec`` was recorded, else the only one) of the
    recording ``source`` to ``output`` with Foxglove's schemas.

    Raises
    ------
    RecordingNotFoundError, CorruptRecordingError
        No such recording, or not an MCAP file.
    RecordingContentError
        The mission is not in the recording, or several missions and no ``MissionSpec`` to choose one.
    FileExistsError
        ``output`` exists and ``overwrite`` is not set.
    ValueError
        A map period that is not a finite number of seconds >= 0.
    ModuleNotFoundError
        ``foxglove-sdk`` is not installed (``pip install 'scoutworker[foxglove]'``).
    """
    foxglove, _, _ = foxglove_modules("export --foxglove")
    if not map_period_s >= 0.0 or not math.isfinite(map_period_s):
        raise ValueError(f"map period must be a finite number of seconds >= 0, got {map_period_s}")
    source, output = Path(source), Path(output)
    if output.exists() and not overwrite:
        raise FileExistsError(f"{output} exists (--overwrite replaces it)")
    missions, spec_order = recorded_missions(source, DRAWN)
    mission = pick_mission(source, missions, spec_order, mission, "nothing to export: no message of a mission recorded")

    ctx = foxglove.Context()
    partial = output.with_name(f".{output.name}.partial")
    writer = foxglove.open_mcap(partial, allow_overwrite=True, context=ctx)
    complete = False
    try:
        scene = FoxgloveScene(ctx, map_period_s=map_period_s)
        undrawable = 0
        for t_ns, msg in missions[mission]:
            try:
                scene.add(t_ns, msg)
            except (ValueError, IndexError, TypeError) as exc:     # well-formed, but not drawable: this one only
                undrawable += 1
                logger.debug("%s: cannot draw a %s: %s", source, type(msg).__name__, exc)
        if undrawable:
            logger.warning("%s: left out %d messages that cannot be drawn", source, undrawable)
        scene.finish()
        complete = True
    finally:
        writer.close()
        if not complete:
            partial.unlink(missing_ok=True)
    partial.replace(output)
    if scene.map.skipped:
        logger.warning("%s: left out %d map patches (repeated versions, or another grid)", source,
                       scene.map.skipped)
    return ExportSummary(mission, dict(scene.written))

