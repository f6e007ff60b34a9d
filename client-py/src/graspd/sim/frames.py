"""Simulated frames on disk: ``.npz`` files of depth, intrinsics and camera pose.

An ``.npz`` written by :func:`save_frame` holds ``depth_mm`` (uint16, H×W, 0 = no depth),
``depth_unit`` (m per count), ``intrinsics`` (float64 [fx, fy, cx, cy]), ``size`` (int64
[width, height]), ``world_from_camera`` (float64 4×4, camera optical frame: z forward, x right,
y down) and, when present, ``rgb`` (uint8 H×W×3).

Command line (a frame of the latency benchmark, PROTOCOLS §3)::

    python -m graspd.sim.frames --seed 0 --objects 700-999 --clutter 5 --out frame.npz
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from graspd.sim.camera import DepthFrame, Intrinsics, SimulatedD435, sample_camera_pose
from graspd.sim.objects import object_specs
from graspd.sim.scene import make_scene

__all__ = ["load_frame", "main", "save_frame", "simulate_frame"]


def save_frame(path: str | Path, frame: DepthFrame) -> Path:
    """Write ``frame`` as an ``.npz`` (see the module docs for its keys); returns the path."""
    k = frame.intrinsics
    arrays: dict[str, np.ndarray] = {
        "depth_mm": frame.depth_mm.astype(np.uint16),
        "depth_unit": np.array(frame.depth_unit, dtype=np.float64),
        "intrinsics": np.array([k.fx, k.fy, k.cx, k.cy], dtype=np.float64),
        "size": np.array([k.width, k.height], dtype=np.int64),
        "world_from_camera": np.asarray(frame.world_from_camera, dtype=np.float64),
    }
    if frame.rgb is not None:
        arrays["rgb"] = frame.rgb
    out = Path(path)
    with out.open("wb") as f:
        np.savez_compressed(f, allow_pickle=False, **arrays)
    return out


def load_frame(path: str | Path) -> DepthFrame:
    """Read a frame written by :func:`save_frame`."""
    with np.load(path) as data:
        fx, fy, cx, cy = (float(v) for v in data["intrinsics"])
        width, height = (int(v) for v in data["size"])
        return DepthFrame(
            depth_mm=data["depth_mm"].astype(np.uint16),
            intrinsics=Intrinsics(width, height, fx, fy, cx, cy),
            world_from_camera=data["world_from_camera"].astype(np.float64),
            rgb=data.get("rgb", None),
            depth_unit=float(data["depth_unit"]),
        )


def simulate_frame(*, seed: int = 0, objects: str = "700-999", clutter: int = 5,
                   rgb: bool = False) -> DepthFrame:
    """One D435 frame of a seeded scene: ``clutter`` objects from ``objects`` (see
    :func:`graspd.sim.objects.object_specs`), a camera pose drawn from the same seed."""
    specs = object_specs(objects, seed=seed)
    with make_scene(specs, seed=seed, count=clutter) as scene:
        pose = sample_camera_pose(np.random.default_rng([seed, 1]))
        return SimulatedD435(scene.client_id).capture(pose, seed=seed, rgb=rgb)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m graspd.sim.frames``."""
    parser = argparse.ArgumentParser(prog="python -m graspd.sim.frames",
                                     description="Write a simulated D435 frame as .npz.")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objects", default="700-999",
                        help="random_urdfs range (700-999), 'hard', 'named', or joined by '+'")
    parser.add_argument("--clutter", type=int, default=5, help="number of objects")
    parser.add_argument("--rgb", action="store_true", help="also store the colour image")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    frame = simulate_frame(seed=args.seed, objects=args.objects, clutter=args.clutter,
                           rgb=args.rgb)
    save_frame(args.out, frame)
    print(f"{args.out}: {int(frame.valid.sum())} valid pixels of "
          f"{frame.depth_mm.size}, world_from_camera t = "
          f"{np.round(frame.world_from_camera[:3, 3], 3).tolist()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
