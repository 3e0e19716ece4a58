# deploy/base.yaml with the secure profile (docs/security.md): the router listens for TLS only, every client
# and the robot's router must present a certificate of the deployment's CA, and the access control lets each
# role do only what its manifest lists (the robot's router: what the robot's processes do).
#   scoutworker certs deploy/certs --host BASE_ADDRESS      (once; copy ca.pem and the robot's roles over)
#   scoutworker launch deploy/secure-base.yaml [--listen tls/ADDR:7447] [--record session.mcap]
name: secure-base
extends: base.yaml
description: base station, secure profile - router (TLS, access control), validator, recorder
peers: [secure-robot.yaml]
zenoh:
  listen: tls/0.0.0.0:7447             # the router; `--listen` overrides
  config: zenoh-base.json5
  certs: certs                         # deploy/certs; `--certs` overrides
