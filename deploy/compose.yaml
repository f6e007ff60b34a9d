# graspd as a compose deployment: GRASPD_REPLICAS (3) replicas behind HAProxy, which balances
# every gRPC call on its own and health-checks the replicas over gRPC; Prometheus scrapes each
# replica's /metrics; registered robots live in one volume every replica shares.
#
#   make deploy-up / make deploy-down / make deploy-test     (deploy/compose.sh does the work)
#
# Published on 127.0.0.1 only: the balancer's gRPC port (GRASPD_PORT, 50051), its stats page
# (GRASPD_BALANCER_STATS_PORT, 8404) and Prometheus (GRASPD_PROMETHEUS_PORT, 9091).
# Every setting below that reads ${...} can be set in the environment or in deploy/.env.

x-hardened: &hardened
  read_only: true
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]
  tmpfs: ["/tmp:size=64m"]

services:
  graspd:
    <<: *hardened
    image: ${GRASPD_IMAGE:-graspd:latest}
    build:
      context: ..
      dockerfile: Dockerfile
      # runtime: the full build (torch download, cargo build in the image);
      # runtime-prebuilt: the host's release binary (deploy/collect-prebuilt.sh).
      target: ${GRASPD_BUILD_TARGET:-runtime}
    user: "10001:10001"
    environment:
      GRASPD_LISTEN: 0.0.0.0:50051
      GRASPD_METRICS_LISTEN: 0.0.0.0:9090
      GRASPD_LOG_FORMAT: json
      GRASPD_LOG: ${GRASPD_LOG:-info}
      GRASPD_DEVICE: ${GRASPD_DEVICE:-cpu}
      GRASPD_TORCH_THREADS: ${GRASPD_TORCH_THREADS:-1}
      GRASPD_CONCURRENCY_LIMIT: ${GRASPD_CONCURRENCY_LIMIT:-64}
      GRASPD_HEAVY_PRIORITY: ${GRASPD_HEAVY_PRIORITY:-idle}
      GRASPD_REQUEST_TIMEOUT_SECS: ${GRASPD_REQUEST_TIMEOUT_SECS:-30}
      # Less than stop_grace_period, so a drain ends before the engine kills the replica.
      GRASPD_SHUTDOWN_GRACE_SECS: ${GRASPD_SHUTDOWN_GRACE_SECS:-20}
      # Registered robots: read through on a miss, written on registration, shared by all.
      GRASPD_ROBOT_STORE: /var/lib/graspd/robots
    volumes:
      - robot-store:/var/lib/graspd/robots
    expose: ["50051", "9090"]
    pids_limit: 512
    stop_grace_period: 25s
    restart: on-failure
    deploy:
      replicas: ${GRASPD_REPLICAS:-3}
      resources:
        limits:
          cpus: "${GRASPD_CPUS:-1.0}"
          memory: ${GRASPD_MEMORY:-1g}

  balancer:
    <<: *hardened
    image: graspd-balancer:latest
    build:
      context: haproxy
      args:
        BASE_IMAGE: ${BASE_IMAGE:-debian:bookworm-slim}
    environment:
      GRASPD_BACKEND: graspd:50051
      GRASPD_SERVER_SLOTS: ${GRASPD_SERVER_SLOTS:-10}
      GRASPD_BALANCE: ${GRASPD_BALANCE:-roundrobin}
    ports:
      - "127.0.0.1:${GRASPD_PORT:-50051}:50051"
      - "127.0.0.1:${GRASPD_BALANCER_STATS_PORT:-8404}:8404"
    depends_on: [graspd]
    restart: on-failure
    deploy:
      resources:
        limits:
          cpus: "1.0"
          memory: 256m

  prometheus:
    <<: *hardened
    image: graspd-prometheus:latest
    build:
      context: prometheus
      args:
        BASE_IMAGE: ${BASE_IMAGE:-debian:bookworm-slim}
    volumes:
      - prometheus-data:/prometheus
    ports:
      - "127.0.0.1:${GRASPD_PROMETHEUS_PORT:-9091}:9090"
    depends_on: [graspd, balancer]
    restart: on-failure
    deploy:
      resources:
        limits:
          cpus: "0.5"
          memory: 512m

volumes:
  robot-store:
  prometheus-data:
