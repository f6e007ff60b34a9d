"""The compose deployment end to end (``make deploy-test``): brought up from nothing, three
replicas behind HAProxy, Prometheus scraping each.

- one client channel is balanced per call: each replica's own request counter holds a third of
  the calls, within 10 %;
- PlanGrasps on full simulated D435 frames through the balancer, open loop: each replica serves
  a third of them within 10 % (its own counter), nothing is lost, and the balancer's overhead is
  measured against the same frame planned on a replica directly;
- a robot registered through the balancer resolves on every replica at once and after all of
  them restart; a refused registration leaves no trace (the shared robot store);
- under load, a replica killed mid-run: calls sent after the balancer has taken it out all
  succeed, calls in flight on it fail only with UNAVAILABLE (counted);
- a rolling restart of every replica under load loses no call (drain + health checks).

It builds images and starts five containers, so it runs only when asked
(``GRASPD_DEPLOY_TEST=1``, which ``make deploy-test`` sets) on a machine with Docker or with
podman and docker-compose (``deploy/podman-setup.sh``). Measurements go to
``target/deploy-test/summary.json``.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import shutil
import subprocess
import threading
import time
import urllib.request
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import grpc
import numpy as np
import pytest

from graspd import Client, GraspdError

ROOT = Path(__file__).resolve().parents[1]
COMPOSE_SH = ROOT / "deploy" / "compose.sh"
LOAD_BIN = ROOT / "target" / "release" / "graspd-load"
SUMMARY = ROOT / "target" / "deploy-test" / "summary.json"
URDF = (ROOT / "robots" / "ur5e.urdf").read_text()
JOINTS = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.4])
REPLICAS = 3
PLANNER = "graspd.v1.GraspPlanner"

ENV = {
    "GRASPD_PROJECT": os.environ.get("GRASPD_PROJECT", "graspdtest"),
    "GRASPD_REPLICAS": str(REPLICAS),
    "GRASPD_PORT": os.environ.get("GRASPD_PORT", "50151"),
    "GRASPD_BALANCER_STATS_PORT": os.environ.get("GRASPD_BALANCER_STATS_PORT", "8414"),
    "GRASPD_PROMETHEUS_PORT": os.environ.get("GRASPD_PROMETHEUS_PORT", "9191"),
}
BALANCER = f"127.0.0.1:{ENV['GRASPD_PORT']}"
STATS_URL = f"http://127.0.0.1:{ENV['GRASPD_BALANCER_STATS_PORT']}/;csv"
PROMETHEUS_URL = f"http://127.0.0.1:{ENV['GRASPD_PROMETHEUS_PORT']}"


def _skip_reason() -> str | None:
    if os.environ.get("GRASPD_DEPLOY_TEST") != "1":
        return ("the compose deployment test builds images and starts five containers "
                "(minutes): run it with `make deploy-test` (GRASPD_DEPLOY_TEST=1)")
    docker_engine = shutil.which("docker") is not None and subprocess.run(
        ["docker", "info"], capture_output=True, env={**os.environ, "DOCKER_HOST": ""},
        check=False).returncode == 0
    if not docker_engine and not (shutil.which("podman") and shutil.which("docker-compose")):
        return ("no Docker engine, and podman or docker-compose is not installed "
                "(deploy/podman-setup.sh installs them; `make deploy-test` runs it)")
    return None


pytestmark = [pytest.mark.skipif(_skip_reason() is not None, reason=str(_skip_reason())),
              # The first test also waits for the images to build.
              pytest.mark.timeout(1800)]

SUMMARY_DATA: dict[str, Any] = {}


def _record(key: str, value: Any) -> None:
    SUMMARY_DATA[key] = value
    SUMMARY.parent.mkdir(parents=True, exist_ok=True)
    SUMMARY.write_text(json.dumps(SUMMARY_DATA, indent=2, sort_keys=True) + "\n")


def _run(*args: str, timeout: float = 600, check: bool = True) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(args, capture_output=True, text=True, timeout=timeout,
                            env={**os.environ, **ENV}, check=False)
    if check and result.returncode != 0:
        pytest.fail(f"{' '.join(args)} exited {result.returncode}:\n{result.stdout}\n"
                    f"{result.stderr}")
    return result


@dataclass
class Replica:
    name: str
    ip: str

    @property
    def grpc(self) -> str:
        return f"{self.ip}:50051"


@dataclass
class Deployment:
    engine: str
    up_seconds: float

    def replicas(self) -> list[Replica]:
        names = _run(self.engine, "ps", "--format", "{{.Names}}",
                     "--filter", f"label=com.docker.compose.project={ENV['GRASPD_PROJECT']}",
                     "--filter", "label=com.docker.compose.service=graspd").stdout.split()
        replicas = []
        for name in sorted(names):
            ip = _run(self.engine, "inspect", "--format",
                      "{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}", name).stdout
            replicas.append(Replica(name, ip.strip()))
        return replicas

    def servers(self) -> dict[str, str]:
        """The balancer's view: replica address → status (UP, DOWN, MAINT …)."""
        with urllib.request.urlopen(STATS_URL, timeout=2) as answer:
            text = answer.read().decode()
        rows = csv.DictReader(io.StringIO(text.lstrip("# ")))
        return {row["addr"].rsplit(":", 1)[0]: row["status"] for row in rows
                if row["pxname"] == "graspd" and row["svname"] != "BACKEND" and row["addr"]}

    def wait_all_up(self, timeout: float = 60) -> list[Replica]:
        deadline = time.monotonic() + timeout
        while True:
            replicas = self.replicas()
            try:
                servers = self.servers()
            except OSError:
                servers = {}
            if len(replicas) == REPLICAS and all(
                    servers.get(r.ip) == "UP" for r in replicas):
                return replicas
            if time.monotonic() > deadline:
                pytest.fail(f"not every replica UP after {timeout} s: replicas {replicas}, "
                            f"balancer {servers}")
            time.sleep(0.25)


@pytest.fixture(scope="module")
def deployment() -> Iterator[Deployment]:
    env = dict(line.split("=", 1) for line in _run(str(COMPOSE_SH), "env").stdout.splitlines())
    os.environ["DOCKER_HOST"] = env["DOCKER_HOST"]
    if not env["DOCKER_HOST"]:
        del os.environ["DOCKER_HOST"]
    _run(str(COMPOSE_SH), "down", "-v", "-t", "1")
    start = time.monotonic()
    _run(str(COMPOSE_SH), "up", timeout=1800)
    deployment = Deployment(env["ENGINE"], time.monotonic() - start)
    # Images built (cached or not), containers started, every replica UP in the balancer.
    _record("compose_up_s", round(deployment.up_seconds, 1))
    try:
        deployment.wait_all_up()
        yield deployment
    finally:
        logs = _run(str(COMPOSE_SH), "logs", "--no-color", "--tail", "200", check=False)
        (SUMMARY.parent / "compose.log").write_text(logs.stdout + logs.stderr)
        _run(str(COMPOSE_SH), "down", "-v", "-t", "5", check=False)


def _replica_counter(ip: str, method: str) -> dict[str, float]:
    """graspd_rpc_requests_total of one method by code, from the replica's own /metrics."""
    with urllib.request.urlopen(f"http://{ip}:9090/metrics", timeout=3) as answer:
        text = answer.read().decode()
    counts: dict[str, float] = {}
    pattern = (r'^graspd_rpc_requests_total\{method="' + re.escape(f"{PLANNER}/{method}")
               + r'",code="(\w+)"\} (\S+)$')
    for match in re.finditer(pattern, text, re.MULTILINE):
        counts[match.group(1)] = float(match.group(2))
    return counts


def test_the_image_is_small_starts_fast_and_runs_hardened(deployment: Deployment) -> None:
    engine = deployment.engine
    size = int(_run(engine, "image", "inspect", "--format", "{{.Size}}", "graspd:latest")
               .stdout.strip())
    _record("image_size_mb", round(size / 1e6))
    name = f"{ENV['GRASPD_PROJECT']}-startup"
    timings = []
    for _ in range(3):
        _run(engine, "rm", "-f", name, check=False)
        start = time.monotonic()
        _run(engine, "run", "-d", "--name", name, "--read-only", "--tmpfs", "/tmp",
             "--cap-drop", "ALL", "--security-opt", "no-new-privileges",
             "-p", "127.0.0.1::50051", "graspd:latest")
        port = _run(engine, "port", name, "50051").stdout.split(":")[-1].strip()
        with Client(f"127.0.0.1:{port}", timeout=1) as client:
            while True:
                try:
                    if client.health(PLANNER) == "SERVING":
                        break
                except GraspdError:
                    pass
                assert time.monotonic() - start < 30, "not SERVING 30 s after the start"
                time.sleep(0.02)
        timings.append(time.monotonic() - start)
        user = _run(engine, "exec", name, "id", "-u").stdout.strip()
        _run(engine, "rm", "-f", name)
        assert user == "10001"
    _record("container_start_to_serving_s", [round(t, 2) for t in timings])
    for replica in deployment.replicas():
        facts = _run(engine, "inspect", "--format",
                     "{{.HostConfig.ReadonlyRootfs}} {{.Config.User}} {{.HostConfig.NanoCpus}} "
                     "{{.HostConfig.Memory}}", replica.name).stdout.split()
        assert facts[0] == "true" and facts[1].startswith("10001"), facts
        assert int(facts[2]) > 0 and int(facts[3]) > 0, f"{replica.name} has no limits: {facts}"


def test_prometheus_scrapes_every_replica(deployment: Deployment) -> None:
    ips = {r.ip for r in deployment.replicas()}
    deadline = time.monotonic() + 30
    while True:
        with urllib.request.urlopen(f"{PROMETHEUS_URL}/api/v1/targets", timeout=3) as answer:
            targets = json.load(answer)["data"]["activeTargets"]
        up = {t["labels"]["instance"].rsplit(":", 1)[0] for t in targets
              if t["labels"]["job"] == "graspd" and t["health"] == "up"}
        if up >= ips:
            break
        assert time.monotonic() < deadline, f"Prometheus scrapes {up}, replicas are {ips}"
        time.sleep(1)


def test_one_channel_is_balanced_per_call(deployment: Deployment) -> None:
    replicas = deployment.wait_all_up()
    calls = 600
    before = {r.ip: _replica_counter(r.ip, "SolveIK").get("OK", 0.0) for r in replicas}
    with Client(BALANCER, timeout=10) as client:
        target = client.forward_kinematics("ur5e", JOINTS)
        for _ in range(calls):
            assert client.solve_ik("ur5e", target)[0].solved
    served = {r.ip: _replica_counter(r.ip, "SolveIK").get("OK", 0.0) - before[r.ip]
              for r in replicas}
    shares = {ip: n / calls for ip, n in served.items()}
    _record("balancing", {"calls": calls, "one_channel": True,
                          "per_replica": {ip: int(n) for ip, n in served.items()},
                          "shares": {ip: round(s, 4) for ip, s in shares.items()}})
    assert sum(served.values()) == calls
    for ip, share in shares.items():
        assert abs(share - 1 / REPLICAS) <= 0.1 / REPLICAS, (
            f"replica {ip} served {share:.1%} of one channel's calls (even: "
            f"{1 / REPLICAS:.1%}): {served}")


PLAN_RATE = 6.0
"""PlanGrasps calls/s through the balancer: below one server's highest rate at p99 ≤ 150 ms (8/s
on 2 cores, PROTOCOLS §5). Three replicas share the same cores, so this shows the balancer's
share and overhead, not throughput."""
PLAN_SECONDS = 20.0
WORKSPACE = [[-0.25, -0.25, -0.02], [0.25, 0.25, 0.3]]


def _planned(ip: str) -> float:
    """PlanGrasps calls a replica has answered, whatever the code."""
    return sum(_replica_counter(ip, "PlanGrasps").values())


def test_plan_grasps_through_the_balancer_is_shared_evenly(deployment: Deployment) -> None:
    if not LOAD_BIN.exists():
        pytest.skip(f"{LOAD_BIN} not built (make release)")
    from graspd.sim.frames import simulate_frame

    replicas = deployment.wait_all_up()
    # The balancer's overhead: one frame planned serially on a replica directly and through
    # the balancer, interleaved, after a warm-up call each way.
    frame = simulate_frame(seed=7, objects="700-999", clutter=5, rgb=False)
    request = {**frame.plan_input(), "workspace": WORKSPACE, "max_grasps": 10}
    seconds: dict[str, list[float]] = {"direct": [], "balancer": []}
    with Client(replicas[0].grpc, timeout=30) as direct, Client(BALANCER, timeout=30) as balanced:
        ways = {"direct": direct, "balancer": balanced}
        for _ in range(2):
            for client in ways.values():
                client.plan_grasps(**request)
        for _ in range(12):
            for way, client in ways.items():
                start = time.perf_counter()
                assert client.plan_grasps(**request).grasps, f"no grasp planned ({way})"
                seconds[way].append(time.perf_counter() - start)
    medians = {way: float(np.median(s)) * 1e3 for way, s in seconds.items()}
    time.sleep(1)
    before = {r.name: _planned(r.ip) for r in replicas}
    rows = _graspd_load(["--mix", "ik=0,plan=1,policy=0", "--rate", str(PLAN_RATE),
                         "--duration", str(PLAN_SECONDS), "--connections", "1",
                         "--max-in-flight", "64", "--timeout", "5"])()
    time.sleep(1)
    served = {r.name: _planned(r.ip) - before[r.name] for r in replicas}
    (row,) = [r for r in rows if r["rpc"] == "PlanGrasps" and r["phase"] == "steady"]
    report = {
        "offered_rps": row["offered_rps"], "achieved_rps": row["achieved_rps"],
        "calls": row["calls"], "ok": row["ok"], "errors": row["errors"],
        "p50_ms": row["p50_ms"], "p99_ms": row["p99_ms"], "p999_ms": row["p999_ms"],
        "served_by_replica": served,
        "serial_median_ms": {way: round(m, 2) for way, m in medians.items()},
        "balancer_overhead_ms": round(medians["balancer"] - medians["direct"], 2),
    }
    _record("plan_grasps_through_the_balancer", report)
    assert row["errors"] == {}, f"PlanGrasps through the balancer failed: {row['errors']}"
    # graspd-load probes each RPC of its mix once before the run: one call more served.
    assert row["ok"] == row["calls"] == sum(served.values()) - 1, (
        f"calls sent, answered and served by the replicas differ: {report}")
    even = sum(served.values()) / len(replicas)
    assert all(abs(n - even) <= 0.1 * even for n in served.values()), (
        f"replica shares not within 10 % of {even:.1f}: {served}")


def _store_missing(replica: Replica, name: str) -> str:
    return (f"robot {name!r}, registered through the balancer, is NOT_FOUND on replica "
            f"{replica.name} ({replica.ip}): the replicas do not share registered robots "
            "(the server needs a robot store, GRASPD_ROBOT_STORE, mounted in every replica)")


def test_a_robot_registered_through_the_balancer_resolves_on_every_replica(
        deployment: Deployment) -> None:
    replicas = deployment.wait_all_up()
    name = f"cell-{os.getpid()}-{int(time.time())}"
    with Client(BALANCER, timeout=30) as balanced:
        balanced.register_robot(name, URDF, base_link="base_link", tip_link="tool0")
        target = balanced.forward_kinematics(name, JOINTS)
        # Refused registrations leave nothing behind, anywhere.
        for kwargs in [{"urdf": "<robot name='x'><link name='a'/></robot>"},
                       {"tip_link": "no_such_link"}]:
            with pytest.raises(GraspdError) as refused:
                balanced.register_robot(f"{name}-broken", **{
                    "urdf": URDF, "base_link": "base_link", "tip_link": "tool0", **kwargs})
            assert refused.value.code == grpc.StatusCode.INVALID_ARGUMENT

    def resolve_everywhere(replicas: list[Replica]) -> None:
        for replica in replicas:
            with Client(replica.grpc, timeout=30) as direct:
                names = {r.name for r in direct.list_robots()}
                try:
                    poses = direct.forward_kinematics(name, JOINTS)
                except GraspdError as error:
                    if error.code == grpc.StatusCode.NOT_FOUND:
                        pytest.fail(_store_missing(replica, name))
                    raise
                np.testing.assert_allclose(poses, target, atol=1e-9)
                assert direct.solve_ik(name, target)[0].solved
                assert f"{name}-broken" not in names
                with pytest.raises(GraspdError) as unknown:
                    direct.forward_kinematics(f"{name}-broken", JOINTS)
                assert unknown.value.code == grpc.StatusCode.NOT_FOUND

    resolve_everywhere(replicas)
    # Every replica restarted: the robot is still there.
    _run(str(COMPOSE_SH), "restart", "-t", "10", "graspd")
    resolve_everywhere(deployment.wait_all_up())


@dataclass
class Call:
    start: float
    end: float
    code: str


PANDA_LOW = np.array([-2.8, -1.7, -2.8, -3.0, -2.8, 0.0, -2.8])
PANDA_HIGH = np.array([2.8, 1.7, 2.8, -0.1, 2.8, 3.7, 2.8])


class PythonLoad:
    """Paced SolveIK calls (``batch`` Panda targets, numerical: a few ms each, so some are in
    flight at any time) from ``threads`` threads over one channel to the balancer; each call's
    start, end and status is recorded."""

    def __init__(self, threads: int = 4, rate_per_thread: float = 30.0, batch: int = 64) -> None:
        self.calls: list[Call] = []
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._client = Client(BALANCER, timeout=10)
        rng = np.random.default_rng(7)
        joints = PANDA_LOW + (PANDA_HIGH - PANDA_LOW) * rng.uniform(0.1, 0.9, size=(batch, 7))
        self._targets = self._client.forward_kinematics("panda", joints)
        self._period = 1.0 / rate_per_thread
        self._workers = [threading.Thread(target=self._work, name=f"load-{i}")
                         for i in range(threads)]
        for worker in self._workers:
            worker.start()

    def _work(self) -> None:
        due = time.monotonic()
        while not self._stop.is_set():
            start = time.monotonic()
            try:
                self._client.solve_ik("panda", self._targets, mode="numerical")
                code = "OK"
            except GraspdError as error:
                code = error.code.name
            with self._lock:
                self.calls.append(Call(start, time.monotonic(), code))
            due += self._period
            time.sleep(max(0.0, due - time.monotonic()))

    def stop(self) -> list[Call]:
        self._stop.set()
        for worker in self._workers:
            worker.join()
        self._client.close()
        return self.calls


def _watch(deployment: Deployment, ip: str, stop: threading.Event,
           seen: dict[str, Any]) -> threading.Thread:
    """Records when the balancer first shows the replica at ``ip`` as not UP."""
    def watch() -> None:
        while not stop.is_set():
            try:
                status = deployment.servers().get(ip, "GONE")
            except OSError:
                status = "UP"
            if status != "UP" and "down" not in seen:
                seen["down"] = time.monotonic()
                seen["status"] = status
            time.sleep(0.05)
    thread = threading.Thread(target=watch, name="watch")
    thread.start()
    return thread


def _graspd_load(args: list[str]) -> Callable[[], list[dict[str, Any]]]:
    """Starts graspd-load against the balancer; the function returned waits for its rows."""
    process = subprocess.Popen(
        [str(LOAD_BIN), "--target", BALANCER, "--compose", "--quiet", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def rows() -> list[dict[str, Any]]:
        out, err = process.communicate(timeout=120)
        assert process.returncode == 0, f"graspd-load exited {process.returncode}:\n{err}"
        return [json.loads(line) for line in out.splitlines() if line.startswith("{")]

    return rows


def test_a_replica_killed_under_load(deployment: Deployment) -> None:
    replicas = deployment.wait_all_up()
    victim = replicas[1]
    stop, seen = threading.Event(), dict[str, Any]()
    watcher = _watch(deployment, victim.ip, stop, seen)
    report: dict[str, Any] = {"victim": victim.name}
    # A robot registered just before the kill resolves afterwards.
    robot = f"cell-kill-{os.getpid()}-{int(time.time())}"
    with Client(BALANCER, timeout=30) as balanced:
        balanced.register_robot(robot, URDF, base_link="base_link", tip_link="tool0")
    if LOAD_BIN.exists() and os.environ.get("GRASPD_DEPLOY_LOAD") != "python":
        # Three steps of 5 s: clean, the kill at 7 s (with room for graspd-load's start), and
        # after detection.
        rows = _graspd_load(["--steps", "300,300,300", "--duration", "5",
                                      "--mix", "ik=1,plan=0,policy=0", "--connections", "2"])
        time.sleep(7)
        killed_at = time.monotonic()
        _run(deployment.engine, "kill", victim.name)
        by_step = {row["step"]: row for row in rows()}
        stop.set()
        watcher.join()
        report["load"] = "graspd-load"
        report["steps"] = {step: {k: row[k] for k in (
            "offered_rps", "achieved_rps", "calls", "ok", "errors", "p50_ms", "p99_ms",
            "p999_ms")} for step, row in by_step.items()}
        errors: Counter[str] = Counter()
        for row in by_step.values():
            errors.update(row["errors"])
        report["errors"] = dict(errors)
        assert set(errors) <= {"UNAVAILABLE"}, f"calls failed otherwise than UNAVAILABLE: {errors}"
        assert not by_step[1]["errors"], f"calls failed before the kill: {by_step[1]}"
        assert not by_step[3]["errors"], (
            f"calls failed after the failure was detected: {by_step[3]}")
        assert sum(r["ok"] for r in by_step.values()) + sum(errors.values()) == sum(
            r["calls"] for r in by_step.values()), "calls unaccounted for"
    else:
        report["load"] = "python client (no graspd-load build, or GRASPD_DEPLOY_LOAD=python)"
        load = PythonLoad()
        time.sleep(4)
        killed_at = time.monotonic()
        _run(deployment.engine, "kill", victim.name)
        time.sleep(8)
        calls = load.stop()
        stop.set()
        watcher.join()
        assert "down" in seen, f"the balancer never took {victim.name} out"
        failed = [c for c in calls if c.code != "OK"]
        codes = Counter(c.code for c in failed)
        after = [c for c in calls if c.start > seen["down"]]
        report.update({
            "calls": len(calls), "failed_by_code": dict(codes),
            "calls_after_detection": len(after),
            "failed_after_detection": sum(c.code != "OK" for c in after),
        })
        assert set(codes) <= {"UNAVAILABLE"}, f"calls failed with more than UNAVAILABLE: {codes}"
        assert all(c.start >= killed_at - 0.05 for c in failed), "a call failed before the kill"
        assert not [c for c in after if c.code != "OK"], "a call after detection failed"
        assert len(after) > 100
    if "down" in seen:
        report["detected_after_s"] = round(seen["down"] - killed_at, 3)
        report["balancer_status"] = seen.get("status")
    with Client(BALANCER, timeout=30) as balanced:
        try:
            assert balanced.forward_kinematics(robot, JOINTS).shape == (4, 4)
        except GraspdError as error:
            pytest.fail(f"robot {robot!r}, registered before the kill, is lost: {error}")
    report["restarted_by_policy"] = victim.name in {r.name for r in deployment.replicas()}
    _record("kill_one_replica", report)
    # The killed replica comes back (restart policy, or started here) and rejoins.
    if not report["restarted_by_policy"]:
        _run(deployment.engine, "start", victim.name)
    deployment.wait_all_up()


def test_a_rolling_restart_under_load_loses_no_call(deployment: Deployment) -> None:
    replicas = deployment.wait_all_up()
    load = PythonLoad()
    start = time.monotonic()
    try:
        time.sleep(1)
        for replica in replicas:
            _run(deployment.engine, "stop", "-t", "20", replica.name)
            _run(deployment.engine, "start", replica.name)
            deployment.wait_all_up()
        time.sleep(1)
    finally:
        calls = load.stop()
    codes = Counter(c.code for c in calls)
    _record("rolling_restart", {"calls": len(calls), "by_code": dict(codes),
                                "seconds": round(time.monotonic() - start, 1)})
    assert codes["OK"] == len(calls), f"a rolling restart lost calls: {dict(codes)}"
