# The compose test's override of docker-compose.yml (tests/test_compose.py), for a machine
# that reaches Debian's and PyPI's registries but not Docker Hub or GitHub:
#   docker-compose -f docker-compose.yml -f docker/compose.ci.yml ...
# - every service on the host's network (loopback only; no bridge), on ports the test
#   picks (MAVKIN_CI_*), so that runs side by side and leftovers never collide;
# - mavkin's image built on MAVKIN_CI_BASE, a Debian image made by docker/ci-base.sh;
# - zenoh: a router from zenoh-python in mavkin's image (docker/zenoh-router.py) stands
#   in for the eclipse/zenoh image, which cannot be pulled here;
# - sitl: ArduPilot's SITL binary from ../shared/sitl (MAVKIN_CI_SITL_DIR) in the base
#   image, instead of building the pinned tag from GitHub.
# What this proves of docker-compose.yml: its ingest and dashboard services, their
# commands' shape and mavkin's Dockerfile; not the eclipse/zenoh image nor
# docker/sitl.Dockerfile.
version: "3.8"

x-mavkin-build: &mavkin-build
  context: .
  dockerfile: docker/mavkin.Dockerfile
  network: host
  labels:
    org.mavkin.image: ci  # the test prunes this label's dangling images after a rebuild
  args:
    BASE: ${MAVKIN_CI_BASE:-mavkin-base:bookworm}

services:
  zenoh:
    image: mavkin-ci:latest
    build: *mavkin-build
    network_mode: host
    entrypoint: ["python", "/opt/zenoh-router.py"]
    command: ["tcp/127.0.0.1:${MAVKIN_CI_ZENOH_PORT:-7447}"]
    restart: "no"

  sitl:
    image: ${MAVKIN_CI_BASE:-mavkin-base:bookworm}
    network_mode: host
    working_dir: /tmp
    volumes:
      - ${MAVKIN_CI_SITL_DIR:-../shared/sitl}:/sitl:ro
    entrypoint: ["/sitl/arducopter"]
    command:
      - -w
      - --model
      - quad
      - -I${MAVKIN_CI_SITL_INSTANCE:-0}
      - --home
      - -35.363261,149.165230,584,353
      - --defaults
      - /sitl/copter.parm
      - --serial0
      - tcp:0
      - --serial1
      - none:1
      - --serial2
      - none:2
    restart: "no"

  ingest:
    image: mavkin-ci:latest
    build: *mavkin-build
    network_mode: host
    command:
      - run
      - tcp:127.0.0.1:${MAVKIN_CI_SITL_PORT:-5760}
      - --zenoh-mode
      - client
      - --zenoh-connect
      - tcp/127.0.0.1:${MAVKIN_CI_ZENOH_PORT:-7447}
      - --http
      - 127.0.0.1:${MAVKIN_CI_INGEST_HTTP_PORT:-8001}
      - --status-every
      - "10"
    restart: "no"

  dashboard:
    image: mavkin-ci:latest
    build: *mavkin-build
    network_mode: host
    command:
      - run
      - zenoh
      - --zenoh-mode
      - client
      - --zenoh-connect
      - tcp/127.0.0.1:${MAVKIN_CI_ZENOH_PORT:-7447}
      - --http
      - 127.0.0.1:${MAVKIN_CI_HTTP_PORT:-8000}
    restart: "no"
