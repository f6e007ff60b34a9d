# The gRPC load balancer of the compose deployment: Debian's HAProxy with haproxy.cfg.
ARG BASE_IMAGE=debian:bookworm-slim
FROM ${BASE_IMAGE}
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends haproxy \
 && rm -rf /var/lib/apt/lists/*
COPY haproxy.cfg /etc/haproxy/haproxy.cfg
ENV GRASPD_BACKEND=graspd:50051 \
    GRASPD_SERVER_SLOTS=10 \
    GRASPD_BALANCE=roundrobin
EXPOSE 50051 8404
# The package's system user (its uid is given at install time).
# hadolint ignore=DL3066
USER haproxy
# SIGUSR1: stop accepting, let calls in flight finish (at most hard-stop-after), then exit.
STOPSIGNAL SIGUSR1
ENTRYPOINT ["haproxy", "-db", "-f", "/etc/haproxy/haproxy.cfg"]
