# Prometheus of the compose deployment: Debian's package with prometheus.yml, data in /prometheus.
ARG BASE_IMAGE=debian:bookworm-slim
FROM ${BASE_IMAGE}
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends prometheus \
 && rm -rf /var/lib/apt/lists/* \
 && install -d -o prometheus -g prometheus /prometheus
COPY prometheus.yml /etc/prometheus/prometheus.yml
EXPOSE 9090
# The package's system user (its uid is given at install time).
# hadolint ignore=DL3066
USER prometheus
ENTRYPOINT ["/usr/bin/prometheus", "--config.file=/etc/prometheus/prometheus.yml", \
            "--storage.tsdb.path=/prometheus", "--storage.tsdb.retention.time=7d", \
            "--web.listen-address=:9090", "--web.enable-lifecycle"]
