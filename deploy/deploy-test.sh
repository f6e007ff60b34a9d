#!/usr/bin/env bash
# `make deploy-test`: the compose deployment from nothing to gone, with its checks
# (tests/test_deploy.py): images built (the base images and podman first, on a machine without
# a Docker engine), three replicas up behind the balancer, per-call balancing, the shared robot
# store, a replica killed under load, a rolling restart under load, then everything removed.
# Prints how long it took; measurements in target/deploy-test/summary.json.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
python=${PYTHON:-$root/.venv/bin/python}
start=$SECONDS
cd "$root"
# Installs and starts what compose needs when no Docker engine answers (idempotent).
deploy/compose.sh env >/dev/null
status=0
GRASPD_DEPLOY_TEST=1 "$python" -m pytest tests/test_deploy.py -v -p no:cacheprovider "$@" \
    || status=$?
elapsed=$((SECONDS - start))
echo "deploy-test: $((elapsed / 60)) min $((elapsed % 60)) s (summary: target/deploy-test/summary.json)"
exit "$status"
