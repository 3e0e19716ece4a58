"""The live Foxglove service: the mission drawn in Foxglove's schemas (:mod:`.scene`) and served over Foxglove's
WebSocket protocol as it runs (``python -m scoutworker.services.foxglove``)."""
