# Override for the hil profile on machines where container traffic must stay on loopback (as
# compose.sitl-loopback.yml for sitl): the router and the hil service share one network
# namespace that has only a loopback interface (held by the `netns` service), so the bridge's
# TCP port, PX4's MAVLink ports, MAVSDK and zenoh all live on its 127.0.0.1:
#
#   COSIM_ZENOH_PORT=7463 PX4_SITL_DIR=$HOME/PX4-Autopilot/build/px4_sitl_default \
#     docker compose -f docker-compose.yml -f docker/compose.hil-loopback.yml --profile hil \
#       up --build --exit-code-from hil hil
#
# (Nothing outside that namespace reaches the router: host-side tools cannot watch this run.)

services:
  netns:
    image: "${COSIM_IMAGE:-cosim-smooth:latest}"
    platform: linux/amd64
    user: "${COSIM_UID:-1000}:${COSIM_GID:-1000}"
    init: true
    network_mode: none
    cap_drop:
      - ALL
    security_opt:
      - "no-new-privileges:true"
    entrypoint: ["sleep", "infinity"]
  setup:
    network_mode: none
    build:
      network: host
  router:
    network_mode: "service:netns"
    command: ["python", "-m", "cosim.bus", "router", "--listen", "tcp/127.0.0.1:${COSIM_ZENOH_PORT:-7447}"]
  hil:
    network_mode: "service:netns"
    environment:
      COSIM_ZENOH_MODE: client
      COSIM_ZENOH_CONNECT: "tcp/127.0.0.1:${COSIM_ZENOH_PORT:-7447}"
      COSIM_HIL_SENSORS: "${COSIM_HIL_SENSORS:-default}"

networks:
  default:
    external: true
    name: none
