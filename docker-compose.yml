# Distributed co-simulation of a scenario (default quad_cube): a zenoh router, one node per
# component, the master stepping them in lockstep; results in ./out/<run id>/.
#
#   docker compose up --build --exit-code-from master master   # build, run, exit with the master
#   docker compose down                                        # remove the containers and network
#   docker compose --profile sitl up --build --exit-code-from sitl sitl  # PX4 SITL + flight
#   docker compose --profile hil up --build --exit-code-from hil hil     # PX4 flies the
#                                      co-simulated x500: bridge, PX4, flight (docs/hil.md)
#
# Every value that varies is an environment variable (docs/compose.md):
#   COSIM_RUN_ID      run id (default: a new one per `up`, <scenario>-<UTC time>-<random>)
#   COSIM_ZENOH_PORT  router port (default 7447; docker-compose.override.yml, which compose reads
#                     by itself, publishes it on the host's loopback only)
#   COSIM_STOP_TIME   stop time, s (default 34, the whole cube mission)
#   COSIM_UID/GID     user the services run as, owner of ./out/<run id> (default 1000:1000)
#   COSIM_IMAGE       image name (default cosim-smooth:latest); COSIM_BASE_IMAGE its base
#   PX4_SITL_DIR      a PX4 SITL build folder (bin/px4, etc/) for the sitl and hil profiles
#   COSIM_HIL_SENSORS hil profile: default (noise and bias), perfect or px4_1_15 (docs/hil.md)
# The images are linux/amd64: the FMU binaries are x86-64 today (docs/compose.md).
# Compose v2 (`docker compose`) and v1 (`docker-compose` 1.29) both read this file.

x-service: &service
  image: "${COSIM_IMAGE:-cosim-smooth:latest}"
  platform: linux/amd64
  user: "${COSIM_UID:-1000}:${COSIM_GID:-1000}"
  init: true
  security_opt:
    - "no-new-privileges:true"
  cap_drop:
    - ALL
  volumes:
    - "run-meta:/run/cosim:ro"

x-node: &node
  <<: *service
  # the entrypoint appends --run-id; each node service names its component as its command
  entrypoint: ["cosim-entrypoint", "cosim", "node", "--scenario", "${COSIM_SCENARIO:-quad_cube}", "--fmu-dir", "/app/build/fmus", "--stop-time", "${COSIM_STOP_TIME:-34}", "--wait-timeout", "120", "--component"]
  environment:
    COSIM_ZENOH_MODE: client
    COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
  healthcheck:
    test: ["CMD", "cosim-healthcheck", "node"]
    interval: 3s
    timeout: 10s
    retries: 3
    start_period: 300s
  depends_on:
    router:
      condition: service_healthy
  restart: "on-failure:3"

services:
  setup:
    <<: *service
    build:
      context: .
      dockerfile: docker/Dockerfile
      args:
        BASE_IMAGE: "${COSIM_BASE_IMAGE:-debian:bookworm-20261123-slim@sha256:e67eeead736ff7bbe258ef088bff683635c561b1fcfefad0806c1df4ab49ce0e}"
        PIP_INDEX_URL: "${PIP_INDEX_URL:-}"
        PIP_EXTRA_INDEX_URL: "${PIP_EXTRA_INDEX_URL:-}"
        PIP_TRUSTED_HOST: "${PIP_TRUSTED_HOST:-}"
    # root for one thing only: hand a ./out that Docker created as root to COSIM_UID
    user: "0:0"
    cap_add:
      - CHOWN
      - SETUID
      - SETGID
    command: ["setup"]
    environment:
      COSIM_RUN_ID: "${COSIM_RUN_ID:-}"
      COSIM_SCENARIO: "${COSIM_SCENARIO:-quad_cube}"
      COSIM_UID: "${COSIM_UID:-1000}"
      COSIM_GID: "${COSIM_GID:-1000}"
    volumes:
      - "run-meta:/run/cosim"
      - "${COSIM_OUT_DIR:-./out}:/app/out"

  router:
    <<: *service
    command: ["python", "-m", "cosim.bus", "router", "--listen", "tcp/0.0.0.0:${COSIM_ZENOH_PORT:-7447}"]
    healthcheck:
      test: ["CMD", "cosim-healthcheck", "router"]
      interval: 2s
      timeout: 10s
      retries: 5
      start_period: 60s
    depends_on:
      setup:
        condition: service_completed_successfully
    restart: "on-failure:3"

  trajectory:
    <<: *node
    command: ["trajectory"]
  controller:
    <<: *node
    command: ["controller"]
  motor_1:
    <<: *node
    command: ["motor_1"]
  motor_2:
    <<: *node
    command: ["motor_2"]
  motor_3:
    <<: *node
    command: ["motor_3"]
  motor_4:
    <<: *node
    command: ["motor_4"]
  body:
    <<: *node
    command: ["body"]

  master:
    <<: *service
    # the entrypoint appends --run-id and --out /app/out/<run id>; no restart: a run is run once
    command: ["cosim", "run", "${COSIM_SCENARIO:-quad_cube}", "--distributed", "--no-spawn", "--fmu-dir", "/app/build/fmus", "--stop-time", "${COSIM_STOP_TIME:-34}", "--no-progress", "--startup-timeout", "120"]
    environment:
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
    volumes:
      - "run-meta:/run/cosim:ro"
      - "${COSIM_OUT_DIR:-./out}:/app/out"
    depends_on:
      setup:
        condition: service_completed_successfully
      router:
        condition: service_healthy
      trajectory:
        condition: service_healthy
      controller:
        condition: service_healthy
      motor_1:
        condition: service_healthy
      motor_2:
        condition: service_healthy
      motor_3:
        condition: service_healthy
      motor_4:
        condition: service_healthy
      body:
        condition: service_healthy

  sitl:
    <<: *service
    profiles:
      - sitl
    # PX4 SITL SIH from the mounted build; flightstack waits for PX4's "Ready for takeoff" and
    # then for MAVSDK's health (local position, armable) before it arms: no fixed warm-up
    # the entrypoint adds --workdir /app/out/<run id>/px4 and the flight's --out /app/out/<run id>
    command: ["flightstack", "sitl", "--ready-timeout", "180", "--", "offboard", "--mission", "cube", "--scale", "0.15"]
    environment:
      PX4_SITL_BIN: /px4/bin/px4
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
    volumes:
      - "run-meta:/run/cosim:ro"
      - "${PX4_SITL_DIR:-./docker/no-px4}:/px4:ro"
      - "${COSIM_OUT_DIR:-./out}:/app/out"
    depends_on:
      setup:
        condition: service_completed_successfully
      router:
        condition: service_healthy

  # the hil profile: PX4 SITL (its MAVLink-simulator quad-X, airframe 10016) from the mounted
  # build flies the co-simulated x500: this service runs PX4, the co-simulation px4_cube (its
  # bridge on TCP 4560, which PX4 connects to) and the offboard flight, publishing on zenoh
  # through the router; the entrypoint adds --out /app/out/<run id> and the sensor setting.
  # (The co-simulation stays in this container: spread over zenoh nodes it ran at 0.27x real
  # time here, too slow for a flight stack that streams in wall time; docs/hil.md.)
  hil:
    <<: *service
    profiles:
      - hil
    command: ["flightstack", "hil", "--fmu-dir", "/app/build/fmus", "--ready-timeout", "300", "--", "offboard", "--mission", "cube", "--scale", "0.15", "--setpoints", "pvay"]
    environment:
      PX4_SITL_BIN: /px4/bin/px4
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
      COSIM_HIL_SENSORS: "${COSIM_HIL_SENSORS:-default}"
    volumes:
      - "run-meta:/run/cosim:ro"
      - "${PX4_SITL_DIR:-./docker/no-px4}:/px4:ro"
      - "${COSIM_OUT_DIR:-./out}:/app/out"
    depends_on:
      setup:
        condition: service_completed_successfully
      router:
        condition: service_healthy

volumes:
  run-meta: {}  # the run id of the current `up` (written by setup)
