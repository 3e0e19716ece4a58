# Everything on this machine: our own Zenoh router on loopback, the four mission services, the recorder.
# Keys are suffixes after sw/<mission>/ with the protocol message type tag carried there (protocol/keys.py).
# `queries` of a key (map/snapshot, scout/graph/snapshot, mission) are listed under subscribes; the
# queryable side under publishes.
name: local
description: all services on one machine, simulated scout (SimpleSim bridge), loopback router
zenoh:
  connect: tcp/127.0.0.1:7447          # where every process connects; `scoutworker launch --listen` overrides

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
