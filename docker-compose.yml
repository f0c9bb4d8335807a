# mavkin with ArduPilot SITL and a zenoh router:
#   sitl ──MAVLink tcp 5760──> ingest ──zenoh──> zenoh router ──zenoh──> dashboard :8000
# `docker-compose up --build`, then open http://127.0.0.1:8000/.
# For a real vehicle instead of SITL, see docs/guide.md ("docker-compose").
version: "3.8"

services:
  zenoh:
    image: eclipse/zenoh:1.5.0
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    restart: unless-stopped
    ports:
      - "127.0.0.1:7447:7447"  # for `mavkin listen` or your own subscriber on the host

  sitl:
    build:
      context: .
      dockerfile: docker/sitl.Dockerfile
      args:
        ARDUPILOT_TAG: Copter-4.5.7
    expose:
      - "5760"

  ingest:
    build:
      context: .
      dockerfile: docker/mavkin.Dockerfile
    command:
      - run
      - tcp:sitl:5760
      - --zenoh-mode
      - client
      - --zenoh-connect
      - tcp/zenoh:7447
      - --status-every
      - "10"
    environment:
      - MAVKIN_TOKEN  # the dashboard's buttons act here only with the same token
    depends_on:
      - zenoh
      - sitl
    restart: unless-stopped

  dashboard:
    build:
      context: .
      dockerfile: docker/mavkin.Dockerfile
    command:
      - run
      - zenoh
      - --zenoh-mode
      - client
      - --zenoh-connect
      - tcp/zenoh:7447
      - --http
      - 0.0.0.0:8000
      # published on the host's loopback only (below); to publish it further, set
      # MAVKIN_TOKEN in the environment and drop --insecure
      - --insecure
    environment:
      - MAVKIN_TOKEN
    ports:
      - "127.0.0.1:8000:8000"
    depends_on:
      - zenoh
    restart: unless-stopped
