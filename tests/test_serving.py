"""Serving behaviour under load and shutdown, each against its own server process: graceful
drain on SIGTERM, the concurrency limit, and the unary deadline."""

from __future__ import annotations

import os
import struct
import time
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import grpc
import numpy as np
import pytest

from graspd import GraspdError
from graspd.process import ServerProcess


def _far_targets(n: int) -> np.ndarray:
    """Targets out of the Panda's reach: each numerical solve spends its whole budget."""
    targets = np.tile(np.eye(4), (n, 1, 1))
    targets[:, 0, 3] = 3.0
    return targets


def _slow_ik(server: ServerProcess, seconds: float) -> list:
    budget_us = 20_000
    with server.client(timeout=120) as client:
        return client.solve_ik("panda", _far_targets(int(seconds * 1e6 / budget_us)),
                               mode="numerical", timeout_us=budget_us)


def _gauge(server: ServerProcess, name: str) -> float | None:
    text = urllib.request.urlopen(server.metrics_url, timeout=5).read().decode()
    for line in text.splitlines():
        if line.startswith(name + " "):
            return float(line.split()[1])
    return None


def _in_flight(server: ServerProcess) -> float:
    return _gauge(server, "graspd_rpc_in_flight") or 0.0


def _wait_in_flight(server: ServerProcess, n: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while _in_flight(server) < n:
        assert time.monotonic() < deadline, "call never became in-flight"
        time.sleep(0.02)


def test_sigterm_lets_the_in_flight_call_finish() -> None:
    with ServerProcess() as server, ThreadPoolExecutor(1) as pool:
        call = pool.submit(_slow_ik, server, 2.0)
        _wait_in_flight(server, 1)
        started = time.monotonic()
        server.terminate()
        results = call.result(timeout=60)
        assert len(results) == 100
        assert all(r.status in ("UNREACHABLE", "TIMEOUT") for r in results)
        assert server.wait(timeout=30) == 0
        assert time.monotonic() - started > 0.5, "the server did not wait for the call"
        log = server.log()
        assert "SIGTERM received" in log
        assert "stopped" in log


def test_metrics_report_the_heap() -> None:
    with ServerProcess() as server:
        deadline = time.monotonic() + 10
        while (allocated := _gauge(server, "graspd_heap_allocated_bytes")) is None:
            assert time.monotonic() < deadline, "no heap gauge in the metrics"
            time.sleep(0.1)
        resident = _gauge(server, "graspd_heap_resident_bytes")
        assert resident is not None
        # The heap is the process's malloc, so libtorch's allocations are counted: a server with
        # its models loaded holds tens of MB (about 60; Rust's own allocations alone are about 1).
        # No heap keeps fewer resident bytes than it has live.
        assert 20e6 < allocated <= resident < 4e9, (allocated, resident)


def test_calls_past_the_concurrency_limit_are_refused_while_health_answers() -> None:
    with ServerProcess(args=["--concurrency-limit", "1"]) as server, ThreadPoolExecutor(1) as pool:
        call = pool.submit(_slow_ik, server, 1.5)
        _wait_in_flight(server, 1)
        with server.client() as client:
            with pytest.raises(GraspdError) as err:
                client.list_robots()
            assert err.value.code == grpc.StatusCode.RESOURCE_EXHAUSTED
            assert "concurrency_limit" in err.value.details
            assert client.health() == "SERVING"
        assert len(call.result(timeout=60)) == 75
        with server.client() as client:
            assert client.list_robots()


def test_a_call_past_the_deadline_is_cut_with_deadline_exceeded() -> None:
    with ServerProcess(args=["--request-timeout-secs", "0.3"]) as server:
        started = time.monotonic()
        with pytest.raises(GraspdError) as err:
            _slow_ik(server, 3.0)
        assert err.value.code == grpc.StatusCode.DEADLINE_EXCEEDED
        assert "deadline" in err.value.details
        assert time.monotonic() - started < 2.5
        with server.client() as client:
            assert client.health() == "SERVING"


def _cpu_latency_limit_us() -> int:
    with open("/dev/cpu_dma_latency", "rb") as device:
        return struct.unpack("i", device.read(4))[0]


def test_low_latency_holds_the_cpu_latency_limit_while_serving() -> None:
    """As root the server holds the 0 µs limit exactly while it runs; without write access to
    the device it refuses to start and says why."""
    device = Path("/dev/cpu_dma_latency")
    if not (device.exists() and os.access(device, os.W_OK)):
        with pytest.raises(RuntimeError) as err:
            ServerProcess(args=["--low-latency"]).start()
        assert "/dev/cpu_dma_latency" in str(err.value)
        return
    before = _cpu_latency_limit_us()
    with ServerProcess(args=["--low-latency"]) as server:
        assert _cpu_latency_limit_us() == 0
        with server.client() as client:
            assert client.health() == "SERVING"
            target = client.forward_kinematics("ur5e", [0.3, -1.2, 1.4, -1.6, -1.5, 0.2])
            [solution] = client.solve_ik("ur5e", target)
            assert solution.solved, solution.message
        assert "idle cores poll" in server.log()
        server.terminate()
        assert server.wait(timeout=30) == 0
    assert _cpu_latency_limit_us() == before
