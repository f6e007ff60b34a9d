"""How fast a cancelled PlanGrasps stops using the CPU: a large cloud of random points (by
default 5 M, past the default ``max_cloud_points``, so the server is started with a raised
limit) sent with deadlines that pass while the server works on it; after each answer
(DEADLINE_EXCEEDED) the server's CPU time is sampled from ``/proc/PID/stat`` every 2 ms, and
the row reports how long after the answer it still rose.

``python -m graspd.bench_cancel [--points 5000000] [--deadlines 1000,3000]`` (Linux only).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from pathlib import Path

import grpc
import numpy as np

from graspd.process import REPO_ROOT, ServerProcess
from graspd.v1 import grasps_pb2

__all__ = ["main"]


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--points", type=int, default=5_000_000)
    parser.add_argument("--deadlines", default="1000,3000",
                        help="comma-separated client deadlines, milliseconds")
    parser.add_argument("--watch", type=float, default=1.5,
                        help="seconds of CPU sampling after each answer")
    parser.add_argument("--binary", type=Path, default=REPO_ROOT / "target" / "release" / "graspd")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    xyz = (rng.uniform(-0.3, 0.3, (args.points, 3)) + np.array([0.0, 0.0, 0.8])).astype("<f4")
    request = grasps_pb2.PlanGraspsRequest(point_cloud=grasps_pb2.PointCloud(xyz=xyz.tobytes()))
    server_args = ["--max-cloud-points", str(args.points)]
    with (ServerProcess(binary=args.binary, args=server_args) as server,
          server.client(max_message_bytes=2 * xyz.nbytes) as client):
        assert server.process is not None
        pid = server.process.pid
        for deadline_ms in [int(d) for d in args.deadlines.split(",") if d]:
            before = _cpu_seconds(pid)
            start = time.perf_counter()
            try:
                client.stub.PlanGrasps(request, timeout=deadline_ms / 1e3)
                code = "OK"
            except grpc.RpcError as error:
                code = error.code().name
            answered = time.perf_counter()
            samples = [(0.0, _cpu_seconds(pid))]
            while samples[-1][0] < args.watch:
                time.sleep(0.002)
                samples.append((time.perf_counter() - answered, _cpu_seconds(pid)))
            rose = [t for (_, a), (t, b) in itertools.pairwise(samples) if b > a]
            row = {"protocol": "cancel", "points": args.points, "deadline_ms": deadline_ms,
                   "code": code, "answered_ms": round((answered - start) * 1e3, 1),
                   "cpu_after_answer_ms": round(1e3 * (rose[-1] if rose else 0.0), 1),
                   "watched_ms": round(1e3 * args.watch),
                   "cpu_s": round(samples[-1][1] - before, 3),
                   "clock_tick_ms": round(1e3 / os.sysconf("SC_CLK_TCK"), 1)}
            sys.stdout.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
