"""PlanGrasps cost in instructions (PROTOCOLS §3, beside ``bench_plan``'s wall-clock rows):
valgrind's callgrind counts what a server executes, whatever else the machine is doing, so two
binaries compare on a noisy machine. For each binary, a server answers ``--calls`` PlanGrasps
on the bench's depth frame, and a second one none; the difference over the calls is the cost of
one call (start-up cancels out). Prints one JSON row per binary.

``python -m graspd.bench_plan_instructions --binary A [--binary B …] [--calls 3]``
(``make bench-plan-instructions``; needs valgrind, and a few minutes a binary).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from graspd.bench_plan import WORKSPACE
from graspd.client import Client
from graspd.process import REPO_ROOT, free_port
from graspd.sim.frames import simulate_frame

__all__ = ["instructions", "main"]


def instructions(binary: Path, calls: int, request: dict[str, Any]) -> tuple[int, int]:
    """Instructions a server run executed in all, making ``calls`` PlanGrasps of ``request``,
    and how many grasps the last call returned."""
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        server = subprocess.Popen(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(binary),
             "serve", "--listen", f"127.0.0.1:{port}", "--metrics-listen", "off",
             "--models-dir", str(REPO_ROOT / "models"), "--robots-dir", str(REPO_ROOT / "robots")],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        grasps = 0
        try:
            with Client(f"127.0.0.1:{port}", timeout=600) as client:
                client.wait_until_serving(timeout=900)
                for _ in range(calls):
                    grasps = len(client.plan_grasps(**request).grasps)
        finally:
            server.terminate()
            server.wait(timeout=300)
        summary = re.search(r"^summary: (\d+)", out.read_text(), re.MULTILINE)
        if summary is None:
            raise RuntimeError(f"{out}: callgrind wrote no summary")
        return int(summary.group(1)), grasps


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--binary", type=Path, action="append", required=True)
    parser.add_argument("--calls", type=int, default=3)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)
    frame = simulate_frame(seed=args.seed, objects="700-999", clutter=5, rgb=False)
    request: dict[str, Any] = {**frame.plan_input(), "workspace": WORKSPACE, "max_grasps": 10,
                               "seed": args.seed}
    for binary in args.binary:
        busy, grasps = instructions(binary, args.calls, request)
        idle, _ = instructions(binary, 0, request)
        row = {"protocol": "plan", "planner": "graspd", "input": "depth", "binary": str(binary),
               "calls": args.calls, "grasps": grasps,
               "instructions_per_call": (busy - idle) // max(args.calls, 1)}
        sys.stdout.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
