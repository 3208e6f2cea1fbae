# Read by compose together with docker-compose.yml when no -f is given: publishes the router's
# port on the host's loopback only, so that host-side tools (`cosim watch`, a zenoh subscriber)
# reach it at tcp/127.0.0.1:${COSIM_ZENOH_PORT}. Kept apart because a port cannot be published
# with host networking (docker/compose.host-network.yml replaces this file there).
# Single-user only: the plain router has no TLS and no access control, and every local user
# reaches the host's loopback (docs/compose.md); use docker/compose.tls.yml on a shared machine.

services:
  router:
    ports:
      - "127.0.0.1:${COSIM_ZENOH_PORT:-7447}:${COSIM_ZENOH_PORT:-7447}"
