"""``graspctl``: the graspd command line (health, reflection, robots, models, …)."""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from graspd.client import DEFAULT_ADDRESS, Client
from graspd.errors import GraspdError
from graspd.geometry import matrix_from_quaternion


def _print(text: str) -> None:
    sys.stdout.write(text + "\n")


def _health(client: Client, args: argparse.Namespace) -> int:
    status = client.health(args.service)
    _print(status)
    return 0 if status == "SERVING" else 1


def _services(client: Client, args: argparse.Namespace) -> int:
    services = client.services()
    if args.json:
        _print(json.dumps(services))
        return 0
    for name, methods in sorted(services.items()):
        _print(name)
        for method in methods:
            _print(f"  {method}")
    return 0


def _robots(client: Client, args: argparse.Namespace) -> int:
    robots = client.list_robots()
    if args.json:
        _print(json.dumps([{"name": r.name, "dof": r.dof, "base_link": r.base_link,
                            "tip_link": r.tip_link, "analytic_ik": r.analytic_ik,
                            "builtin": r.builtin} for r in robots]))
        return 0
    for robot in robots:
        solver = "analytic+numerical" if robot.analytic_ik else "numerical"
        origin = "built-in" if robot.builtin else "registered"
        _print(f"{robot.name:<16} {robot.dof} DoF  {robot.base_link} -> {robot.tip_link}  "
               f"IK: {solver}  ({origin})")
    if not robots:
        _print("(no robots)")
    return 0


def _models(client: Client, args: argparse.Namespace) -> int:
    models = client.list_models()
    for model in models:
        _print(f"{model.name:<24} {model.kind:<14} in {model.input_dim} out {model.output_dim}"
               f"  on {model.device}")
    if not models:
        _print("(no models loaded)")
    return 0


def _fk(client: Client, args: argparse.Namespace) -> int:
    pose = client.forward_kinematics(args.robot, args.joints)
    _print(json.dumps({"robot": args.robot, "tcp_in_base": pose.round(9).tolist()}))
    return 0


def _ik(client: Client, args: argparse.Namespace) -> int:
    target = np.eye(4)
    target[:3, :3] = matrix_from_quaternion(args.quat)
    target[:3, 3] = args.xyz
    [result] = client.solve_ik(args.robot, target, mode=args.mode, all_solutions=args.all,
                               seed=args.seed)
    _print(json.dumps({
        "status": result.status,
        "solver": result.solver,
        "solutions": result.solutions.round(9).tolist(),
        "position_errors": result.position_errors.tolist(),
        "orientation_errors": result.orientation_errors.tolist(),
        "elapsed_us": result.elapsed_us,
        "message": result.message,
    }))
    return 0 if result.solved else 1


def _plan(client: Client, args: argparse.Namespace) -> int:
    from graspd.cloud_io import read_cloud

    points = read_cloud(args.cloud)
    world_from_camera = np.load(args.world_from_camera) if args.world_from_camera else None
    result = client.plan_grasps(points=points, world_from_camera=world_from_camera,
                                max_grasps=args.max_grasps, ranking=args.ranking,
                                gripper=args.gripper, seed=args.seed)
    if args.json:
        _print(json.dumps({
            "grasps": [{"pose_in_world": g.pose_in_world.round(6).tolist(), "width": g.width,
                        "rank": g.rank, "object_id": g.object_id} for g in result.grasps],
            "timings_ms": result.timings_ms, "counts": result.counts,
        }))
        return 0
    _print(f"{len(points)} points, {len(result.grasps)} grasps "
           f"({sum(result.timings_ms.values()):.1f} ms in the server)")
    for i, g in enumerate(result.grasps):
        t = g.pose_in_world[:3, 3]
        a = g.pose_in_world[:3, 0]
        _print(f"{i:>2}  rank {g.rank:.3f}  object {g.object_id}  width {g.width * 1000:.1f} mm  "
               f"at ({t[0]:+.3f}, {t[1]:+.3f}, {t[2]:+.3f})  approach "
               f"({a[0]:+.2f}, {a[1]:+.2f}, {a[2]:+.2f})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="graspctl", description="Talk to a graspd server.")
    parser.add_argument(
        "--address",
        default=os.environ.get("GRASPD_ADDRESS", DEFAULT_ADDRESS),
        help=f"server address host:port (default $GRASPD_ADDRESS or {DEFAULT_ADDRESS})",
    )
    parser.add_argument("--timeout", type=float, default=30.0, help="deadline per call, s")
    security = parser.add_argument_group("security")
    security.add_argument("--tls", action="store_true",
                          help="TLS, trusting the system's roots (implied by the --tls-* flags)")
    security.add_argument("--tls-ca", default=os.environ.get("GRASPD_TLS_CA"), metavar="PEM",
                          help="CA that signs the server's certificate (default $GRASPD_TLS_CA)")
    security.add_argument("--tls-cert", default=os.environ.get("GRASPD_TLS_CLIENT_CERT"),
                          metavar="PEM", help="client certificate for mutual TLS, with --tls-key "
                          "(default $GRASPD_TLS_CLIENT_CERT)")
    security.add_argument("--tls-key", default=os.environ.get("GRASPD_TLS_CLIENT_KEY"),
                          metavar="PEM", help="private key of --tls-cert "
                          "(default $GRASPD_TLS_CLIENT_KEY)")
    security.add_argument("--tls-server-name", metavar="NAME",
                          help="the name the server's certificate carries, when not the host's")
    security.add_argument("--token", default=os.environ.get("GRASPD_TOKEN"),
                          help="bearer token (default $GRASPD_TOKEN, which keeps it out of the "
                          "process list)")
    commands = parser.add_subparsers(dest="command", required=True)

    health = commands.add_parser("health", help="the server's health status")
    health.add_argument("--service", default="", help="one service (default: the whole server)")
    health.set_defaults(run=_health)

    services = commands.add_parser("services", help="services and methods, from reflection")
    services.add_argument("--json", action="store_true")
    services.set_defaults(run=_services)

    robots = commands.add_parser("robots", help="the robots the server knows")
    robots.add_argument("--json", action="store_true")
    robots.set_defaults(run=_robots)

    fk = commands.add_parser("fk", help="forward kinematics: TCP pose of a joint configuration")
    fk.add_argument("robot")
    fk.add_argument("joints", type=float, nargs="+", help="joint positions, rad or m")
    fk.set_defaults(run=_fk)

    ik = commands.add_parser("ik", help="inverse kinematics of a TCP pose in the base frame")
    ik.add_argument("robot")
    ik.add_argument("--xyz", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"))
    ik.add_argument("--quat", type=float, nargs=4, default=[0.0, 0.0, 0.0, 1.0],
                    metavar=("QX", "QY", "QZ", "QW"), help="orientation (x, y, z, w)")
    ik.add_argument("--mode", choices=["auto", "analytic", "numerical"], default="auto")
    ik.add_argument("--all", action="store_true", help="every solution, not only the best")
    ik.add_argument("--seed", type=float, nargs="+", help="seed configuration")
    ik.set_defaults(run=_ik)

    plan = commands.add_parser("plan", help="plan grasps on a cloud file (.ply, .pcd, .npy)")
    plan.add_argument("cloud", help="points in the camera frame, metres")
    plan.add_argument("--world-from-camera", help=".npy file with the 4x4 camera pose")
    plan.add_argument("--max-grasps", type=int, default=10)
    plan.add_argument("--ranking", choices=["auto", "analytic", "learned", "random"],
                      default="auto")
    plan.add_argument("--gripper", default="franka_hand")
    plan.add_argument("--seed", type=int, default=0)
    plan.add_argument("--json", action="store_true")
    plan.set_defaults(run=_plan)

    models = commands.add_parser("models", help="the models the server has loaded")
    models.set_defaults(run=_models)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if (args.tls_cert is None) != (args.tls_key is None):
        parser.error("--tls-cert and --tls-key go together")
    try:
        client = Client(args.address, timeout=args.timeout, tls=args.tls, tls_ca=args.tls_ca,
                        tls_cert=args.tls_cert, tls_key=args.tls_key,
                        tls_server_name=args.tls_server_name, token=args.token or None)
    except (OSError, ValueError) as error:
        sys.stderr.write(f"graspctl: {error}\n")
        return 2
    with client:
        try:
            return int(args.run(client, args))
        except GraspdError as error:
            sys.stderr.write(f"graspctl: {error}\n")
            return 2


if __name__ == "__main__":
    raise SystemExit(main())
