"""Soaks (PROTOCOLS §5): a release server held under a steady open-loop mix for minutes by
``graspd-load``, then checked for what must not happen over time.

- ``steady``: one mix (default SolveIK at 7 500 calls/s, half the single-server peak) for
  ``--minutes``; every call must succeed, the server's resident memory may grow at most 5 % after
  the first minute (the warm-up) and each RPC's p99 may drift at most 20 % from the first minute
  after warm-up to the last.
- ``faults``: valid calls of every RPC mixed with malformed requests, requests past the limits
  and clients that close their connection mid-PlanGrasps; the server must never panic, never
  answer ``INTERNAL`` or ``UNKNOWN``, never accept a malformed or oversized request, lose no call
  (``UNFINISHED``) and keep its memory within 5 %.

Each minute is one step of ``graspd-load`` (``--step-seconds``, default 60), so every row is one
minute of one kind of call. The load generator is the ``graspd-load`` beside the server binary.
``python -m graspd.soak steady|faults [--minutes 10] [--rate R] [--mix M] [--json-out F]``
(``make soak``). The exit status is 0 when every check passed.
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

__all__ = ["MODES", "main", "summarise"]

MODES: dict[str, dict[str, Any]] = {
    "steady": {"mix": "ik=1", "rate": 7500.0},
    "faults": {"mix": "ik=100,policy=100,plan=1,invalid=20,oversized=1,disconnect=1",
               "rate": 1000.0},
}
"""Each mode's default mix and offered rate (calls per second, all kinds together)."""

RPCS = ("SolveIK", "PlanGrasps", "StepPolicy")
"""Rows of real calls; the others (``invalid``, ``oversized``, ``disconnect``) are faults."""

SERVER_FAULTS = ("INTERNAL", "UNKNOWN", "UNFINISHED")
"""Classes no call may end in, in either mode: a server bug, or a call lost."""

REFUSALS = {
    "invalid": {"INVALID_ARGUMENT", "NOT_FOUND", "RESOURCE_EXHAUSTED"},
    "oversized": {"RESOURCE_EXHAUSTED", "OUT_OF_RANGE"},
}
"""The answers each fault kind may get; ``OK`` is never one of them. A malformed PlanGrasps may
also be shed (``RESOURCE_EXHAUSTED``) before it is read, when the heavy-call limit is reached."""

MAX_IN_FLIGHT = 1024
"""Calls the load generator keeps in flight at most (the server's default ``concurrency_limit``):
a call due past it is not sent and counts as an error (``IN_FLIGHT_CAP``), so the cap must hold
what a host stall of tens of milliseconds leaves in flight at the soak's rate."""

MAX_RSS_GROWTH = 0.05
MAX_P99_DRIFT = 0.20


def summarise(rows: Sequence[dict[str, Any]], log: str, mode: str) -> dict[str, Any]:
    """The checks of ``mode`` over ``graspd-load``'s rows (one a minute and kind of call) and the
    server's log; ``passed`` is true when every check holds, ``failures`` says which did not."""
    steps = sorted({int(r["step"]) for r in rows if r.get("phase") == "steady"})
    steady = [r for r in rows if r.get("phase") == "steady"]
    failures: list[str] = []
    if len(steps) < 3:
        failures.append(f"{len(steps)} steps: a soak needs a warm-up step and two more")
    kinds: dict[str, dict[str, Any]] = {}
    for row in steady:
        kind = kinds.setdefault(row["rpc"], {"calls": 0, "ok": 0, "errors": {}, "p99_ms": {}})
        kind["calls"] += int(row["calls"])
        kind["ok"] += int(row["ok"])
        for code, n in row.get("errors", {}).items():
            kind["errors"][code] = kind["errors"].get(code, 0) + int(n)
        kind["p99_ms"][int(row["step"])] = row.get("p99_ms")
    panics = log.count("panicked at")
    if panics:
        failures.append(f"the server panicked {panics} times")
    for name, kind in kinds.items():
        for code in SERVER_FAULTS:
            if kind["errors"].get(code):
                failures.append(f"{name}: {kind['errors'][code]} calls ended {code}")
        if name in REFUSALS:
            if kind["ok"]:
                failures.append(f"{name}: {kind['ok']} calls were answered OK")
            wrong = {c: n for c, n in kind["errors"].items() if c not in REFUSALS[name]}
            if wrong:
                failures.append(f"{name}: refused with {wrong}, not {sorted(REFUSALS[name])}")
        if mode == "steady" and name in RPCS and kind["errors"]:
            failures.append(f"{name}: errors {kind['errors']}")
    # A minute's memory is the lowest of graspd-load's readings every 250 ms (`rss_mb_min`):
    # what the server keeps. A single reading can catch a 60 MB request in flight; the lowest
    # of a minute's 240 does not. The level after warm-up is that of the first minute after it.
    def by_step(field: str) -> dict[int, float]:
        return {int(r["step"]): float(r[field]) for r in steady if r.get(field) is not None}

    floor, end, peak = by_step("rss_mb_min"), by_step("rss_mb_end"), by_step("rss_mb_max")
    rss_growth = None
    if len(floor) >= 3:
        after_warm_up = sorted(floor)[1]
        reference = floor[after_warm_up]
        rss_growth = max(v for s, v in floor.items() if s > after_warm_up) / reference - 1.0
        if rss_growth > MAX_RSS_GROWTH:
            failures.append(f"resident memory grew {100 * rss_growth:.1f} % after the warm-up "
                            f"(lowest reading {reference:.1f} MB in the minute after it)")
    else:
        failures.append("fewer than 3 minutes of resident memory readings (the server's pid)")
    drift: dict[str, float | None] = {}
    for name, kind in kinds.items():
        if name not in RPCS or len(steps) < 3:
            continue
        first, last = kind["p99_ms"].get(steps[1]), kind["p99_ms"].get(steps[-1])
        change = float(last) / float(first) - 1.0 if first and last else None
        drift[name] = change
        if mode == "steady" and (change is None or change > MAX_P99_DRIFT):
            failures.append(f"{name}: p99 drifted from {first} ms to {last} ms")
    return {
        "protocol": "soak",
        "mode": mode,
        "minutes": len(steps),
        "mix": steady[0]["mix"] if steady else None,
        "offered_rps": steady[0]["offered_rps"] if steady else None,
        "kinds": kinds,
        "panics": panics,
        "rss_mb_by_minute": [end[s] for s in sorted(end)],
        "rss_floor_mb_by_minute": [floor[s] for s in sorted(floor)],
        "rss_peak_mb_by_minute": [peak[s] for s in sorted(peak)],
        "rss_growth": None if rss_growth is None else round(rss_growth, 4),
        "p99_drift": {k: None if v is None else round(v, 4) for k, v in drift.items()},
        "passed": not failures,
        "failures": failures,
    }


def run(mode: str, *, minutes: int, rate: float, mix: str, binary: Path, log_path: Path,
        step_seconds: float = 60.0) -> dict[str, Any]:
    """One soak on a fresh server started from ``binary``, loaded by the ``graspd-load`` beside
    it; the summary of :func:`summarise`."""
    load = load_generator(binary)
    with ServerProcess(binary=binary, args=["--log-level", "warn"],
                       log_path=log_path) as server:
        assert server.process is not None
        command = [str(load), "--target", server.address, "--server-pid",
                   str(server.process.pid), "--mix", mix, "--steps",
                   ",".join([str(rate)] * minutes), "--duration", str(step_seconds),
                   "--timeout", "10", "--max-in-flight", str(MAX_IN_FLIGHT), "--quiet"]
        sys.stderr.write(f"soak {mode}: {' '.join(command)}\n")
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        sys.stderr.write(done.stderr)
        if done.returncode != 0:
            raise RuntimeError(f"graspd-load exited with {done.returncode}")
        rows = [json.loads(line) for line in done.stdout.splitlines() if line.strip()]
        alive = server.process.poll() is None
    summary = summarise(rows, log_path.read_text(errors="replace"), mode)
    if not alive:
        summary["passed"] = False
        summary["failures"].append("the server exited during the soak")
    summary["rows"] = rows
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m graspd.soak", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mode", choices=sorted(MODES))
    parser.add_argument("--minutes", type=int, default=10,
                        help="minutes of load, the first one the warm-up (default 10)")
    parser.add_argument("--rate", type=float, default=None, help="calls/s (default: the mode's)")
    parser.add_argument("--mix", default=None, help="graspd-load --mix (default: the mode's)")
    parser.add_argument("--step-seconds", type=float, default=60.0,
                        help="seconds a step lasts (default 60: a step is a minute)")
    parser.add_argument("--server-binary", type=Path,
                        default=REPO_ROOT / "target" / "release" / "graspd",
                        help="the server (default: the release build); graspd-load beside it")
    parser.add_argument("--log", type=Path, default=Path("target/soak-server.log"),
                        help="the server's log (default target/soak-server.log)")
    parser.add_argument("--json-out", type=Path, default=None,
                        help="also write the summary and every row here")
    args = parser.parse_args(argv)
    if args.minutes < 3:
        parser.error("--minutes must be at least 3 (a warm-up minute and two to compare)")
    defaults = MODES[args.mode]
    args.log.parent.mkdir(parents=True, exist_ok=True)
    summary = run(args.mode, minutes=args.minutes, rate=args.rate or defaults["rate"],
                  mix=args.mix or defaults["mix"], binary=args.server_binary, log_path=args.log,
                  step_seconds=args.step_seconds)
    if args.json_out:
        args.json_out.write_text(json.dumps(summary, indent=2) + "\n")
    shown = {k: v for k, v in summary.items() if k != "rows"}
    sys.stdout.write(json.dumps(shown) + "\n")
    return 0 if summary["passed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
