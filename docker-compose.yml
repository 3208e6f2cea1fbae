# Distributed co-simulation of the default scenario (quad_cube): a zenoh router, one node per
# component, the master stepping them in lockstep. Results land in ./out/<run id>/.
#
#   docker compose up --build --abort-on-container-exit master
#   COSIM_RUN_ID=run2 COSIM_ZENOH_PORT=7450 docker compose up ...   # another run, another port
#   docker compose --profile sitl up sitl       # PX4 SITL + offboard flight (PX4_SITL_DIR)
#
# Every value that varies is an environment variable: COSIM_RUN_ID (run id, default compose),
# COSIM_ZENOH_PORT (router port, default 7447, published on the host's loopback only),
# COSIM_STOP_TIME (s, default the scenario's 34 s), PX4_SITL_DIR (a PX4 build folder).
# Each service command is a plain CLI invocation; tests/test_compose.py runs the same commands
# as local processes.

services:
  router:
    build:
      context: .
      dockerfile: docker/Dockerfile
    image: cosim-smooth:latest
    command: ["python", "-m", "cosim.bus", "router", "--listen", "tcp/0.0.0.0:${COSIM_ZENOH_PORT:-7447}"]
    ports:
      - "127.0.0.1:${COSIM_ZENOH_PORT:-7447}:${COSIM_ZENOH_PORT:-7447}"

  trajectory:
    image: cosim-smooth:latest
    command: ["cosim", "node", "--scenario", "quad_cube", "--component", "trajectory", "--run-id", "${COSIM_RUN_ID:-compose}", "--fmu-dir", "/app/build/fmus", "--stop-time", "${COSIM_STOP_TIME:-34}", "--wait-timeout", "300"]
    environment:
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
    depends_on:
      - router
    restart: on-failure

  controller:
    image: cosim-smooth:latest
    command: ["cosim", "node", "--scenario", "quad_cube", "--component", "controller", "--run-id", "${COSIM_RUN_ID:-compose}", "--fmu-dir", "/app/build/fmus", "--stop-time", "${COSIM_STOP_TIME:-34}", "--wait-timeout", "300"]
    environment:
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
    depends_on:
      - router
    restart: on-failure

  motor_1:
    image: cosim-smooth:latest
    command: ["cosim", "node", "--scenario", "quad_cube", "--component", "motor_1", "--run-id", "${COSIM_RUN_ID:-compose}", "--fmu-dir", "/app/build/fmus", "--stop-time", "${COSIM_STOP_TIME:-34}", "--wait-timeout", "300"]
    environment:
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
    depends_on:
      - router
    restart: on-failure

  motor_2:
    image: cosim-smooth:latest
    command: ["cosim", "node", "--scenario", "quad_cube", "--component", "motor_2", "--run-id", "${COSIM_RUN_ID:-compose}", "--fmu-dir", "/app/build/fmus", "--stop-time", "${COSIM_STOP_TIME:-34}", "--wait-timeout", "300"]
    environment:
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
    depends_on:
      - router
    restart: on-failure

  motor_3:
    image: cosim-smooth:latest
    command: ["cosim", "node", "--scenario", "quad_cube", "--component", "motor_3", "--run-id", "${COSIM_RUN_ID:-compose}", "--fmu-dir", "/app/build/fmus", "--stop-time", "${COSIM_STOP_TIME:-34}", "--wait-timeout", "300"]
    environment:
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
    depends_on:
      - router
    restart: on-failure

  motor_4:
    image: cosim-smooth:latest
    command: ["cosim", "node", "--scenario", "quad_cube", "--component", "motor_4", "--run-id", "${COSIM_RUN_ID:-compose}", "--fmu-dir", "/app/build/fmus", "--stop-time", "${COSIM_STOP_TIME:-34}", "--wait-timeout", "300"]
    environment:
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
    depends_on:
      - router
    restart: on-failure

  body:
    image: cosim-smooth:latest
    command: ["cosim", "node", "--scenario", "quad_cube", "--component", "body", "--run-id", "${COSIM_RUN_ID:-compose}", "--fmu-dir", "/app/build/fmus", "--stop-time", "${COSIM_STOP_TIME:-34}", "--wait-timeout", "300"]
    environment:
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
    depends_on:
      - router
    restart: on-failure

  master:
    image: cosim-smooth:latest
    command: ["cosim", "run", "quad_cube", "--distributed", "--no-spawn", "--run-id", "${COSIM_RUN_ID:-compose}", "--fmu-dir", "/app/build/fmus", "--stop-time", "${COSIM_STOP_TIME:-34}", "--out", "/app/out/${COSIM_RUN_ID:-compose}", "--no-progress", "--startup-timeout", "300"]
    environment:
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
    volumes:
      - "./out:/app/out"
    depends_on:
      - router
      - trajectory
      - controller
      - motor_1
      - motor_2
      - motor_3
      - motor_4
      - body

  sitl:
    image: cosim-smooth:latest
    profiles:
      - sitl
    command: ["flightstack", "sitl", "--", "offboard", "--mission", "cube", "--scale", "0.1", "--out", "/app/out/sitl"]
    environment:
      PX4_SITL_BIN: "/px4/bin/px4"
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/router:${COSIM_ZENOH_PORT:-7447}"
    volumes:
      - "${PX4_SITL_DIR:-./px4-build}:/px4:ro"
      - "./out:/app/out"
    depends_on:
      - router
