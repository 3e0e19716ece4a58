# The robot: the bridge (the simulated or real scout), the mapper and the scout-side planner.
#   scoutworker launch deploy/robot.yaml [--connect tcp/BASE:7447]
# No router here: every process is a client of the base station's router, at the address in
# zenoh-robot.json5 unless --connect names another (the base runs deploy/base.yaml).
# Keys are suffixes after sw/<mission>/ with the protocol message type tag carried there (protocol/keys.py).
name: robot
description: scout robot - bridge, mapper, planner; connects to the base station's router (deploy/base.yaml)
peers: [base.yaml]                     # checked together: every subscription has a publisher on some host
zenoh:
  config: zenoh-robot.json5            # the base station's endpoint; `--connect` overrides

processes:
  bridge:
    host: robot
    parameters: {log_level: INFO}
    respawn: true
    respawn_limit: 3
    publishes:
      scout/scan: sw.ScoutScan/1
      node/state: sw.NodeState/1        # lifecycle: active once set up
    subscribes:
      mission: sw.MissionSpec/1
      scout/goal: sw.ScoutGoal/1
      mission/status: sw.MissionStatus/1
      node/state: sw.NodeState/1        # waiting (bridge) / active

  mapper:
    host: robot
    parameters: {log_level: INFO}
    respawn: true
    respawn_limit: 3
    publishes:
      map/patch: sw.MapPatch/1
      map/snapshot: sw.MapSnapshot/1   # queryable: late joiners and restarts
      node/state: sw.NodeState/1        # lifecycle: active once set up
    subscribes:
      mission: sw.MissionSpec/1
      scout/scan: sw.ScoutScan/1
      node/state: sw.NodeState/1        # waiting (bridge) / active

  planner:
    host: robot
    parameters: {log_level: INFO}
    respawn: true
    respawn_limit: 3
    publishes:
      scout/goal: sw.ScoutGoal/1
      scout/graph: sw.ScoutGraph/1
      mission/status: sw.MissionStatus/1
      node/state: sw.NodeState/1        # lifecycle: active once set up
    subscribes:
      mission: sw.MissionSpec/1
      scout/scan: sw.ScoutScan/1
      map/patch: sw.MapPatch/1
      map/snapshot: sw.MapSnapshot/1
      worker/components: sw.WorkerComponents/1
      node/state: sw.NodeState/1        # waiting (bridge) / active (a respawned validator: ask again)
