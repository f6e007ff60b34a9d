#!/usr/bin/env bash
# Runs the compose deployment (deploy/compose.yaml) on Docker, or on podman where no Docker
# engine answers (deploy/podman-setup.sh prepares podman first).
#
#   deploy/compose.sh up        build the images, start everything (or apply a change, e.g.
#                               GRASPD_REPLICAS=5), wait until the balancer has every replica UP
#   deploy/compose.sh down      stop and remove the containers (-v: and the volumes)
#   deploy/compose.sh build     only build the images
#   deploy/compose.sh env       print the engine settings (ENGINE=, COMPOSE=, DOCKER_HOST=)
#   deploy/compose.sh ARGS...   any other compose command, e.g. `ps`, `logs balancer`
#
# Environment: GRASPD_PROJECT (compose project, graspd), GRASPD_REPLICAS (3), GRASPD_PORT
# (50051), GRASPD_BALANCER_STATS_PORT (8404), GRASPD_PROMETHEUS_PORT (9091), GRASPD_BUILD_TARGET
# (runtime-prebuilt on podman: the host's release binary; runtime on Docker: the full build),
# GRASPD_UP_TIMEOUT (seconds `up` waits for the replicas, 120), and the settings compose.yaml
# reads.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
project=${GRASPD_PROJECT:-graspd}
export GRASPD_REPLICAS=${GRASPD_REPLICAS:-3}
export GRASPD_PORT=${GRASPD_PORT:-50051}
export GRASPD_BALANCER_STATS_PORT=${GRASPD_BALANCER_STATS_PORT:-8404}
export GRASPD_PROMETHEUS_PORT=${GRASPD_PROMETHEUS_PORT:-9091}

log() { printf 'compose.sh: %s\n' "$*" >&2; }

source "$here/engine.sh"

if docker_engine_answers; then
    unset DOCKER_HOST
    engine=docker
    if docker compose version >/dev/null 2>&1; then
        compose_cmd=(docker compose)
    else
        compose_cmd=(docker-compose)
    fi
    export GRASPD_BUILD_TARGET=${GRASPD_BUILD_TARGET:-runtime}
else
    setup_out=$("$here/podman-setup.sh")
    export "${setup_out##*$'\n'}"
    engine=podman
    compose_cmd=(docker-compose)
    export GRASPD_BUILD_TARGET=${GRASPD_BUILD_TARGET:-runtime-prebuilt}
fi
compose=("${compose_cmd[@]}" -p "$project" -f "$here/compose.yaml")

build() {
    local t0=$SECONDS
    if [[ "$GRASPD_BUILD_TARGET" == runtime-prebuilt ]]; then
        "$here/collect-prebuilt.sh"
    fi
    local pull=()
    # podman writes OCI images by default, which have no HEALTHCHECK.
    [[ $engine == podman ]] && pull=(--pull=never --format docker)
    log "building graspd:latest (target $GRASPD_BUILD_TARGET)"
    "$engine" build "${pull[@]}" -q --target "$GRASPD_BUILD_TARGET" -t graspd:latest "$root" >/dev/null
    log "building graspd-balancer:latest and graspd-prometheus:latest"
    "$engine" build "${pull[@]}" -q -t graspd-balancer:latest "$here/haproxy" >/dev/null
    "$engine" build "${pull[@]}" -q -t graspd-prometheus:latest "$here/prometheus" >/dev/null
    log "images built in $((SECONDS - t0)) s"
}

# Replicas the balancer has UP, from its stats CSV (field 18 is the status).
replicas_up() {
    curl -fsS --max-time 2 "http://127.0.0.1:$GRASPD_BALANCER_STATS_PORT/;csv" 2>/dev/null \
        | awk -F, '$1 == "graspd" && $2 != "BACKEND" && $18 == "UP" { n++ } END { print n + 0 }'
}

wait_up() {
    local deadline=$((SECONDS + ${GRASPD_UP_TIMEOUT:-120})) up=0
    while ((SECONDS < deadline)); do
        up=$(replicas_up)
        ((up >= GRASPD_REPLICAS)) && return 0
        sleep 0.5
    done
    log "only $up of $GRASPD_REPLICAS replicas UP after ${GRASPD_UP_TIMEOUT:-120} s"
    "${compose[@]}" ps >&2 || true
    "${compose[@]}" logs --tail 20 >&2 || true
    return 1
}

case "${1:-}" in
up)
    shift
    build
    t0=$EPOCHREALTIME
    "${compose[@]}" up -d --no-build --remove-orphans "$@" 2>&1 | grep -v '^$' >&2
    wait_up
    elapsed_ms=$(((${EPOCHREALTIME/./} - ${t0/./}) / 1000))
    log "$GRASPD_REPLICAS replicas UP behind the balancer $((elapsed_ms / 1000)).$((elapsed_ms % 1000 / 100)) s after compose up"
    cat >&2 <<EOF
compose.sh: gRPC (balanced):   127.0.0.1:$GRASPD_PORT
compose.sh: balancer stats:    http://127.0.0.1:$GRASPD_BALANCER_STATS_PORT/  (Prometheus text at /metrics)
compose.sh: Prometheus:        http://127.0.0.1:$GRASPD_PROMETHEUS_PORT/
EOF
    ;;
down)
    shift
    "${compose[@]}" down --remove-orphans "$@" 2>&1 | grep -v '^$' >&2
    ;;
build)
    build
    ;;
env)
    echo "ENGINE=$engine"
    echo "COMPOSE=${compose[*]}"
    echo "DOCKER_HOST=${DOCKER_HOST:-}"
    echo "GRASPD_BUILD_TARGET=$GRASPD_BUILD_TARGET"
    ;;
wait)
    wait_up
    ;;
"")
    sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'
    exit 2
    ;;
*)
    exec "${compose[@]}" "$@"
    ;;
esac
