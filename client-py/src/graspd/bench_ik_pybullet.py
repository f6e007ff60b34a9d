"""The PyBullet peer of the IK protocol (PROTOCOLS §1): ``calculateInverseKinematics`` on the
Panda from ``pybullet_data``, on the same targets the Rust protocol bench drew (it writes them
when ``IK_DUMP_PANDA`` names a file), from the mid-limits pose, answers checked within the joint
limits at 1e-6 and 1e-3. Prints a row and one JSON line.

``python -m graspd.bench_ik_pybullet TARGETS.txt`` (run by ``make bench-ik``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from graspd.geometry import matrix_from_quaternion

__all__ = ["main"]


def _pose_error(p: np.ndarray, q: np.ndarray, target: np.ndarray) -> float:
    dp = float(np.linalg.norm(p - target[:3]))
    r = matrix_from_quaternion(q).T @ matrix_from_quaternion(target[3:])
    angle = float(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))
    return max(dp, angle)


def main(argv: list[str] | None = None) -> int:
    import pybullet as p
    import pybullet_data

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("targets", type=Path)
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--null-space", action=argparse.BooleanOptionalAction, default=False,
                        help="pass the joint limits (PyBullet's null-space IK) instead of plain "
                        "damped least squares; either way answers count only within the limits")
    args = parser.parse_args(argv)
    rows = np.loadtxt(args.targets, ndmin=2)
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"),
                          useFixedBase=True, physicsClientId=cid)
        arm, hand = [], None
        lower, upper = [], []
        for i in range(p.getNumJoints(body, physicsClientId=cid)):
            info = p.getJointInfo(body, i, physicsClientId=cid)
            if info[2] == p.JOINT_REVOLUTE:
                arm.append(i)
                lower.append(info[8])
                upper.append(info[9])
            if info[12].decode() == "panda_hand":
                hand = i
        if hand is None or len(arm) != 7:
            raise RuntimeError("panda.urdf: expected 7 revolute joints and a panda_hand link")
        lo, hi = np.array(lower), np.array(upper)
        mid = (lo + hi) / 2.0
        movable = [i for i in range(p.getNumJoints(body, physicsClientId=cid))
                   if p.getJointInfo(body, i, physicsClientId=cid)[2] != p.JOINT_FIXED]
        errors, times = [], []
        for row in rows:
            target = row[7:]
            for j, q in zip(arm, mid, strict=True):
                p.resetJointState(body, j, q, physicsClientId=cid)
            # Tuned the usual way: re-solve from each answer (PyBullet seeds from the current
            # state), until the answer is within 1e-6 or the outer rounds run out.
            start = time.perf_counter()
            error = np.inf
            q = mid
            for _ in range(args.rounds):
                limits = {} if not args.null_space else {
                    "lowerLimits": [*lo, 0.0, 0.0], "upperLimits": [*hi, 0.04, 0.04],
                    "jointRanges": [*(hi - lo), 0.04, 0.04], "restPoses": [*mid, 0.0, 0.0]}
                solution = p.calculateInverseKinematics(
                    body, hand, target[:3].tolist(), target[3:].tolist(), **limits,
                    maxNumIterations=args.iterations, residualThreshold=1e-12,
                    physicsClientId=cid)
                q = np.array(solution[: len(movable)])[:7]
                for j, value in zip(arm, q, strict=True):
                    p.resetJointState(body, j, value, physicsClientId=cid)
                state = p.getLinkState(body, hand, computeForwardKinematics=True,
                                       physicsClientId=cid)
                error = _pose_error(np.array(state[4]), np.array(state[5]), target)
                if error <= 1e-6:
                    break
            times.append((time.perf_counter() - start) * 1e6)
            within = bool(np.all(q >= lo) and np.all(q <= hi))
            errors.append(error if within else np.inf)
    finally:
        p.disconnect(cid)
    err = np.array(errors)
    t = np.array(times)
    solver = "pybullet-nullspace" if args.null_space else "pybullet"
    result = {"protocol": "ik", "robot": "panda", "solver": solver, "seed": "mid",
              "targets": len(rows), "tol": 1e-6, "success": round(float(np.mean(err <= 1e-6)), 5),
              "success_1e-3": round(float(np.mean(err <= 1e-3)), 5),
              "mean_us": round(float(t.mean()), 2), "median_us": round(float(np.median(t)), 2),
              "p99_us": round(float(np.percentile(t, 99)), 2)}
    sys.stdout.write(f"panda  {solver:<17} mid     {len(rows):>8} {result['success']:>9.5f} "
                     f"{result['success_1e-3']:>9.5f} {result['mean_us']:>9.2f} "
                     f"{result['median_us']:>10.2f} {result['p99_us']:>9.2f}\n")
    sys.stdout.write(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
