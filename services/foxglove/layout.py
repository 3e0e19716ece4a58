"""The Foxglove layout of a mission, built with ``foxglove-sdk``'s layout types: a 3D panel in the ``map`` frame
showing every topic of :mod:`.scene` (the map in its cells' colours: unknown clear, free light, occupied dark; the
scans, the graphs, the route, the goals) beside the log panel of ``/status``. ``deploy/foxglove-layout.json`` is
this, for Foxglove's "Import layout" (``python -m scoutworker.services.foxglove.layout`` writes it; a test checks the
file is up to date)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from scoutworker.services.foxglove.scene import TOPICS, foxglove_modules

__all__ = ["mission_layout"]


def mission_layout() -> str:
    """The layout as Foxglove's JSON (keys sorted, so the file is stable)."""
    foxglove_modules("the Foxglove layout")
    from foxglove import layouts as fl

    topics: dict = {}
    for topic, schema in TOPICS.items():
        if schema == "foxglove.Grid":
            topics[topic] = fl.BaseRendererGridTopicSettings(visible=True, color_mode="rgba-fields",
                                                             draw_behind=True)
        elif schema == "foxglove.LaserScan":
            topics[topic] = fl.BaseRendererLaserScanTopicSettings(visible=True, point_size=3.0, color_mode="flat",
                                                                  flat_color="#2ca02cff")
        elif schema == "foxglove.SceneUpdate":
            topics[topic] = fl.BaseRendererSceneUpdateTopicSettings(visible=True)
    three_d = fl.ThreeDeePanel(title="mission", config=fl.ThreeDeeConfig(
        topics=topics, follow_tf="map", fixed_frame="map", follow_mode="follow-none"))
    logs = fl.LogPanel(title="status", config=fl.LogConfig(topic_to_render="/status", show_name=False))
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=three_d), fl.SplitItem(proportion=1, content=logs)]))
    return json.dumps(json.loads(layout.to_json()), indent=2, sort_keys=True) + "\n"


def main(argv=None) -> int:
    """Write the layout to the path given (default: stdout)."""
    argv = sys.argv[1:] if argv is None else argv
    text = mission_layout()
    if argv:
        Path(argv[0]).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
