# The base station: our Zenoh router (the robot connects to it), the worker-side validator and the recorder.
#   scoutworker launch deploy/base.yaml [--listen tcp/ADDR:7447] [--record session.mcap]
# The router listens on every interface (tcp/0.0.0.0:7447) unless --listen names one; the validator and
# the recorder are clients of it over loopback. The operator (scoutworker start / launch --scenario) sits here.
# Keys are suffixes after sw/<mission>/ with the protocol message type tag carried there (protocol/keys.py).
name: base
description: base station (worker side) - router, validator, recorder; the robot runs deploy/robot.yaml
peers: [robot.yaml]                    # checked together: every subscription has a publisher on some host
zenoh:
  listen: tcp/0.0.0.0:7447             # the router; `--listen` overrides
  config: zenoh-base.json5

operator:                              # scoutworker launch --scenario / scoutworker start
  publishes:
    mission: sw.MissionSpec/2
  subscribes:
    mission/status: sw.MissionStatus/2
    worker/route: sw.RouteStatus/2
    scout/graph: sw.ScoutGraph/2
    scout/graph/snapshot: sw.ScoutGraph/2
    worker/components: sw.WorkerComponents/2

processes:
  router:
    host: base
    parameters: {log_level: INFO}
    respawn: true
    respawn_limit: 3

  validator:
    host: base
    parameters: {log_level: INFO}
    respawn: true
    respawn_limit: 3
    publishes:
      worker/components: sw.WorkerComponents/2
      worker/route: sw.RouteStatus/2
      node/state: sw.NodeState/2        # lifecycle: active once set up
    subscribes:
      mission: sw.MissionSpec/2
      map/patch: sw.MapPatch/2
      map/snapshot: sw.MapSnapshot/2
      scout/graph: sw.ScoutGraph/2
      scout/graph/snapshot: sw.ScoutGraph/2
      node/state: sw.NodeState/2        # waiting (bridge) / active

  recorder:                            # records sw/<mission>/**; started only with `--record FILE.mcap`
    host: base
    optional: true
    parameters: {log_level: INFO}
    respawn: true                      # a respawned recorder goes on with its file (--resume)
    respawn_limit: 3

  foxglove:                            # the mission live in Foxglove (the `foxglove` extra); started only with
    host: base                         # `--foxglove [HOST:]PORT`; it reads sw/<mission>/** and asks for these three
    optional: true
    parameters: {log_level: INFO}
    respawn: true
    respawn_limit: 3
    subscribes:
      mission: sw.MissionSpec/2
      map/snapshot: sw.MapSnapshot/2
      scout/graph/snapshot: sw.ScoutGraph/2
