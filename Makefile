# graspd: the few commands a newcomer needs. `make demo` and `make test` do all their own set-up.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# tch builds against the libtorch inside the venv's torch wheel.
export LIBTORCH_USE_PYTORCH := 1
export PATH := $(CURDIR)/$(VENV)/bin:$(PATH)
export GRASPD_BIN ?= $(CURDIR)/target/debug/graspd
CARGO ?= cargo

.PHONY: help venv build release proto demo test test-rust test-python lint fmt fuzz bench bench-ik bench-plan bench-plan-instructions bench-rpc bench-policy bench-load bench-overload soak train-policy rl-compare train-pick-policy grasp-data train-grasp-model clean deploy-up deploy-down deploy-test deploy-validate

help:
	@echo "make demo     start a server, query it, stop it"
	@echo "make test     every test: cargo tests, clippy, ruff, mypy, hadolint, pytest end to end"
	@echo "make build    debug build of the server (release: make release)"
	@echo "make proto    regenerate the Python stubs from proto/"
	@echo "make train-policy  retrain the GraspLift policy shipped in models/"
	@echo "make rl-compare    PPO vs SAC (with and without demonstrations) on graspd/Pick-v0"
	@echo "make train-pick-policy  train, evaluate and export the Pick-v0 policy into models/"
	@echo "make grasp-data    grasp-success labels from physics (training objects), resumable"
	@echo "make train-grasp-model  grasp-data, server features, a grasp-quality model in models/"
	@echo "make bench    benchmarks (bench-ik: IK protocol, bench-plan: PlanGrasps latency)"
	@echo "make fuzz     every fuzz target under libFuzzer, FUZZ_SECONDS each (nightly; else the corpus test)"
	@echo "make deploy-up     compose: 3 replicas behind HAProxy + Prometheus on 127.0.0.1 (deploy-down stops it)"
	@echo "make deploy-test   compose from nothing: balancing, shared robots, kill and rolling restart under load"
	@echo "make deploy-validate  Kubernetes manifests (offline schemas), compose and balancer checks"
	@echo "make bench-load    open-loop load (SolveIK, StepPolicy, PlanGrasps) on a loopback server"
	@echo "make bench-overload  PlanGrasps at 4x its sustained rate beside SolveIK (heavy_priority idle, normal)"
	@echo "make soak          10-minute soaks: steady SolveIK, then valid calls mixed with faults"

$(STAMP): client-py/requirements.txt client-py/pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q -r client-py/requirements.txt
	$(PY) -m pip install --disable-pip-version-check -q --no-deps -e client-py
	@touch $@

venv: $(STAMP)

# The smoke-test model, made into target/ so tests never rewrite a tracked file.
TESTDATA := target/testdata
$(TESTDATA)/affine.pt: models/testdata/make_testdata.py models/testdata/affine.toml $(STAMP)
	$(PY) models/testdata/make_testdata.py $(TESTDATA)

build: $(STAMP)
	$(CARGO) build --workspace --all-targets

release: $(STAMP)
	$(CARGO) build --release -p graspd

proto: $(STAMP)
	$(PY) -m graspd.protogen

demo: build
	$(PY) -m graspd.demo

test: test-rust test-python

test-rust: build $(TESTDATA)/affine.pt
	$(CARGO) fmt --all --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings
	$(CARGO) test --workspace

test-python: build lint $(TESTDATA)/affine.pt
	$(PY) -m pytest client-py/tests tests

lint: $(STAMP) deploy-validate
	$(VENV)/bin/ruff check client-py tests
	$(VENV)/bin/mypy --strict --config-file client-py/pyproject.toml client-py/src
	$(VENV)/bin/hadolint Dockerfile

fmt: $(STAMP)
	$(CARGO) fmt --all
	$(VENV)/bin/ruff check --fix client-py tests

# Fuzzing: the targets of fuzz/ (harnesses in server/fuzzing) under libFuzzer, FUZZ_SECONDS each,
# with an RSS limit and a per-input timeout; new inputs go to fuzz/target/corpus (the committed
# fuzz/corpus seeds it and stays as it is), crashes to fuzz/artifacts/<target>/, logs to
# fuzz/target/logs/. Ends with each target's executions, exec/s and peak RSS, and fails if any
# target crashed. Each run's executions are appended to $(FUZZ_LEDGER) (commit it), and the
# totals over every run recorded there are printed (python -m graspd.fuzz_ledger). cargo-fuzz
# needs a nightly toolchain: without one, the stable corpus test runs instead (what `make test`
# and CI run of the fuzzing).
FUZZ_SECONDS ?= 60
FUZZ_TARGETS ?= urdf perception sampler ik rpc_requests
FUZZ_SANITIZER ?= none
FUZZ_RSS_MB ?= 2048
FUZZ_TIMEOUT ?= 10
FUZZ_LEDGER := fuzz/executions.jsonl
fuzz: $(STAMP)
	@if ! rustup run nightly rustc --version >/dev/null 2>&1; then \
	  echo "make fuzz: no nightly toolchain, which cargo-fuzz needs; running the stable corpus"; \
	  echo "test instead (every target over fuzz/corpus and seeded mutations of it)"; \
	  $(CARGO) test -p graspd-fuzzing --test corpus; exit 0; \
	fi; \
	command -v cargo-fuzz >/dev/null || $(CARGO) install cargo-fuzz --locked; \
	mkdir -p fuzz/target/logs; failed=""; summary=""; \
	for t in $(FUZZ_TARGETS); do \
	  features=""; if [ $$t = rpc_requests ]; then features="--features rpc"; fi; \
	  mkdir -p fuzz/target/corpus/$$t; \
	  echo "fuzzing $$t for $(FUZZ_SECONDS) s (log: fuzz/target/logs/$$t.log)"; \
	  (cd fuzz && cargo +nightly fuzz run -s $(FUZZ_SANITIZER) $$features $$t \
	    target/corpus/$$t corpus/$$t -- -max_total_time=$(FUZZ_SECONDS) \
	    -rss_limit_mb=$(FUZZ_RSS_MB) -timeout=$(FUZZ_TIMEOUT) -print_final_stats=1) \
	    > fuzz/target/logs/$$t.log 2>&1 || failed="$$failed $$t"; \
	  row=$$($(PY) -m graspd.fuzz_ledger record --ledger $(FUZZ_LEDGER) --target $$t \
	    --log fuzz/target/logs/$$t.log) \
	    || row="$$t: no statistics in its log, not recorded in $(FUZZ_LEDGER)"; \
	  summary="$$summary$$row\n"; \
	done; \
	printf '%-14s %12s %10s %8s\n' target executions exec/s "RSS MB"; printf "$$summary"; \
	echo "over every run recorded in $(FUZZ_LEDGER):"; $(PY) -m graspd.fuzz_ledger totals --ledger $(FUZZ_LEDGER); \
	if [ -n "$$failed" ]; then \
	  echo "crashed or failed:$$failed (inputs in fuzz/artifacts/<target>/, logs in fuzz/target/logs/)"; \
	  exit 1; \
	fi

bench: bench-ik bench-rpc bench-plan

# The latency benches run twice: as served by default, then with `low_latency` (idle cores
# poll), which needs write access to /dev/cpu_dma_latency.
low_latency = if test -w /dev/cpu_dma_latency; then $(1) --low-latency; \
  else echo "skipped the --low-latency run: /dev/cpu_dma_latency is not writable (needs root)"; fi

# The IK protocol with its peers in the same run (ik-geo builds nlopt with the venv's cmake).
bench-ik: $(STAMP)
	@mkdir -p target
	IK_DUMP_PANDA=$(CURDIR)/target/ik_panda_targets.txt CMAKE_POLICY_VERSION_MINIMUM=3.5 \
	  $(CARGO) bench -p graspd-kinematics --features peers --bench ik_protocol
	$(PY) -m graspd.bench_ik_pybullet target/ik_panda_targets.txt

bench-plan: release
	$(PY) -m graspd.bench_plan
	$(call low_latency,$(PY) -m graspd.bench_plan --gpd-calls 0)

# PlanGrasps in instructions (callgrind), for comparing builds on a noisy machine; BINARIES
# names them (default: the release build).
BINARIES ?= $(CURDIR)/target/release/graspd
bench-plan-instructions: release
	$(PY) -m graspd.bench_plan_instructions $(foreach b,$(BINARIES),--binary $(b))

# SolveIK single vs batch, StepPolicy and StreamPolicy (1 kHz) over loopback, in-process server.
bench-rpc: $(STAMP) $(TESTDATA)/affine.pt
	$(CARGO) bench -p graspd --bench rpc
	$(call low_latency,$(CARGO) bench -p graspd --bench rpc --)

# Open-loop load (PROTOCOLS §5) on a release server on loopback, one RPC at a time: SolveIK (one
# target a call) and StepPolicy (one observation) in steps up to 20000 calls/s, PlanGrasps on
# full D435 frames in steps from 4 to 12 calls/s. A table and one JSON row per (RPC, step) each.
LOAD_PORT ?= 50071
LOAD_DURATION ?= 10
LOAD_PLAN_DURATION ?= 20
LOAD = target/release/graspd-load --target 127.0.0.1:$(LOAD_PORT) --server-pid $$server
bench-load: release
	@target/release/graspd serve --listen 127.0.0.1:$(LOAD_PORT) --metrics-listen off \
	  --models-dir models --robots-dir robots --log-level warn & server=$$!; \
	trap 'kill $$server; wait $$server || true' EXIT; \
	for _ in $$(seq 120); do \
	  target/release/graspd health --address http://127.0.0.1:$(LOAD_PORT) >/dev/null 2>&1 && break; \
	  sleep 0.5; \
	done; \
	$(LOAD) --mix ik=1 --rate-start 1000 --ramp 2 --steps 5000,10000,15000,20000 \
	  --duration $(LOAD_DURATION); \
	$(LOAD) --mix policy=1 --rate-start 1000 --ramp 2 --steps 5000,10000,15000,20000 \
	  --duration $(LOAD_DURATION); \
	$(LOAD) --mix plan=1 --steps 4,6,8,10,12 --duration $(LOAD_PLAN_DURATION) --settle 3 \
	  --max-in-flight 64 --timeout 5

# Overload (README "Limits and cancellation"): PlanGrasps at 4x what one server sustains with
# SolveIK beside it, a fresh release server a run, heavy_priority idle and normal interleaved.
bench-overload: release
	$(PY) -m graspd.bench_overload --rounds 2

# Soaks (README "Load testing"): SOAK_MINUTES minutes each on a fresh release server, steady
# SolveIK at half the peak rate, then valid calls mixed with malformed, oversized and
# disconnecting ones; each fails the target when one of its checks does.
SOAK_MINUTES ?= 10
soak: release
	$(PY) -m graspd.soak steady --minutes $(SOAK_MINUTES) --json-out target/soak-steady.json \
	  --log target/soak-steady-server.log
	$(PY) -m graspd.soak faults --minutes $(SOAK_MINUTES) --json-out target/soak-faults.json \
	  --log target/soak-faults-server.log

# Retrain the shipped GraspLift policy from scratch (SAC, ~5 min on 2 cores) and export it.
train-policy: $(STAMP)
	$(PY) -m graspd.rl.train --run runs/grasp_lift --export models

# graspd/Pick-v0, conditioned on a release server's PlanGrasps, noise on. RL_MINUTES of wall time
# a run (demonstrations included). rl-compare: PPO and SAC, with and without 200 demonstration
# episodes, each evaluated on 100 held-out episodes (700-999); the table lands in
# runs/rl-compare/compare.md. train-pick-policy: one run of PICK_ALGO, evaluated (700-999 and
# named, paired with open loop) and exported to models/pick_policy.{pt,toml}.
RL_MINUTES ?= 10
PICK_ALGO ?= ppo
rl-compare: release
	$(PY) -m graspd.rl.pick_train --compare --minutes $(RL_MINUTES) --demos 200 --noise \
	  --server-binary target/release/graspd --eval-objects 700-999 --eval-episodes 100 \
	  --run runs/rl-compare

train-pick-policy: release
	$(PY) -m graspd.rl.pick_train --algo $(PICK_ALGO) --minutes $(RL_MINUTES) --demos 200 \
	  --noise --server-binary target/release/graspd --run runs/pick --eval-episodes 200 \
	  --export models

bench-policy: release
	$(CARGO) bench -p graspd --bench rpc -- --models-dir $(CURDIR)/models --policy grasp_lift
	$(call low_latency,$(CARGO) bench -p graspd --bench rpc -- --models-dir $(CURDIR)/models --policy grasp_lift)
	$(PY) -m graspd.bench_policy --model grasp_lift
	$(call low_latency,$(PY) -m graspd.bench_policy --model grasp_lift)

# Grasp-success labels from physics on training objects only (graspd.train.grasp_data): SCENES
# scenes x up to 16 candidates, about 15 min for 200 on 2 workers; resumable (written scenes are
# skipped). The shipped models/grasp_quality was trained on SCENES=1588 (23 091 labels, about
# 3.3 labels/s on 2 workers).
# CUP_SCENES > 0 adds a second folder, runs/grasp_data_cups: scenes of seed 2 000 000 whose pool
# also holds 400 generated cups and mugs (graspd.sim.objects.cups).
SCENES ?= 200
CUP_SCENES ?= 0
CUP_DATA = $(if $(filter-out 0,$(CUP_SCENES)),runs/grasp_data_cups)
grasp-data: release
	GRASPD_BIN=$(CURDIR)/target/release/graspd $(PY) -m graspd.train grasp-data \
	  --out runs/grasp_data --scenes $(SCENES) --workers 2
	$(if $(CUP_DATA),GRASPD_BIN=$(CURDIR)/target/release/graspd $(PY) -m graspd.train grasp-data \
	  --out $(CUP_DATA) --scenes $(CUP_SCENES) --workers 2 --seed 2000000 --cups 400)

# A grasp-quality model: the labels above, the server's features of every labelled candidate
# (graspd.train.features, resumable), then training split by object and the export
# (graspd.train.grasp_model): models/grasp_quality.pt, .toml and .summary.json; TensorBoard logs
# in runs/grasp_model/tb.
train-grasp-model: grasp-data
	for data in runs/grasp_data $(CUP_DATA); do \
	  GRASPD_BIN=$(CURDIR)/target/release/graspd $(PY) -m graspd.train features \
	    --data $$data --workers 2 || exit 1; \
	done
	$(PY) -m graspd.train grasp-model --data runs/grasp_data $(CUP_DATA) --out models \
	  --name grasp_quality --tensorboard runs/grasp_model/tb

# The compose deployment (deploy/compose.yaml, deploy/README.md). Without a Docker engine,
# deploy/podman-setup.sh first installs podman and makes the base images; the graspd image then
# takes this release build (Dockerfile target runtime-prebuilt). VOLUMES=1 deploy-down also
# removes the robot store and Prometheus' data.
deploy-up: release
	deploy/compose.sh up

deploy-down:
	deploy/compose.sh down $(if $(VOLUMES),-v)

deploy-test: release $(STAMP)
	PYTHON=$(CURDIR)/$(PY) deploy/deploy-test.sh

# Offline: the Kubernetes manifests against the schemas kubernetes-validate ships, and the
# deployment's own rules (deploy/validate.py); the balancer and Prometheus Dockerfiles.
deploy-validate: $(STAMP)
	$(PY) deploy/validate.py
	$(VENV)/bin/hadolint deploy/haproxy/Dockerfile deploy/prometheus/Dockerfile

clean:
	$(CARGO) clean
	rm -rf $(VENV)
