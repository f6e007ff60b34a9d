# graspd container image.
#   builder:          installs torch 2.13.0 (the libtorch tch 0.26 links against) and builds the
#                     release binary with libtorch's libraries collected next to it;
#   runtime:          (the default target) the binary, only the shared libraries it links,
#                     models/ and robots/, non-root;
#   runtime-prebuilt: the same runtime from a release binary built outside the image, with its
#                     libraries collected by deploy/collect-prebuilt.sh into deploy/.prebuilt/
#                     (no torch download, no cargo build inside the image).
# Build: docker build -t graspd .   (or: podman build -t graspd .)
#        deploy/collect-prebuilt.sh && docker build --target runtime-prebuilt -t graspd .
# Runs with a read-only root filesystem: only /tmp (a tmpfs) and the robot store are written.

ARG RUST_IMAGE=rust:1.95-bookworm
ARG RUNTIME_IMAGE=debian:bookworm-slim

FROM ${RUST_IMAGE} AS builder
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3-venv \
 && rm -rf /var/lib/apt/lists/*
# Extra pip flags, e.g. an index that serves CPU-only torch wheels for a smaller image.
ARG PIP_EXTRA_ARGS=""
RUN python3 -m venv /opt/torch \
 && /opt/torch/bin/pip install --no-cache-dir ${PIP_EXTRA_ARGS} torch==2.13.0
ENV LIBTORCH_USE_PYTORCH=1 \
    PATH=/opt/torch/bin:${PATH}
WORKDIR /src
COPY Cargo.toml Cargo.lock clippy.toml ./
COPY .cargo ./.cargo
COPY proto ./proto
COPY server ./server
RUN cargo build --release --locked -p graspd
# The binary finds its libraries through its rpath $ORIGIN/../lib/graspd. Its debug line
# tables (about 260 MB) stay behind; symbol names stay in, for backtraces.
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
RUN mkdir -p /out/bin /out/lib/graspd \
 && objcopy --strip-debug target/release/graspd /out/bin/graspd \
 && ldd target/release/graspd \
    | awk '$2 == "=>" && $3 ~ /^\/opt\/torch\// { print $3 }' \
    | xargs -r -I{} cp -L {} /out/lib/graspd/ \
 && env -i /out/bin/graspd --version

FROM ${RUNTIME_IMAGE} AS runtime-base
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends libstdc++6 ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && groupadd --gid 10001 graspd \
 && useradd --uid 10001 --gid 10001 --no-create-home --home-dir /opt/graspd \
    --shell /usr/sbin/nologin graspd \
 && install -d -o 10001 -g 10001 -m 0750 /var/lib/graspd /var/lib/graspd/robots
WORKDIR /opt/graspd
COPY models ./models
COPY robots ./robots
ENV GRASPD_LISTEN=0.0.0.0:50051 \
    GRASPD_METRICS_LISTEN=0.0.0.0:9090 \
    GRASPD_MODELS_DIR=/opt/graspd/models \
    GRASPD_ROBOTS_DIR=/opt/graspd/robots \
    GRASPD_LOG_FORMAT=json
EXPOSE 50051 9090
# The planner service, not the whole server: it turns NOT_SERVING as soon as a drain starts.
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
  CMD ["graspd", "health", "--address", "http://127.0.0.1:50051", "--service", "graspd.v1.GraspPlanner"]
USER 10001:10001
ENTRYPOINT ["graspd"]
CMD ["serve"]

FROM runtime-base AS runtime-prebuilt
COPY deploy/.prebuilt/bin/graspd /usr/local/bin/graspd
COPY deploy/.prebuilt/lib/graspd /usr/local/lib/graspd
RUN ["graspd", "--version"]

FROM runtime-base AS runtime
COPY --from=builder /out/bin/graspd /usr/local/bin/graspd
COPY --from=builder /out/lib/graspd /usr/local/lib/graspd
