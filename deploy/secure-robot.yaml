# deploy/robot.yaml with the secure profile (docs/security.md): the robot's router listens for TLS on loopback,
# links to the base station's router over TLS with its own certificate (router-robot), and enforces the access
# control for the robot's processes.
#   scoutworker launch deploy/secure-robot.yaml [--connect tls/BASE:7447]
name: secure-robot
extends: robot.yaml
description: scout robot, secure profile - router (TLS, access control), bridge, mapper, planner
peers: [secure-base.yaml]
zenoh:
  listen: tls/127.0.0.1:7448           # the robot's router, for the robot's processes only
  config: zenoh-secure-robot.json5     # the base station's TLS endpoint, for the router; `--connect` overrides
  certs: certs                         # deploy/certs; `--certs` overrides
