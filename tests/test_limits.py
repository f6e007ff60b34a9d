"""What one call may cost, end to end: every per-call limit refuses past its value with
RESOURCE_EXHAUSTED naming the field, the limit and its setting, and takes a call at its value;
a 20 000-joint URDF is refused at once and registers nothing; heavy calls past their own
admission limit are refused at once while SolveIK keeps being served."""

from __future__ import annotations

import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import grpc
import numpy as np
import pytest

from graspd import Client, GraspdError
from graspd.process import REPO_ROOT, ServerProcess
from graspd.sim.frames import simulate_frame

URDF = (REPO_ROOT / "robots" / "ur5e.urdf").read_text()
LIMITS = ["--max-cloud-points", "1000", "--max-image-pixels", "640", "--max-ik-targets", "3",
          "--max-ik-timeout-us", "5000", "--max-urdf-bytes", str(len(URDF)),
          "--max-urdf-joints", "40"]


@pytest.fixture(scope="module")
def client() -> Iterator[Client]:
    with ServerProcess(args=LIMITS) as process, process.client(timeout=30) as c:
        yield c


def _refused(call: object, field: str, setting: str) -> None:
    assert callable(call)
    with pytest.raises(GraspdError) as refused:
        call()
    assert refused.value.code == grpc.StatusCode.RESOURCE_EXHAUSTED, refused.value
    assert refused.value.details.startswith(f"{field}: ")
    assert f"`{setting}`" in refused.value.details
    assert f"GRASPD_{setting.upper()}" in refused.value.details


def test_each_limit_refuses_past_its_value_and_takes_it(client: Client) -> None:
    pose = client.forward_kinematics("ur5e", np.zeros(6))
    assert len(client.solve_ik("ur5e", np.stack([pose] * 3), timeout_us=5000)) == 3
    _refused(lambda: client.solve_ik("ur5e", np.stack([pose] * 4)), "targets_in_base",
             "max_ik_targets")
    _refused(lambda: client.solve_ik("ur5e", pose, timeout_us=5001), "timeout_us",
             "max_ik_timeout_us")
    # At the limit the cloud is planned.
    points = np.random.default_rng(0).uniform(-0.1, 0.1, (1000, 3)) + np.array([0, 0, 0.5])
    assert client.plan_grasps(points=points).counts["input_points"] == 1000
    _refused(lambda: client.plan_grasps(points=np.vstack([points, points[:1]])),
             "point_cloud.xyz", "max_cloud_points")
    depth = np.full((480, 640), 500, dtype=np.uint16)
    _refused(lambda: client.plan_grasps(depth=depth, intrinsics=(600, 600, 320, 240)),
             "depth_image.intrinsics", "max_image_pixels")
    client.register_robot("at-limit", URDF, base_link="base_link", tip_link="tool0")
    _refused(lambda: client.register_robot("too-big", URDF + " ", base_link="base_link",
                                           tip_link="tool0"), "urdf", "max_urdf_bytes")


def _chain_urdf(joints: int) -> str:
    links = "".join(f'<link name="l{i}"/>' for i in range(joints + 1))
    chain = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="0 0 0.01"/><axis xyz="0 0 1"/>'
        f'<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        for i in range(joints))
    return f'<robot name="snake">{links}{chain}</robot>'


def test_a_huge_chain_is_refused_at_once_and_registers_nothing() -> None:
    urdf = _chain_urdf(20_000)
    with ServerProcess() as process, process.client(timeout=30) as c:
        start = time.perf_counter()
        with pytest.raises(GraspdError) as refused:
            c.register_robot("snake", urdf, base_link="l0", tip_link="l20000")
        assert time.perf_counter() - start < 2.0
        assert refused.value.code == grpc.StatusCode.RESOURCE_EXHAUSTED
        assert "max_urdf_joints" in refused.value.details
        assert "snake" not in {r.name for r in c.list_robots()}


def test_heavy_calls_past_their_limit_are_refused_at_once_and_ik_is_served() -> None:
    frame = simulate_frame(seed=3, objects="700-999", clutter=4, rgb=False)
    args = ["--heavy-concurrency-limit", "1"]
    with ServerProcess(args=args) as process, process.client(timeout=60) as c:
        pose = c.forward_kinematics("ur5e", np.full(6, 0.3))

        def plan() -> tuple[str, float]:
            start = time.perf_counter()
            try:
                c.plan_grasps(**frame.plan_input())
                return "ok", time.perf_counter() - start
            except GraspdError as error:
                busy = "heavy_concurrency_limit" in error.details
                return error.code.name if busy else error.details, time.perf_counter() - start

        with ThreadPoolExecutor(8) as pool:
            planned = [pool.submit(plan) for _ in range(8)]
            solved = [c.solve_ik("ur5e", pose)[0].solved for _ in range(50)]
            outcomes = [f.result() for f in planned]
        assert all(solved)
        codes = [code for code, _ in outcomes]
        assert "ok" in codes and "RESOURCE_EXHAUSTED" in codes, codes
        refused_s = [s for code, s in outcomes if code == "RESOURCE_EXHAUSTED"]
        assert max(refused_s) < 1.0, refused_s
        # A client that retries while the server is busy gets every plan, one after another.
        with process.client(timeout=60, busy_retries=30) as patient, ThreadPoolExecutor(4) as pool:
            request = frame.plan_input()
            results = list(pool.map(lambda _: patient.plan_grasps(**request), range(4)))
        assert all(r.grasps for r in results)
