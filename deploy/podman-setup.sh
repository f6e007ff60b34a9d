#!/usr/bin/env bash
# Makes a Debian machine without a Docker engine able to build and run the deployment:
#   1. podman, runc, docker-compose (and debootstrap) from Debian's packages;
#   2. /etc/containers/containers.conf: runc, and ulimits the sandbox can grant;
#   3. the local base images every FROM names (no image registry is reachable): a Debian
#      bookworm minbase rootfs, trusting the host's extra CA certificates, imported as
#      debian:bookworm-slim;
#   4. podman's Docker-compatible API socket, which docker-compose talks to.
# Idempotent: each step is skipped when already done. A machine whose Docker engine answers is
# left alone. Prints `DOCKER_HOST=...` as its last line when podman serves the API.
set -euo pipefail

SOCKET_PATH=${PODMAN_SOCKET:-/run/podman/podman.sock}
BASE_IMAGE=${BASE_IMAGE:-debian:bookworm-slim}
SUITE=bookworm
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
CONF=/etc/containers/containers.conf

log() { printf 'podman-setup: %s\n' "$*" >&2; }

source "$(dirname "$0")/engine.sh"

if docker_engine_answers; then
    log "a Docker engine answers: nothing to set up"
    exit 0
fi

if [[ $(id -u) -ne 0 ]]; then
    log "needs root (apt-get, /etc/containers, the API socket)"
    exit 1
fi

# 1. Packages.
missing=()
for pkg in podman runc docker-compose debootstrap; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed' \
        || missing+=("$pkg")
done
if ((${#missing[@]})); then
    log "installing ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# 2. Engine settings. Hard rlimits cannot be raised here, so the defaults podman asks for
#    fail; crun refuses a hybrid cgroup layout, runc works and enforces the limits.
if ! grep -qs '^runtime = "runc"' "$CONF" || ! grep -qs 'nproc=32768:32768' "$CONF"; then
    mkdir -p "$(dirname "$CONF")"
    if [[ -s "$CONF" && ! -e "$CONF.orig" ]]; then
        cp "$CONF" "$CONF.orig"
    fi
    cat >"$CONF" <<'EOF'
# Written by graspd's deploy/podman-setup.sh.
[containers]
default_ulimits = ["nofile=20000:20000", "nproc=32768:32768"]

[engine]
runtime = "runc"
EOF
    log "wrote $CONF"
fi

# 3. Base images.
make_base_image() {
    local work rootfs
    work=$(mktemp -d /var/tmp/graspd-base.XXXXXX)
    rootfs=$work/rootfs
    trap 'rm -rf "$work"' RETURN
    log "making $BASE_IMAGE from a $SUITE minbase rootfs (about half a minute)"
    debootstrap --variant=minbase --include=ca-certificates "$SUITE" "$rootfs" "$MIRROR" \
        >"$work/debootstrap.log" 2>&1 || {
        tail -20 "$work/debootstrap.log" >&2
        return 1
    }
    # The same extra CA certificates the host trusts, so HTTPS from RUN steps verifies.
    if compgen -G '/usr/local/share/ca-certificates/*.crt' >/dev/null; then
        cp /usr/local/share/ca-certificates/*.crt "$rootfs/usr/local/share/ca-certificates/"
    fi
    chroot "$rootfs" update-ca-certificates >/dev/null 2>&1
    rm -f "$rootfs/etc/apt/sources.list"
    cat >"$rootfs/etc/apt/sources.list.d/debian.sources" <<EOF
Types: deb
URIs: $MIRROR
Suites: $SUITE $SUITE-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: ${MIRROR%/debian}/debian-security
Suites: $SUITE-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
    # What the real slim image leaves out: documentation, manuals, locales, package lists.
    cat >"$rootfs/etc/dpkg/dpkg.cfg.d/slim" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/info/*
path-exclude /usr/share/locale/*
path-include /usr/share/locale/locale.alias
EOF
    printf 'APT::Install-Recommends "false";\n' >"$rootfs/etc/apt/apt.conf.d/no-recommends"
    find "$rootfs/usr/share/doc" -mindepth 1 -not -name copyright -not -type d -delete
    find "$rootfs/usr/share/locale" -mindepth 1 -maxdepth 1 -not -name locale.alias \
        -exec rm -rf {} +
    rm -rf "$rootfs"/usr/share/{man,info}/* "$rootfs"/var/lib/apt/lists/* \
        "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/cache/apt/*.bin \
        "$rootfs"/var/log/*.log "$rootfs"/tmp/*
    local bundle=/etc/ssl/certs/ca-certificates.crt
    tar -C "$rootfs" --numeric-owner -c . | podman import \
        --change 'CMD ["bash"]' \
        --change "ENV SSL_CERT_FILE=$bundle PIP_CERT=$bundle REQUESTS_CA_BUNDLE=$bundle CARGO_HTTP_CAINFO=$bundle" \
        --change 'LABEL org.opencontainers.image.description="Debian bookworm minbase, a local stand-in for debian:bookworm-slim"' \
        - "$BASE_IMAGE" >/dev/null 2>&1
    log "made $BASE_IMAGE ($(podman image inspect --format '{{.Size}}' "$BASE_IMAGE") bytes)"
}
if ! podman image exists "$BASE_IMAGE"; then
    make_base_image
fi

# 4. The Docker-compatible API for docker-compose (no systemd here to socket-activate it).
api_answers() { curl -fsS --max-time 2 --unix-socket "$SOCKET_PATH" http://d/_ping >/dev/null 2>&1; }
if ! api_answers; then
    mkdir -p "$(dirname "$SOCKET_PATH")"
    rm -f "$SOCKET_PATH"
    log "starting podman system service on $SOCKET_PATH"
    setsid nohup podman system service --time=0 "unix://$SOCKET_PATH" \
        >/var/log/podman-service.log 2>&1 </dev/null &
    for _ in $(seq 50); do
        api_answers && break
        sleep 0.2
    done
    api_answers || {
        log "the API socket did not answer; see /var/log/podman-service.log"
        exit 1
    }
fi
echo "DOCKER_HOST=unix://$SOCKET_PATH"
