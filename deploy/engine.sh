# Sourced by compose.sh and podman-setup.sh: which container engine this machine has.

# True when a Docker engine (not podman's Docker-compatible API) answers, whatever DOCKER_HOST says.
docker_engine_answers() {
    command -v docker >/dev/null 2>&1 || return 1
    local info
    info=$(env -u DOCKER_HOST docker info --format '{{.ServerVersion}} {{.OperatingSystem}}' 2>/dev/null) \
        || return 1
    [[ -n "$info" && "$info" != *podman* ]]
}
