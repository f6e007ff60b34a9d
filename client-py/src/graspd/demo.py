"""``make demo``: starts a local server, talks to it, prints what it got, and stops it."""

from __future__ import annotations

import sys

from graspd.process import ServerProcess


def _print(text: str = "") -> None:
    sys.stdout.write(text + "\n")


def main() -> int:
    with ServerProcess() as server, server.client() as client:
        _print(f"graspd running at {server.address} (metrics: {server.metrics_url})")
        _print(f"health: {client.health()}")
        _print("services (server reflection):")
        for name, methods in sorted(client.services().items()):
            _print(f"  {name}: {', '.join(methods)}")
        _print("robots:")
        for robot in client.list_robots():
            _print(f"  {robot.name}: {robot.dof} DoF, {robot.base_link} -> {robot.tip_link}, "
                   f"analytic IK: {'yes' if robot.analytic_ik else 'no'}")
        models = client.list_models()
        _print(f"models: {', '.join(m.name for m in models) or '(none loaded)'}")
    _print("server stopped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
