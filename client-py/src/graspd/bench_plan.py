"""PlanGrasps latency (PROTOCOLS §3): full simulated D435 frames of clutter (noise and invalid
pixels included) sent as a packed float32 cloud and as a uint16 depth image; 10 warm-up calls,
then 100 measured; client-side p50/p99 and the server's per-stage p50. GPD runs on the same
frame as the peer row when ``GPD_DETECT`` (and ``GPD_CONFIG``) name a build of it.

``python -m graspd.bench_plan [--calls 100] [--warmup 10] [--seed 7]`` (``make bench-plan``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from graspd.client import Client
from graspd.process import REPO_ROOT, ServerProcess
from graspd.sim.frames import simulate_frame

__all__ = ["main"]

WORKSPACE = [[-0.3, -0.3, -0.05], [0.3, 0.3, 0.35]]


def _out(text: str) -> None:
    sys.stdout.write(text + "\n")


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def _measure(client: Client, kwargs: dict[str, Any], calls: int,
             warmup: int) -> tuple[list[float], dict[str, float]]:
    for _ in range(warmup):
        client.plan_grasps(**kwargs)
    latencies: list[float] = []
    stages: dict[str, list[float]] = {}
    for _ in range(calls):
        start = time.perf_counter()
        result = client.plan_grasps(**kwargs)
        latencies.append((time.perf_counter() - start) * 1e3)
        for stage, ms in result.timings_ms.items():
            stages.setdefault(stage, []).append(ms)
    return latencies, {k: round(_percentile(v, 50), 3) for k, v in stages.items()}


def _gpd_row(points: npt.NDArray[np.float32], calls: int) -> dict[str, Any] | None:
    detect = os.environ.get("GPD_DETECT")
    config = os.environ.get("GPD_CONFIG")
    if not detect or not config or calls == 0:
        return None
    from graspd.cloud_io import import_open3d

    o3d = import_open3d()
    patterns = {"normals": "surface normals in", "candidates": "Candidate generation",
                "images": "Descriptor extraction", "classify": "Classification",
                "detect": "TOTAL"}
    with tempfile.TemporaryDirectory() as tmp:
        pcd = Path(tmp) / "frame.pcd"
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
        o3d.io.write_point_cloud(str(pcd), cloud)
        latencies: list[float] = []
        stages: dict[str, list[float]] = {}
        for _ in range(calls):
            start = time.perf_counter()
            run = subprocess.run([detect, config, str(pcd)], capture_output=True, text=True)
            latencies.append((time.perf_counter() - start) * 1e3)
            # detect_grasps exits 0 also when it found no candidate; it prints its stage times.
            selected = re.search(r"Selected the (\d+) best grasps", run.stdout)
            if run.returncode != 0 or not selected or selected[1] == "0":
                tail = (run.stdout + run.stderr)[-2000:]
                raise RuntimeError(f"GPD gave no grasp (exit {run.returncode}):\n{tail}")
            for stage, label in patterns.items():
                if found := re.search(rf"{label}:? ([\d.]+)s", run.stdout):
                    stages.setdefault(stage, []).append(float(found[1]) * 1e3)
    return {"protocol": "plan", "planner": "gpd", "input": "cloud", "points": len(points),
            "calls": calls, "p50_ms": round(_percentile(latencies, 50), 3),
            "p99_ms": round(_percentile(latencies, 99), 3),
            "stages": {k: round(_percentile(v, 50), 3) for k, v in stages.items()}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--calls", type=int, default=100)
    parser.add_argument("--warmup", type=int, default=10)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--gpd-calls", type=int, default=3)
    parser.add_argument("--binary", type=Path, default=REPO_ROOT / "target" / "release" / "graspd")
    parser.add_argument("--low-latency", action="store_true",
                        help="serve with the CPU latency limit held at 0 µs (needs root)")
    args = parser.parse_args(argv)

    frame = simulate_frame(seed=args.seed, objects="700-999", clutter=5, rgb=False)
    points = frame.deproject()
    k = frame.intrinsics
    forms: dict[str, dict[str, Any]] = {
        "cloud": {"points": points},
        "depth": {"depth": frame.depth_mm, "intrinsics": (k.fx, k.fy, k.cx, k.cy)},
    }
    rows: list[dict[str, Any]] = []
    server_args = ["--low-latency"] if args.low_latency else []
    with (ServerProcess(binary=args.binary, args=server_args) as server,
          server.client(timeout=60) as client):
        for name, form in forms.items():
            kwargs = {**form, "world_from_camera": frame.world_from_camera,
                      "workspace": WORKSPACE, "max_grasps": 10, "seed": args.seed}
            latencies, stages = _measure(client, kwargs, args.calls, args.warmup)
            count = int(points.shape[0]) if name == "cloud" else int(frame.depth_mm.size)
            rows.append({"protocol": "plan", "planner": "graspd", "input": name, "points": count,
                         "calls": args.calls, "p50_ms": round(_percentile(latencies, 50), 3),
                         "p99_ms": round(_percentile(latencies, 99), 3), "stages": stages,
                         "low_latency": args.low_latency})
    gpd = _gpd_row(points, args.gpd_calls)
    if gpd:
        rows.append(gpd)
    _out(f"{'planner':<8} {'input':<6} {'points':>8} {'calls':>6} {'p50 ms':>8} {'p99 ms':>8}")
    for row in rows:
        _out(f"{row['planner']:<8} {row['input']:<6} {row['points']:>8} {row['calls']:>6} "
             f"{row['p50_ms']:>8.2f} {row['p99_ms']:>8.2f}")
        if row["stages"]:
            _out("         " + "  ".join(f"{k} {v:.2f}" for k, v in row["stages"].items()))
    if not gpd and args.gpd_calls:
        _out("(no GPD row: set GPD_DETECT and GPD_CONFIG to a GPD build to add the peer)")
    for row in rows:
        _out(json.dumps(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
