"""What a TorchScript model costs at batch sizes libtorch has not met before (README, Limits →
Memory): one thread, ``--sizes`` passes each at a new row count (``--first`` upwards), then the
same counts again; the process's anonymous memory (``RssAnon``) before and after, and the median
pass of each round. One JSON row. The server pads every pass to a bounded set of sizes for this.

``python -m graspd.bench_shapes [--model models/grasp_quality.toml] [--sizes 400]`` (Linux only).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import torch

from graspd.bench_memory import _status_mb
from graspd.process import REPO_ROOT

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", type=Path, default=REPO_ROOT / "models" / "grasp_quality.toml",
                        help="a model manifest (its `file` and `input_dim` are used)")
    parser.add_argument("--sizes", type=int, default=400, help="distinct row counts")
    parser.add_argument("--first", type=int, default=20, help="the smallest row count")
    args = parser.parse_args(argv)
    manifest = tomllib.loads(args.model.read_text())
    torch.set_num_threads(1)
    module = torch.jit.load(str(args.model.parent / manifest["file"])).eval()
    rng = np.random.default_rng(0)
    counts = range(args.first, args.first + args.sizes)

    def round_ms() -> float:
        times = []
        with torch.no_grad():
            for rows in counts:
                batch = torch.from_numpy(rng.standard_normal((rows, manifest["input_dim"]),
                                                             dtype=np.float32))
                start = time.perf_counter()
                module(batch)
                times.append((time.perf_counter() - start) * 1e3)
        return float(np.median(times))

    with torch.no_grad():  # warm the module up at the smallest count, outside both rounds
        module(torch.zeros(1, manifest["input_dim"]))
    pid = os.getpid()
    before = _status_mb(pid, "RssAnon")
    new = round_ms()
    after_new = _status_mb(pid, "RssAnon")
    seen = round_ms()
    after_seen = _status_mb(pid, "RssAnon")
    row = {"protocol": "model_shapes", "model": manifest["name"], "sizes": args.sizes,
           "rows": [args.first, args.first + args.sizes - 1],
           "new_sizes_pass_p50_ms": round(new, 3), "seen_sizes_pass_p50_ms": round(seen, 3),
           "rss_anon_mb_before": round(before, 1), "rss_anon_mb_after_new": round(after_new, 1),
           "rss_anon_mb_after_seen": round(after_seen, 1),
           "mb_per_new_size": round((after_new - before) / args.sizes, 3)}
    sys.stdout.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
