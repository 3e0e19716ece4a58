"""The processes, one package each: bridge, mapper, planner, validator, recorder, router, foxglove. Each is a node
(a pure message handler) and a thin shell (:mod:`.shell`); :mod:`.nodes` holds what the nodes share."""

#: The services a mission needs (the others are the router, the recorder and the Foxglove server).
MISSION_SERVICES = ("bridge", "mapper", "planner", "validator")
