"""``make demo``: starts a local server; shows health, reflection, robots and models; renders a
simulated cluttered table seen by a D435, plans grasps on the frame, executes the best one with
a simulated Franka Hand in PyBullet, prints the grasps and whether the object held; stops."""

from __future__ import annotations

import sys

import numpy as np

from graspd.client import Client
from graspd.process import ServerProcess

WORKSPACE = [[-0.25, -0.25, -0.02], [0.25, 0.25, 0.3]]


def _print(text: str = "") -> None:
    sys.stdout.write(text + "\n")


def _grasp_demo(client: Client, seed: int) -> None:
    from graspd.sim.camera import SimulatedD435, sample_camera_pose
    from graspd.sim.objects import object_specs
    from graspd.sim.scene import make_scene
    from graspd.sim.trial import TrialOptions, run_grasp_trial

    with make_scene(object_specs("700-999", seed=seed), seed=seed, count=4) as scene:
        names = ", ".join(o.name for o in scene.objects.values())
        _print(f"scene (seed {seed}): {names}")
        pose = sample_camera_pose(np.random.default_rng([seed, 1]))
        frame = SimulatedD435(scene.client_id).capture(pose, seed=seed)
        _print(f"D435 frame: {frame.depth_mm.shape[1]}x{frame.depth_mm.shape[0]}, "
               f"{int(frame.valid.sum())} valid pixels")
        result = client.plan_grasps(**frame.plan_input(), workspace=WORKSPACE, max_grasps=5,
                                    seed=seed)
        total = sum(result.timings_ms.values())
        _print(f"PlanGrasps: {len(result.grasps)} grasps, {result.counts['objects']} objects, "
               f"{result.counts['sampled']} hand frames sampled, {total:.1f} ms in the server")
        for i, g in enumerate(result.grasps):
            t = g.pose_in_world[:3, 3]
            _print(f"  #{i} rank {g.rank:.3f} object {g.object_id} width {g.width * 1e3:.1f} mm "
                   f"at ({t[0]:+.3f}, {t[1]:+.3f}, {t[2]:+.3f}) force closure from "
                   f"mu={g.min_force_closure_friction:.1f}")
        if not result.grasps:
            _print("no grasp to execute")
            return
        best = result.grasps[0]
        trial = run_grasp_trial(scene, best.tcp_in_world, best.width,
                                options=TrialOptions.executing(best))
        verdict = "held" if trial.success else f"failed ({trial.failure})"
        _print(f"executed #0 in PyBullet: {verdict}; object {trial.object_height:.3f} m above "
               "the table")


def main() -> int:
    with ServerProcess() as server, server.client() as client:
        _print(f"graspd running at {server.address} (metrics: {server.metrics_url})")
        _print(f"health: {client.health()}")
        _print("services (server reflection):")
        for name, methods in sorted(client.services().items()):
            _print(f"  {name}: {', '.join(methods)}")
        _print("robots:")
        for robot in client.list_robots():
            _print(f"  {robot.name}: {robot.dof} DoF, {robot.base_link} -> {robot.tip_link}, "
                   f"analytic IK: {'yes' if robot.analytic_ik else 'no'}")
        models = client.list_models()
        _print(f"models: {', '.join(m.name for m in models) or '(none loaded)'}")
        _grasp_demo(client, seed=3)
    _print("server stopped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
