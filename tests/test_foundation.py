"""The service's foundation, end to end against a real server process: health, reflection,
message limits, metrics, the command line, and graceful shutdown."""

from __future__ import annotations

import re
import subprocess
import urllib.request

import grpc
import pytest

from graspd import Client, GraspdError
from graspd.process import ServerProcess, default_binary
from graspd.v1 import grasps_pb2

MIB = 1024 * 1024


def _metric(url: str, name: str, **labels: str) -> float:
    text = urllib.request.urlopen(url, timeout=5).read().decode()
    for line in text.splitlines():
        if not line.startswith(name + "{"):
            continue
        found = dict(re.findall(r'(\w+)="([^"]*)"', line.split("}")[0]))
        if all(found.get(k) == v for k, v in labels.items()):
            return float(line.rsplit(" ", 1)[1])
    return 0.0


def _cloud_request(num_bytes: int) -> grasps_pb2.PlanGraspsRequest:
    points = num_bytes // 12
    xyz = (b"\x00\x00\x00\x00" * 2 + b"\x00\x00\x00\x3f") * points  # z = 0.5 m
    return grasps_pb2.PlanGraspsRequest(point_cloud=grasps_pb2.PointCloud(xyz=xyz))


def test_health_is_serving(client: Client) -> None:
    assert client.health() == "SERVING"
    assert client.health("graspd.v1.GraspPlanner") == "SERVING"


def test_unknown_service_health_is_not_found(client: Client) -> None:
    with pytest.raises(GraspdError) as err:
        client.health("no.such.Service")
    assert err.value.code == grpc.StatusCode.NOT_FOUND


def test_reflection_lists_the_service_and_its_methods(client: Client) -> None:
    services = client.services()
    assert "graspd.v1.GraspPlanner" in services
    assert "grpc.health.v1.Health" in services
    methods = services["graspd.v1.GraspPlanner"]
    for method in ["SolveIK", "ForwardKinematics", "RegisterRobot", "ListRobots", "PlanGrasps",
                   "StepPolicy", "StreamPolicy", "ListModels"]:
        assert method in methods


def test_a_40_mib_request_is_taken_in_and_sized_by_its_points(client: Client) -> None:
    request = _cloud_request(40 * MIB)
    assert request.ByteSize() > 40 * MIB
    # Within the message limit, but 3.5 M points are more than the default point limit.
    with pytest.raises(grpc.RpcError) as err:
        client.stub.PlanGrasps(request, timeout=120)
    assert err.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert err.value.details().startswith("point_cloud.xyz: 3495253 points is more than")
    assert "max_cloud_points" in err.value.details()
    # A server that allows them decodes the cloud whole and plans on it: every point is at one
    # spot, so there is nothing to grasp.
    with (ServerProcess(args=["--max-cloud-points", "4000000"]) as roomy,
          roomy.client(max_message_bytes=128 * MIB) as c):
        response = c.stub.PlanGrasps(request, timeout=120)
    assert response.counts.input_points == 40 * MIB // 12
    assert response.counts.invalid_points == 0
    assert len(response.grasps) == 0


def test_a_request_over_the_limit_is_refused_clearly(client: Client) -> None:
    request = _cloud_request(65 * MIB)
    with pytest.raises(grpc.RpcError) as err:
        client.stub.PlanGrasps(request, timeout=60)
    assert err.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    details = err.value.details()
    assert "too large" in details
    assert "max_message_bytes" in details
    assert str(64 * MIB) in details


def test_metrics_count_the_calls_made(server: ServerProcess, client: Client) -> None:
    method = "graspd.v1.GraspPlanner/ListModels"
    before = _metric(server.metrics_url, "graspd_rpc_requests_total", method=method, code="OK")
    for _ in range(3):
        client.list_models()
    after = _metric(server.metrics_url, "graspd_rpc_requests_total", method=method, code="OK")
    assert after - before == 3
    count = _metric(server.metrics_url, "graspd_rpc_duration_seconds_count", method=method)
    assert count >= 3


def test_version_reports_libtorch_cuda_and_the_heap() -> None:
    out = subprocess.run([str(default_binary()), "--version"], capture_output=True, text=True,
                         check=True, env={"PATH": "/usr/bin:/bin"}).stdout
    assert re.match(r"graspd \d+\.\d+\.\d+ \(libtorch 2\.13\.0, CUDA available: (yes|no), "
                    r"heap: jemalloc \(background_thread:true,dirty_decay_ms:1000,"
                    r"muzzy_decay_ms:0\)\)", out), out


def test_health_subcommand_exit_codes(server: ServerProcess) -> None:
    ok = subprocess.run([str(default_binary()), "health", "--address", f"http://{server.address}"],
                        capture_output=True, text=True, check=False)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.strip() == "SERVING"
    down = subprocess.run([str(default_binary()), "health", "--address", "http://127.0.0.1:9",
                           "--timeout-secs", "1"], capture_output=True, text=True, check=False)
    assert down.returncode != 0


def test_bad_configuration_stops_startup_with_the_field_named() -> None:
    result = subprocess.run([str(default_binary()), "serve", "--concurrency-limit", "0"],
                            capture_output=True, text=True, check=False, timeout=30)
    assert result.returncode != 0
    assert "concurrency_limit" in result.stderr
