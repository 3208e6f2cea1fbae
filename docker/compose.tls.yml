# Override: the compose run over mutual TLS with the router enforcing the access control of
# `cosim bus certs` (docs/multihost.md). Make the certificates first, for the router's name in
# the compose network (or the address the others reach it at), and let the user the services run
# as (COSIM_UID:COSIM_GID) read the keys (they stay 0600):
#
#   cosim bus certs certs --scenario quad_cube --router router:7447
#   sudo chown -R "${COSIM_UID:-1000}:${COSIM_GID:-1000}" certs
#   docker compose -f docker-compose.yml -f docker/compose.tls.yml up --build \
#       --exit-code-from master master
#
# Each service gets only its own files as compose secrets (read-only bind mounts under
# /run/secrets/, never part of the image): ca.pem, <identity>.pem, <identity>.key and
# <identity>.json5, the zenoh config it reads (COSIM_ZENOH_CONFIG). The router listens on
# tls/${COSIM_ROUTER_BIND:-0.0.0.0}:${COSIM_ZENOH_PORT:-7447}; the others connect to
# tls/${COSIM_ROUTER_HOST:-router}:${COSIM_ZENOH_PORT:-7447} (the address by environment; the
# certificate's SANs must name it). With docker/compose.host-network.yml before this file and
# COSIM_ROUTER_BIND=127.0.0.1 COSIM_ROUTER_HOST=127.0.0.1 it all stays on loopback
# (tests/test_compose.py). COSIM_CERTS_DIR: the folder of the certificates (default ./certs).

x-tls-client: &tls
  COSIM_ZENOH_MODE: client
  COSIM_ZENOH_CONNECT: "tls/${COSIM_ROUTER_HOST:-router}:${COSIM_ZENOH_PORT:-7447}"

services:
  router:
    command: ["python", "-m", "cosim.bus", "router", "--zenoh-config", "/run/secrets/router.json5", "--listen", "tls/${COSIM_ROUTER_BIND:-0.0.0.0}:${COSIM_ZENOH_PORT:-7447}"]
    environment:
      COSIM_ZENOH_CONFIG: /run/secrets/router.json5
    secrets:
      - {"source": "ca_pem", "target": "ca.pem"}
      - {"source": "router_pem", "target": "router.pem"}
      - {"source": "router_key", "target": "router.key"}
      - {"source": "router_json5", "target": "router.json5"}
  trajectory:
    environment:
      <<: *tls
      COSIM_ZENOH_CONFIG: /run/secrets/trajectory.json5
    secrets:
      - {"source": "ca_pem", "target": "ca.pem"}
      - {"source": "trajectory_pem", "target": "trajectory.pem"}
      - {"source": "trajectory_key", "target": "trajectory.key"}
      - {"source": "trajectory_json5", "target": "trajectory.json5"}
  controller:
    environment:
      <<: *tls
      COSIM_ZENOH_CONFIG: /run/secrets/controller.json5
    secrets:
      - {"source": "ca_pem", "target": "ca.pem"}
      - {"source": "controller_pem", "target": "controller.pem"}
      - {"source": "controller_key", "target": "controller.key"}
      - {"source": "controller_json5", "target": "controller.json5"}
  motor_1:
    environment:
      <<: *tls
      COSIM_ZENOH_CONFIG: /run/secrets/motor_1.json5
    secrets:
      - {"source": "ca_pem", "target": "ca.pem"}
      - {"source": "motor_1_pem", "target": "motor_1.pem"}
      - {"source": "motor_1_key", "target": "motor_1.key"}
      - {"source": "motor_1_json5", "target": "motor_1.json5"}
  motor_2:
    environment:
      <<: *tls
      COSIM_ZENOH_CONFIG: /run/secrets/motor_2.json5
    secrets:
      - {"source": "ca_pem", "target": "ca.pem"}
      - {"source": "motor_2_pem", "target": "motor_2.pem"}
      - {"source": "motor_2_key", "target": "motor_2.key"}
      - {"source": "motor_2_json5", "target": "motor_2.json5"}
  motor_3:
    environment:
      <<: *tls
      COSIM_ZENOH_CONFIG: /run/secrets/motor_3.json5
    secrets:
      - {"source": "ca_pem", "target": "ca.pem"}
      - {"source": "motor_3_pem", "target": "motor_3.pem"}
      - {"source": "motor_3_key", "target": "motor_3.key"}
      - {"source": "motor_3_json5", "target": "motor_3.json5"}
  motor_4:
    environment:
      <<: *tls
      COSIM_ZENOH_CONFIG: /run/secrets/motor_4.json5
    secrets:
      - {"source": "ca_pem", "target": "ca.pem"}
      - {"source": "motor_4_pem", "target": "motor_4.pem"}
      - {"source": "motor_4_key", "target": "motor_4.key"}
      - {"source": "motor_4_json5", "target": "motor_4.json5"}
  body:
    environment:
      <<: *tls
      COSIM_ZENOH_CONFIG: /run/secrets/body.json5
    secrets:
      - {"source": "ca_pem", "target": "ca.pem"}
      - {"source": "body_pem", "target": "body.pem"}
      - {"source": "body_key", "target": "body.key"}
      - {"source": "body_json5", "target": "body.json5"}
  master:
    environment:
      <<: *tls
      COSIM_ZENOH_CONFIG: /run/secrets/master.json5
    secrets:
      - {"source": "ca_pem", "target": "ca.pem"}
      - {"source": "master_pem", "target": "master.pem"}
      - {"source": "master_key", "target": "master.key"}
      - {"source": "master_json5", "target": "master.json5"}

secrets:
  ca_pem: {"file": "${COSIM_CERTS_DIR:-./certs}/ca.pem"}
  router_pem: {"file": "${COSIM_CERTS_DIR:-./certs}/router.pem"}
  router_key: {"file": "${COSIM_CERTS_DIR:-./certs}/router.key"}
  router_json5: {"file": "${COSIM_CERTS_DIR:-./certs}/router.json5"}
  trajectory_pem: {"file": "${COSIM_CERTS_DIR:-./certs}/trajectory.pem"}
  trajectory_key: {"file": "${COSIM_CERTS_DIR:-./certs}/trajectory.key"}
  trajectory_json5: {"file": "${COSIM_CERTS_DIR:-./certs}/trajectory.json5"}
  controller_pem: {"file": "${COSIM_CERTS_DIR:-./certs}/controller.pem"}
  controller_key: {"file": "${COSIM_CERTS_DIR:-./certs}/controller.key"}
  controller_json5: {"file": "${COSIM_CERTS_DIR:-./certs}/controller.json5"}
  motor_1_pem: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_1.pem"}
  motor_1_key: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_1.key"}
  motor_1_json5: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_1.json5"}
  motor_2_pem: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_2.pem"}
  motor_2_key: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_2.key"}
  motor_2_json5: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_2.json5"}
  motor_3_pem: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_3.pem"}
  motor_3_key: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_3.key"}
  motor_3_json5: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_3.json5"}
  motor_4_pem: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_4.pem"}
  motor_4_key: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_4.key"}
  motor_4_json5: {"file": "${COSIM_CERTS_DIR:-./certs}/motor_4.json5"}
  body_pem: {"file": "${COSIM_CERTS_DIR:-./certs}/body.pem"}
  body_key: {"file": "${COSIM_CERTS_DIR:-./certs}/body.key"}
  body_json5: {"file": "${COSIM_CERTS_DIR:-./certs}/body.json5"}
  master_pem: {"file": "${COSIM_CERTS_DIR:-./certs}/master.pem"}
  master_key: {"file": "${COSIM_CERTS_DIR:-./certs}/master.key"}
  master_json5: {"file": "${COSIM_CERTS_DIR:-./certs}/master.json5"}
