"""Server memory over many calls (issue: no growth per call, no peak kept after a large
request): a release server's RSS (``/proc/PID/status``) after a warm-up of mixed calls, after
``--calls`` more of the same mix (SolveIK, PlanGrasps on a simulated D435 frame, StepPolicy, and
clouds refused past ``max_cloud_points``), after one cloud at the point limit, and after a few
more calls, and its peak (``VmHWM``). One JSON row.

``python -m graspd.bench_memory [--calls 10000] [--warmup 1000]`` (Linux only).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import grpc
import numpy as np

from graspd.errors import GraspdError
from graspd.process import REPO_ROOT, ServerProcess
from graspd.sim.frames import simulate_frame

__all__ = ["main"]

LIMIT_POINTS = 1_400_000
"""The default ``max_cloud_points``."""


def _status_mb(pid: int, field: str) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no {field} for process {pid}")


def _rss_mb(pid: int) -> float:
    return _status_mb(pid, "VmRSS")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--calls", type=int, default=10_000)
    parser.add_argument("--warmup", type=int, default=1_000)
    parser.add_argument("--binary", type=Path, default=REPO_ROOT / "target" / "release" / "graspd")
    args = parser.parse_args(argv)
    frame = simulate_frame(seed=3, objects="700-999", clutter=4, rgb=False)
    rng = np.random.default_rng(0)
    at_limit = (rng.uniform(-0.3, 0.3, (LIMIT_POINTS, 3)) + np.array([0.0, 0.0, 0.8]))
    past_limit = np.zeros((LIMIT_POINTS + 600_000, 3), "<f4")
    with (ServerProcess(binary=args.binary) as server,
          server.client(timeout=120, max_message_bytes=128 << 20) as client):
        assert server.process is not None
        pid = server.process.pid
        pose = client.forward_kinematics("ur5e", np.full(6, 0.3))
        refused = 0

        def call(i: int) -> None:
            nonlocal refused
            j = i % 10
            try:
                if j < 6:
                    client.solve_ik("ur5e", pose)
                elif j < 8:
                    client.plan_grasps(**frame.plan_input())
                elif j == 8:
                    client.step_policy("grasp_lift", np.zeros(20))
                else:
                    client.plan_grasps(points=past_limit)
            except GraspdError as error:
                if error.code != grpc.StatusCode.RESOURCE_EXHAUSTED:
                    raise
                refused += 1

        start = _rss_mb(pid)
        for i in range(args.warmup):
            call(i)
        warm = _rss_mb(pid)
        for i in range(args.calls):
            call(i)
        after = _rss_mb(pid)
        client.plan_grasps(points=at_limit)
        after_large = _rss_mb(pid)
        for i in range(200):
            call(i)
        settled = _rss_mb(pid)
        peak = _status_mb(pid, "VmHWM")
    row = {"protocol": "memory", "calls": args.calls, "warmup": args.warmup,
           "refused": refused, "rss_mb_start": round(start, 1),
           "rss_mb_after_warmup": round(warm, 1), "rss_mb_after_calls": round(after, 1),
           "growth_pct": round(100 * (after - warm) / warm, 2),
           "rss_mb_after_limit_cloud": round(after_large, 1),
           "rss_mb_after_200_more": round(settled, 1), "rss_mb_peak": round(peak, 1)}
    sys.stdout.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
