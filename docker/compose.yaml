# The crane computer's node set as a service (docker compose, podman-compose), from the
# repository's top:
#
#   docker compose -f docker/compose.yaml up -d crane                    # hardware mode
#   docker compose -f docker/compose.yaml --profile sim up -d crane-sim  # simulated crane
#
# Both are `./crane up` (the image's entrypoint) on the host's network, on ROS_DOMAIN_ID
# and ROS_STATIC_PEERS of the shell that starts them (0 and none when unset): discovery
# stays on this host (./crane's LOCALHOST range) plus the named peers. A move:
#
#   docker compose -f docker/compose.yaml exec crane ./crane move --to 0.6 --in 7
#
# or `./crane move --to 0.6 --in 7` from another host on the same ROS_DOMAIN_ID that names
# this one in its ROS_STATIC_PEERS (and is named in ours). From a process of this host
# outside the container it did not work here: Fast DDS takes the two for one host (same
# addresses) and wants shared memory, which the container shares neither (its own /dev/shm)
# nor as the same user; use exec. `exec crane ./crane status` is the healthcheck.
# docker/test runs both services' commands and environment as written here (with podman).

x-crane: &crane
  build:
    context: ..
    dockerfile: docker/Dockerfile
    # args: {BASE: "debian:bookworm"}  # the PyPI-wheel path instead of ros:jazzy-ros-base
    # secrets: [ca_bundle]             # where TLS is intercepted; at the top level then:
    #   secrets: {ca_bundle: {file: /etc/ssl/certs/ca-certificates.crt}}
  image: crane
  network_mode: host
  restart: unless-stopped
  # PID 1 that reaps: up starts the nodes as processes of its own
  init: true
  # SIGTERM brakes the crane through the controller before the other nodes stop
  stop_grace_period: 30s
  volumes:
    - crane-config:/opt/crane/config   # starts as the image's config/; edit there
    - crane-out:/opt/crane/out         # out/up/<UTC start time>/: node logs, bag

services:
  crane:
    <<: *crane
    command: ["--hardware"]
    environment:
      ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
      ROS_STATIC_PEERS: ${ROS_STATIC_PEERS:-}
      CRANE_RECORD: "1"                  # each start's bag in out/up/<start>/bag
  crane-sim:
    <<: *crane
    profiles: [sim]                      # not beside crane: one node set a domain
    command: []
    environment:
      ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
      ROS_STATIC_PEERS: ${ROS_STATIC_PEERS:-}

volumes:
  crane-config:
  crane-out:
