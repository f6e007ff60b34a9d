"""Policy serving from the Python client (PROTOCOLS §4): StepPolicy unary round trips, and a
StreamPolicy control loop paced at 1 kHz for 10 s, against a release server started here. A tick
is missed when its answer is back after the next tick is due; the loop keeps its schedule (it
does not re-phase after a late answer). Prints a table, then one JSON object per row.

``python -m graspd.bench_policy [--calls 2000] [--ticks 10000] [--model grasp_lift]``
(``make bench-policy`` runs it after the Rust client's rows).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from graspd.client import Client
from graspd.process import REPO_ROOT, ServerProcess

__all__ = ["main"]


def _out(text: str) -> None:
    sys.stdout.write(text + "\n")


def _p(values: list[float], q: float) -> float:
    return round(float(np.percentile(np.asarray(values), q)), 1)


def _stream(
    client: Client, model: str, obs: npt.NDArray[np.float32], ticks: int, period: float
) -> tuple[list[float], int]:
    """Round trips (µs) and missed ticks of one paced session."""
    sent: list[float] = []
    start = time.perf_counter() + 0.01

    def observations() -> Iterator[npt.NDArray[np.float32]]:
        for tick in range(ticks):
            due = start + tick * period
            while (left := due - time.perf_counter()) > 0:
                time.sleep(left)
            sent.append(time.perf_counter())
            yield obs

    latencies: list[float] = []
    missed = 0
    for sequence, _action in client.stream_policy(model, observations()):
        now = time.perf_counter()
        latencies.append((now - sent[sequence]) * 1e6)
        if now > start + (sequence + 1) * period:
            missed += 1
    return latencies, missed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="graspd.bench_policy", description=__doc__)
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--ticks", type=int, default=10_000)
    parser.add_argument("--model", default="grasp_lift")
    parser.add_argument("--binary", type=Path, default=REPO_ROOT / "target" / "release" / "graspd")
    parser.add_argument("--low-latency", action="store_true",
                        help="serve with the CPU latency limit held at 0 µs (needs root)")
    args = parser.parse_args(argv)

    rows: list[dict[str, Any]] = []
    server_args = ["--low-latency"] if args.low_latency else []
    with (ServerProcess(binary=args.binary, args=server_args) as server,
          server.client(timeout=10) as client):
        model = next((m for m in client.list_models() if m.name == args.model), None)
        if model is None:
            _out(f"no model named {args.model}")
            return 1
        obs = np.full(model.input_dim, 0.1, dtype=np.float32)
        for _ in range(200):
            client.step_policy(args.model, obs)
        latencies = []
        for _ in range(args.calls):
            start = time.perf_counter()
            client.step_policy(args.model, obs)
            latencies.append((time.perf_counter() - start) * 1e6)
        rows.append({"protocol": "policy", "rpc": "StepPolicy", "client": "python",
                     "model": args.model, "calls": args.calls, "p50_us": _p(latencies, 50),
                     "p99_us": _p(latencies, 99), "missed_ticks": 0})
        latencies, missed = _stream(client, args.model, obs, args.ticks, 1e-3)
        rows.append({"protocol": "policy", "rpc": "StreamPolicy", "client": "python",
                     "model": args.model, "calls": args.ticks, "p50_us": _p(latencies, 50),
                     "p99_us": _p(latencies, 99), "missed_ticks": missed})

    _out(f"{'round trip (Python client)':<36} {'p50 µs':>10} {'p99 µs':>10} {'missed':>8}")
    for row in rows:
        label = f"{row['rpc']}" + (" 1 kHz" if row["rpc"] == "StreamPolicy" else "")
        _out(f"{label:<36} {row['p50_us']:>10.1f} {row['p99_us']:>10.1f} {row['missed_ticks']:>8}")
    for row in rows:
        _out(json.dumps({**row, "low_latency": args.low_latency}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
