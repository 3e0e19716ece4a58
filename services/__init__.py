"""The processes, one package each: bridge, mapper, planner, validator, recorder, router, foxglove. Each is a node
(a pure message handler) and a thin shell (:mod:`.shell`); :mod:`.nodes` holds what the nodes share."""
