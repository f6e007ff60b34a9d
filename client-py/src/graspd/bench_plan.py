"""PlanGrasps latency (PROTOCOLS §3): full simulated D435 frames of clutter (noise and invalid
pixels included) sent as a packed float32 cloud and as a uint16 depth image; 10 warm-up calls,
then 100 measured; client-side p50/p99 and the server's per-stage p50, for the analytic ranking
and, when the server has a grasp-quality model (``--models-dir``, default ``models/``), the
learned one (its rows add the "features" and "learned" stages and how many candidates the model
scored a call). GPD runs on the same frame as the peer row when ``GPD_DETECT`` (and
``GPD_CONFIG``) name a build of it.

``python -m graspd.bench_plan [--calls 100] [--warmup 10] [--seed 7] [--rankings analytic,learned]``
(``make bench-plan``).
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


LEARNED_FRONT = 256
"""Candidates the server's learned ranking scores at most (``graspd_grasp::LEARNED_FRONT``)."""


def _measure(client: Client, kwargs: dict[str, Any], calls: int,
             warmup: int) -> tuple[list[float], dict[str, float], int]:
    for _ in range(warmup):
        client.plan_grasps(**kwargs)
    latencies: list[float] = []
    stages: dict[str, list[float]] = {}
    scored: list[int] = []
    for _ in range(calls):
        start = time.perf_counter()
        result = client.plan_grasps(**kwargs)
        latencies.append((time.perf_counter() - start) * 1e3)
        for stage, ms in result.timings_ms.items():
            stages.setdefault(stage, []).append(ms)
        scored.append(min(result.counts["candidates"], LEARNED_FRONT))
    return (latencies, {k: round(_percentile(v, 50), 3) for k, v in stages.items()},
            int(np.median(scored)) if scored else 0)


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
    parser.add_argument("--rankings", default="analytic,learned",
                        help="comma-separated rankings to measure (learned: when a grasp model "
                             "is loaded)")
    parser.add_argument("--models-dir", type=Path, default=None,
                        help="the server's models folder (default: models/)")
    parser.add_argument("--front-samples", type=int, default=2000,
                        help="with a grasp model: one more learned row on the depth frame with "
                             "this candidate draw, so that the model scores a full front of "
                             f"{LEARNED_FRONT} (0: no such row)")
    args = parser.parse_args(argv)
    rankings = [r for r in args.rankings.split(",") if r]

    frame = simulate_frame(seed=args.seed, objects="700-999", clutter=5, rgb=False)
    points = frame.deproject()
    k = frame.intrinsics
    forms: dict[str, dict[str, Any]] = {
        "cloud": {"points": points},
        "depth": {"depth": frame.depth_mm, "intrinsics": (k.fx, k.fy, k.cx, k.cy)},
    }
    rows: list[dict[str, Any]] = []
    server_args = ["--low-latency"] if args.low_latency else []
    skipped: list[str] = []
    with (ServerProcess(binary=args.binary, args=server_args,
                        models_dir=args.models_dir) as server,
          server.client(timeout=60) as client):
        grasp_models = [m.name for m in client.list_models() if m.kind == "grasp_quality"]
        if "learned" in rankings and not grasp_models:
            rankings.remove("learned")
            skipped.append("learned (the server has no grasp-quality model)")
        for ranking in rankings:
            for name, form in forms.items():
                kwargs = {**form, "world_from_camera": frame.world_from_camera,
                          "workspace": WORKSPACE, "max_grasps": 10, "seed": args.seed,
                          "ranking": ranking}
                latencies, stages, scored = _measure(client, kwargs, args.calls, args.warmup)
                count = int(points.shape[0]) if name == "cloud" else int(frame.depth_mm.size)
                row: dict[str, Any] = {
                    "protocol": "plan", "planner": "graspd", "ranking": ranking, "input": name,
                    "points": count, "calls": args.calls,
                    "p50_ms": round(_percentile(latencies, 50), 3),
                    "p99_ms": round(_percentile(latencies, 99), 3), "stages": stages,
                    "low_latency": args.low_latency}
                if ranking == "learned":
                    row["grasp_model"] = grasp_models[0]
                    row["scored_candidates"] = scored
                rows.append(row)
        if "learned" in rankings and args.front_samples:
            kwargs = {**forms["depth"], "world_from_camera": frame.world_from_camera,
                      "workspace": WORKSPACE, "max_grasps": 10, "seed": args.seed,
                      "ranking": "learned", "num_samples": args.front_samples}
            latencies, stages, scored = _measure(client, kwargs, args.calls, args.warmup)
            rows.append({"protocol": "plan", "planner": "graspd", "ranking": "learned",
                         "input": "depth", "points": int(frame.depth_mm.size),
                         "num_samples": args.front_samples, "calls": args.calls,
                         "p50_ms": round(_percentile(latencies, 50), 3),
                         "p99_ms": round(_percentile(latencies, 99), 3), "stages": stages,
                         "low_latency": args.low_latency, "grasp_model": grasp_models[0],
                         "scored_candidates": scored})
    gpd = _gpd_row(points, args.gpd_calls)
    if gpd:
        rows.append(gpd)
    _out(f"{'planner':<8} {'ranking':<9} {'input':<6} {'points':>8} {'calls':>6} {'p50 ms':>8} "
         f"{'p99 ms':>8}")
    for row in rows:
        _out(f"{row['planner']:<8} {row.get('ranking', ''):<9} {row['input']:<6} "
             f"{row['points']:>8} {row['calls']:>6} {row['p50_ms']:>8.2f} {row['p99_ms']:>8.2f}")
        if row["stages"]:
            _out("         " + "  ".join(f"{k} {v:.2f}" for k, v in row["stages"].items()))
    for what in skipped:
        _out(f"(skipped: {what})")
    if not gpd and args.gpd_calls:
        _out("(no GPD row: set GPD_DETECT and GPD_CONFIG to a GPD build to add the peer)")
    for row in rows:
        _out(json.dumps(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
