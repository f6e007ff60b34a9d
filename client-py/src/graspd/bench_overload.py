"""Overload (PROTOCOLS §5): PlanGrasps offered at several times the rate one server sustains,
with SolveIK beside it, on a fresh release server for each run; the light calls must keep their
latency and every refused plan must be answered at once.

Each run starts a server with one ``--heavy-priority`` (``idle``, the default, and ``normal``,
interleaved over ``--rounds``), then runs two ``graspd-load`` processes at once for
``--seconds``: PlanGrasps at ``--plan-rate`` (default 48/s, 4× the 12/s at which ``make
bench-load`` served every plan on a 2-core machine) on two connections, and SolveIK at
``--ik-rate`` (default 500/s) on one. One JSON row a run: SolveIK's p50/p99/p999 and errors, the
plans served and refused, and how fast the refusals came back. The targets: SolveIK p99 ≤ 5 ms,
refusals ≤ 10 ms at p99; ``met`` says whether the run held both.

``python -m graspd.bench_overload [--rounds 2] [--seconds 20]`` (``make bench-overload``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from graspd.process import REPO_ROOT, ServerProcess, load_generator

__all__ = ["IK_P99_MS", "REFUSAL_P99_MS", "main", "summarise"]

IK_P99_MS = 5.0
"""SolveIK's p99 while the plans overload the server, at most."""

REFUSAL_P99_MS = 10.0
"""How fast a refused plan is answered (p99), at most."""


def _steady(rows: Sequence[dict[str, Any]], rpc: str) -> dict[str, Any]:
    steady = [r for r in rows if r.get("phase") == "steady" and r.get("rpc") == rpc]
    if len(steady) != 1:
        raise ValueError(f"expected one steady {rpc} row, got {len(steady)}")
    return steady[0]


def summarise(priority: str, round_: int, plan_rows: Sequence[dict[str, Any]],
              ik_rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One run's row from the two generators' rows."""
    plan, ik = _steady(plan_rows, "PlanGrasps"), _steady(ik_rows, "SolveIK")
    plan_errors = dict(plan.get("errors", {}))
    refused = int(plan_errors.pop("RESOURCE_EXHAUSTED", 0))
    refusal_p99 = plan.get("error_p99_ms") if refused else None
    ik_errors = dict(ik.get("errors", {}))
    met = (not ik_errors and not plan_errors and ik["p99_ms"] is not None
           and ik["p99_ms"] <= IK_P99_MS
           and (refusal_p99 is None or refusal_p99 <= REFUSAL_P99_MS))
    return {
        "protocol": "overload",
        "heavy_priority": priority,
        "round": round_,
        "plan_offered_rps": plan["offered_rps"],
        "plan_served_rps": round(int(plan["ok"]) / float(plan["duration_s"]), 2),
        "plan_p50_ms": plan["p50_ms"],
        "plan_refused": refused,
        "refusal_p50_ms": plan.get("error_p50_ms") if refused else None,
        "refusal_p99_ms": refusal_p99,
        "plan_other_errors": plan_errors,
        "ik_offered_rps": ik["offered_rps"],
        "ik_p50_ms": ik["p50_ms"],
        "ik_p99_ms": ik["p99_ms"],
        "ik_p999_ms": ik["p999_ms"],
        "ik_errors": ik_errors,
        "met": met,
    }


def _rows(text: str) -> list[dict[str, Any]]:
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def run(priority: str, round_: int, *, binary: Path, plan_rate: float, ik_rate: float,
        seconds: float) -> dict[str, Any]:
    """One run on a fresh server with ``--heavy-priority priority``."""
    load = load_generator(binary)
    log = REPO_ROOT / "target" / f"overload-{priority}-{round_}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with ServerProcess(binary=binary, log_path=log,
                       args=["--log-level", "warn", "--heavy-priority", priority]) as server:
        common = [str(load), "--target", server.address, "--duration", str(seconds), "--quiet"]
        plans = subprocess.Popen(
            [*common, "--mix", "plan=1", "--rate", str(plan_rate), "--timeout", "5",
             "--connections", "2"], stdout=subprocess.PIPE, text=True)
        ik = subprocess.run([*common, "--mix", "ik=1", "--rate", str(ik_rate),
                             "--connections", "1"], capture_output=True, text=True, check=False)
        plan_out, _ = plans.communicate()
        if plans.returncode != 0 or ik.returncode != 0:
            raise RuntimeError(f"graspd-load exited with {plans.returncode} / {ik.returncode}: "
                               f"{ik.stderr}")
    return summarise(priority, round_, _rows(plan_out), _rows(ik.stdout))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m graspd.bench_overload", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--plan-rate", type=float, default=48.0)
    parser.add_argument("--ik-rate", type=float, default=500.0)
    parser.add_argument("--priorities", default="idle,normal",
                        help="--heavy-priority values, run in turn each round")
    parser.add_argument("--server-binary", type=Path,
                        default=REPO_ROOT / "target" / "release" / "graspd")
    args = parser.parse_args(argv)
    for round_ in range(1, args.rounds + 1):
        for priority in args.priorities.split(","):
            row = run(priority, round_, binary=args.server_binary, plan_rate=args.plan_rate,
                      ik_rate=args.ik_rate, seconds=args.seconds)
            sys.stdout.write(json.dumps(row) + "\n")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
