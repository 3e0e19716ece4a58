# The robot: its own router, the bridge (the simulated or real scout), the mapper and the scout-side planner.
#   scoutworker launch deploy/robot.yaml [--connect tcp/BASE:7447]
# The robot's processes are clients of the robot's router (loopback), so the robot's own loop (scan, map patch,
# goal) never crosses the radio and keeps running while the base station is out of reach. The router links to
# the base station's router, at the address in zenoh-robot.json5 unless --connect names another (the base runs
# deploy/base.yaml), and keeps trying to reach it for as long as it is away.
# Keys are suffixes after sw/<mission>/ with the protocol message type tag carried there (protocol/keys.py).
name: robot
description: scout robot - router, bridge, mapper, planner; its router links to the base station's (deploy/base.yaml)
peers: [base.yaml]                     # checked together: every subscription has a publisher on some host
zenoh:
  listen: tcp/127.0.0.1:7448           # the robot's router, for the robot's processes only; `--listen` overrides
  config: zenoh-robot.json5            # the base station's endpoint, for the router; `--connect` overrides

processes:
  router:
    host: robot
    parameters: {log_level: INFO}
    respawn: true
    respawn_limit: 3

  bridge:
    host: robot
    # robot: ros2 for a ROS 2 robot over zenoh-bridge-ros2dds (README); scan_mode: streaming, scan_rate_hz: 10,
    # speed_m_s: 1.0 for SimpleSim scanning as it drives (or `scoutworker launch --param bridge.scan_mode=streaming`)
    parameters: {log_level: INFO}
    respawn: true
    respawn_limit: 3
    publishes:
      scout/scan: sw.ScoutScan/2
      node/state: sw.NodeState/2        # lifecycle: active once set up
    subscribes:
      mission: sw.MissionSpec/2
      scout/goal: sw.ScoutGoal/2
      mission/status: sw.MissionStatus/2
      node/state: sw.NodeState/2        # waiting (bridge) / active

  mapper:
    host: robot
    parameters: {log_level: INFO}
    respawn: true
    respawn_limit: 3
    publishes:
      map/patch: sw.MapPatch/2
      map/snapshot: sw.MapSnapshot/2   # queryable: late joiners and restarts
      node/state: sw.NodeState/2        # lifecycle: active once set up
    subscribes:
      mission: sw.MissionSpec/2
      scout/scan: sw.ScoutScan/2
      node/state: sw.NodeState/2        # waiting (bridge) / active

  planner:
    host: robot
    parameters: {log_level: INFO}
    respawn: true
    respawn_limit: 3
    publishes:
      scout/goal: sw.ScoutGoal/2
      scout/graph: sw.ScoutGraph/2      # whole graphs and deltas on them
      scout/graph/snapshot: sw.ScoutGraph/2   # queryable: the whole graph (late joiners, a missed delta)
      mission/status: sw.MissionStatus/2
      node/state: sw.NodeState/2        # lifecycle: active once set up
    subscribes:
      mission: sw.MissionSpec/2
      scout/scan: sw.ScoutScan/2
      map/patch: sw.MapPatch/2
      map/snapshot: sw.MapSnapshot/2
      worker/components: sw.WorkerComponents/2
      node/state: sw.NodeState/2        # waiting (bridge) / active (a respawned validator: ask again)
