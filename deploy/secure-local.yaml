# deploy/local.yaml with the secure profile: TLS with mutual authentication on every link, each process
# presenting the certificate of its role, and a router that allows each role only what the manifest lists for
# it (Zenoh access control, made from this manifest at launch: docs/security.md).
#   scoutworker certs deploy/certs
#   scoutworker launch deploy/secure-local.yaml --scenario sim/scenarios/single_passage.yaml
name: secure-local
extends: local.yaml
description: all services on one machine, TLS with mutual authentication and access control
zenoh:
  connect: tls/127.0.0.1:7447          # where every process connects; `scoutworker launch --listen` overrides
  certs: certs                         # deploy/certs (`scoutworker certs deploy/certs`); `--certs` overrides
