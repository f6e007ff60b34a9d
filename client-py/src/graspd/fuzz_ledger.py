"""The fuzzing ledger: one JSON row per libFuzzer run (``fuzz/executions.jsonl``), so that the
executions each target has had add up across runs and machines.

``record`` reads one run's log: its final statistics (``-print_final_stats=1``) when the run
ended by itself, else its last status line (``#N ...``), and whether it found a crash. ``totals``
sums the ledger per target against a goal. ``make fuzz`` records every target it runs and prints
the totals.
"""

from __future__ import annotations

import argparse
import datetime
import json
import re
import subprocess
import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

__all__ = ["Run", "main", "parse_log", "totals"]

#: Executions a target should reach over all its runs.
GOAL = 10_000_000

_STAT = re.compile(r"^stat::(\w+):\s*(\d+)\s*$")
_STATUS = re.compile(r"^#(\d+)\s+\w+.*?exec/s: (\d+)(?:.*?rss: (\d+)Mb)?")
_CRASH = ("==ERROR:", "deadly signal", "libFuzzer: out-of-memory", "libFuzzer: timeout",
          "Test unit written to")


@dataclass(frozen=True)
class Run:
    """One run of one target, as its log tells it."""

    target: str
    executions: int
    exec_per_s: int
    peak_rss_mb: int | None
    #: The run printed its final statistics (it was not cut off).
    finished: bool
    #: It found a crash, a leak, a timeout or ran out of memory (a slow unit alone is none).
    crashed: bool


def parse_log(target: str, lines: Iterable[str]) -> Run:
    """The run of ``target`` whose libFuzzer output is ``lines``.

    Raises ``ValueError`` when the log holds neither final statistics nor a status line."""
    stats: dict[str, int] = {}
    last: tuple[int, int, int | None] | None = None
    crashed = False
    for line in lines:
        line = line.rstrip("\n")
        if m := _STAT.match(line):
            stats[m.group(1)] = int(m.group(2))
        elif m := _STATUS.match(line):
            last = (int(m.group(1)), int(m.group(2)), int(m.group(3)) if m.group(3) else None)
        if any(mark in line for mark in _CRASH) and "slow-unit-" not in line:
            crashed = True
    if "number_of_executed_units" in stats:
        return Run(target, stats["number_of_executed_units"], stats.get("average_exec_per_sec", 0),
                   stats.get("peak_rss_mb"), finished=True, crashed=crashed)
    if last is None:
        raise ValueError(f"{target}: the log has no libFuzzer statistics or status line")
    return Run(target, last[0], last[1], last[2], finished=False, crashed=crashed)


def totals(rows: Iterable[dict[str, object]]) -> dict[str, dict[str, int]]:
    """Per target: executions summed over its rows, runs, and runs that crashed."""
    out: dict[str, dict[str, int]] = {}
    for row in rows:
        t = out.setdefault(str(row["target"]), {"executions": 0, "runs": 0, "crashed": 0})
        executions = row["executions"]
        if not isinstance(executions, int):
            raise ValueError(f"row {row}: executions is not an integer")
        t["executions"] += executions
        t["runs"] += 1
        t["crashed"] += int(bool(row.get("crashed")))
    return out


def _commit() -> str | None:
    try:
        done = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return done.stdout.strip() or None


def _read(ledger: Path) -> list[dict[str, object]]:
    if not ledger.exists():
        return []
    with ledger.open() as f:
        return [json.loads(line) for line in f if line.strip()]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m graspd.fuzz_ledger", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="append one run's row, read from its log, and print it "
                                         "(target, executions, exec/s, peak RSS MB)")
    rec.add_argument("--target", required=True)
    rec.add_argument("--log", type=Path, required=True)
    rec.add_argument("--ledger", type=Path, default=Path("fuzz/executions.jsonl"))
    rec.add_argument("--note", default=None, help="kept with the row (how the run was made)")
    tot = sub.add_parser("totals", help="executions per target over the ledger")
    tot.add_argument("--ledger", type=Path, default=Path("fuzz/executions.jsonl"))
    tot.add_argument("--goal", type=int, default=GOAL)
    args = parser.parse_args(argv)
    if args.command == "record":
        with args.log.open(errors="replace") as f:
            run = parse_log(args.target, f)
        row: dict[str, object] = {
            **asdict(run), "commit": _commit(),
            "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")}
        if args.note:
            row["note"] = args.note
        args.ledger.parent.mkdir(parents=True, exist_ok=True)
        with args.ledger.open("a") as f:
            f.write(json.dumps(row) + "\n")
        rss = "" if run.peak_rss_mb is None else run.peak_rss_mb
        print(f"{run.target:<14} {run.executions:>12} {run.exec_per_s:>10} {rss:>8}")
        return 0
    summed = totals(_read(args.ledger))
    print(f"{'target':<14} {'executions':>12} {'runs':>5} {'crashed':>8}  goal {args.goal:,}")
    for target, t in sorted(summed.items()):
        mark = "reached" if t["executions"] >= args.goal else "short"
        print(f"{target:<14} {t['executions']:>12,} {t['runs']:>5} {t['crashed']:>8}  {mark}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
