"""The ``graspd-realsense`` command line: PlanGrasps on every (or every K-th) frame of a RealSense
camera or recording, the top grasps printed (or one JSON object per frame) and optionally
logged to rerun.

Command line::

    graspd-realsense --address 127.0.0.1:50051 --frames 10 --every 3
    graspd-realsense --playback scene.db3 --camera-pose world_from_camera.npy \\
        --workspace -0.25 -0.25 -0.02 0.25 0.25 0.3 --rerun save:recordings
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from graspd.client import DEFAULT_ADDRESS, Client, Grasp, PlanResult
from graspd.errors import GraspdError
from graspd.realsense.capture import RealSenseError, RealSenseSource
from graspd.realsense.planning import plan_stream
from graspd.realsense.view import RerunLogger
from graspd.viz import parse_rerun_target

__all__ = ["main"]


def _grasp_row(i: int, grasp: Grasp) -> str:
    p = grasp.pose_in_world[:3, 3]
    a = grasp.pose_in_world[:3, 0]
    return (f"  {i:>3}  {grasp.rank:7.4f}  {grasp.width * 1000:6.1f}  "
            f"[{p[0]:+.3f} {p[1]:+.3f} {p[2]:+.3f}]  [{a[0]:+.2f} {a[1]:+.2f} {a[2]:+.2f}]")


def _grasp_json(i: int, grasp: Grasp) -> dict[str, Any]:
    return {"index": i, "rank": grasp.rank, "width": grasp.width,
            "position": grasp.pose_in_world[:3, 3].tolist(),
            "approach": grasp.pose_in_world[:3, 0].tolist(), "object_id": grasp.object_id}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="graspd-realsense",
        description="Plan grasps on depth frames from a RealSense camera or recording.")
    parser.add_argument("--address", default=DEFAULT_ADDRESS, help="graspd server host:port")
    source = parser.add_argument_group("source")
    where = source.add_mutually_exclusive_group()
    where.add_argument("--playback", type=Path, metavar="FILE",
                       help="play a recording (.bag or .db3) instead of a live camera")
    where.add_argument("--serial", help="serial number of the camera (default: the first)")
    source.add_argument("--width", type=int, default=640, help="live depth width (640)")
    source.add_argument("--height", type=int, default=480, help="live depth height (480)")
    source.add_argument("--fps", type=int, default=30, help="live frame rate (30)")
    source.add_argument("--align-to-color", action="store_true",
                        help="align depth to the colour stream")
    source.add_argument("--decimation", type=int, default=0, metavar="N",
                        help="decimation filter magnitude 2..8 (off by default)")
    source.add_argument("--spatial", action="store_true", help="spatial (edge-preserving) filter")
    source.add_argument("--temporal", action="store_true", help="temporal filter")
    source.add_argument("--real-time", action="store_true",
                        help="play a recording at its recorded speed (may skip frames)")
    source.add_argument("--timeout-ms", type=int, default=5000,
                        help="longest wait for a frame (5000)")
    run = parser.add_argument_group("planning")
    run.add_argument("--frames", type=int, default=None, metavar="N",
                     help="stop after planning N frames (default: until the recording ends)")
    run.add_argument("--every", type=int, default=1, metavar="K",
                     help="plan every K-th frame (1)")
    run.add_argument("--camera-pose", type=Path, metavar="FILE.npy",
                     help="4x4 world_from_camera (camera optical frame) as a .npy")
    run.add_argument("--workspace", type=float, nargs=6,
                     metavar=("XMIN", "YMIN", "ZMIN", "XMAX", "YMAX", "ZMAX"),
                     help="workspace box in the world frame, metres")
    run.add_argument("--support-plane", type=float, nargs=4, metavar=("A", "B", "C", "D"),
                     help="the table as A*x + B*y + C*z + D = 0 in the world frame, normal up "
                          "(needs --camera-pose): the server measures and undoes each frame's "
                          "depth-scale bias against it")
    run.add_argument("--max-grasps", type=int, default=10, help="grasps asked for (10)")
    run.add_argument("--top", type=int, default=5, help="grasps printed per frame (5)")
    run.add_argument("--gripper", default="franka_hand", help="gripper name (franka_hand)")
    run.add_argument("--ranking", default="auto",
                     choices=["auto", "analytic", "learned", "random"])
    run.add_argument("--seed", type=int, default=0, help="sampling seed (0)")
    run.add_argument("--rpc-timeout", type=float, default=30.0,
                     help="deadline of each PlanGrasps call, seconds (30)")
    out = parser.add_argument_group("output")
    out.add_argument("--json", action="store_true", help="one JSON object per planned frame")
    out.add_argument("--rerun", metavar="TARGET", default="off",
                     help="log frames and grasps to rerun: off (default), save:DIR (or "
                          "save:FILE.rrd), connect:ADDR (or connect: the default viewer), spawn")
    return parser


def _load_pose(path: Path) -> npt.NDArray[np.float64]:
    if not path.exists():
        raise RealSenseError(f"{path}: no such camera pose file")
    pose: npt.NDArray[np.float64] = np.load(path).astype(np.float64)
    if pose.shape != (4, 4):
        raise RealSenseError(f"{path}: expected a 4x4 matrix, got shape {pose.shape}")
    if not np.allclose(pose[3], [0, 0, 0, 1]) or not np.allclose(
            pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-4):
        raise RealSenseError(f"{path}: not a rigid transform")
    return pose


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``graspd-realsense``; returns the exit status (0: at least one frame
    planned, 1: an error or no frame planned)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.every < 1:
        parser.error("--every: expected >= 1")
    if args.frames is not None and args.frames < 1:
        parser.error("--frames: expected >= 1")
    if args.support_plane and not args.camera_pose:
        parser.error("--support-plane: the plane is in the world frame; give --camera-pose too")
    write = sys.stdout.write
    logger: RerunLogger | None = None
    planned = failed = 0
    try:
        pose = _load_pose(args.camera_pose) if args.camera_pose else None
        plan_kwargs: dict[str, Any] = {
            "max_grasps": args.max_grasps, "gripper": args.gripper, "ranking": args.ranking,
            "seed": args.seed, "timeout": args.rpc_timeout}
        if pose is not None:
            plan_kwargs["world_from_camera"] = pose
        if args.workspace:
            plan_kwargs["workspace"] = np.reshape(args.workspace, (2, 3))
        if args.support_plane:
            plan_kwargs["support_plane"] = tuple(args.support_plane)
        try:
            rerun = parse_rerun_target(args.rerun)
        except ValueError as error:
            raise ValueError(f"--rerun: {error}") from None
        if rerun.on:
            logger = RerunLogger(rerun)
        source = RealSenseSource(
            playback=args.playback, serial=args.serial, width=args.width, height=args.height,
            fps=args.fps, align_to_color=args.align_to_color, decimation=args.decimation,
            spatial=args.spatial, temporal=args.temporal, real_time=args.real_time,
            timeout_ms=args.timeout_ms)
        with source, Client(args.address, timeout=args.rpc_timeout) as client:
            if not args.json:
                origin = str(args.playback) if args.playback else "camera"
                write(f"{origin}: {source.device_name or 'RealSense'} "
                      f"{source.device_serial}, depth scale {source.depth_scale:.6g} m\n")
            for capture, result in plan_stream(source, client, frames=args.frames,
                                               every=args.every, **plan_kwargs):
                planned += 1
                plan = result if isinstance(result, PlanResult) else None
                if plan is None:
                    failed += 1
                if logger is not None:
                    logger.log(capture, plan, pose)
                if args.json:
                    record: dict[str, Any] = {
                        "frame": capture.index, "frame_number": capture.frame_number,
                        "timestamp_ms": capture.timestamp_ms,
                        "size": [capture.width, capture.height],
                        "intrinsics": list(capture.intrinsics),
                        "depth_scale": capture.depth_scale}
                    if plan is not None:
                        record["grasps"] = [_grasp_json(i + 1, g)
                                            for i, g in enumerate(plan.grasps[:args.top])]
                        record["num_grasps"] = len(plan.grasps)
                        if args.support_plane:
                            record["depth_scale_factor"] = plan.depth_scale
                        record["total_ms"] = sum(plan.timings_ms.values())
                    else:
                        record["error"] = str(result)
                    write(json.dumps(record) + "\n")
                    continue
                head = (f"frame {capture.index} (#{capture.frame_number}, "
                        f"{capture.width}x{capture.height})")
                if plan is None:
                    write(f"{head}: {result}\n")
                    continue
                write(f"{head}: {len(plan.grasps)} grasps\n")
                if plan.grasps:
                    write("    #     rank  width/mm  position/m                approach\n")
                for i, grasp in enumerate(plan.grasps[:args.top]):
                    write(_grasp_row(i + 1, grasp) + "\n")
    except (RealSenseError, GraspdError, ValueError) as error:
        sys.stderr.write(f"graspd-realsense: error: {error}\n")
        return 1
    except KeyboardInterrupt:
        pass
    finally:
        if logger is not None:
            logger.close()
    if planned == 0:
        sys.stderr.write("graspd-realsense: error: no frame was planned\n")
        return 1
    return 0 if planned > failed else 1
