"""The offline checks of the deployment files (deploy/validate.py, `make deploy-validate`):
the shipped files pass, and the mistakes they exist to catch are caught."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
VALIDATE = ROOT / "deploy" / "validate.py"
K8S = ROOT / "deploy" / "k8s"


def _validate(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(VALIDATE), *args], capture_output=True,
                          text=True, timeout=60, check=False)


def test_the_shipped_deployment_files_validate() -> None:
    result = _validate()
    assert result.returncode == 0, result.stderr
    assert "valid for Kubernetes" in result.stdout


@pytest.mark.parametrize(("file", "old", "new", "expected"), [
    ("deployment.yaml", "readOnlyRootFilesystem: true", "readOnlyRootFileSystem: true",
     "'readOnlyRootFileSystem' was unexpected"),
    ("deployment.yaml", "readOnlyRootFilesystem: true", "readOnlyRootFilesystem: false",
     "root filesystem not read-only"),
    ("robot-store.yaml", "accessModes: [ReadWriteMany]", "accessModes: [ReadWriteOnce]",
     "replicas share it: ReadWriteMany"),
    ("deployment.yaml", "mountPath: /var/lib/graspd/robots", "mountPath: /data",
     "no PersistentVolumeClaim mounted at GRASPD_ROBOT_STORE"),
    ("deployment.yaml", "terminationGracePeriodSeconds: 35", "terminationGracePeriodSeconds: 20",
     "terminationGracePeriodSeconds 20 <="),
    ("deployment.yaml",
     "              service: graspd.v1.GraspPlanner\n            periodSeconds: 2",
     "            periodSeconds: 2", "readinessProbe must ask for graspd.v1.GraspPlanner"),
    ("service-headless.yaml", "clusterIP: None", "clusterIP: 10.0.0.10",
     "no headless Service"),
])
def test_a_broken_manifest_is_refused(tmp_path: Path, file: str, old: str, new: str,
                                      expected: str) -> None:
    broken = tmp_path / "k8s"
    shutil.copytree(K8S, broken)
    text = (broken / file).read_text()
    assert old in text
    (broken / file).write_text(text.replace(old, new, 1))
    result = _validate("--k8s-dir", str(broken))
    assert result.returncode == 1
    assert expected in result.stderr, result.stderr


def test_compose_publishes_on_loopback_only(tmp_path: Path) -> None:
    compose = tmp_path / "compose.yaml"
    compose.write_text((ROOT / "deploy" / "compose.yaml").read_text().replace(
        '"127.0.0.1:${GRASPD_PORT:-50051}:50051"', '"${GRASPD_PORT:-50051}:50051"'))
    result = _validate("--compose", str(compose))
    assert result.returncode == 1
    assert "beyond 127.0.0.1" in result.stderr


def test_the_balancer_health_check_is_the_generated_one(tmp_path: Path) -> None:
    config = tmp_path / "haproxy.cfg"
    text = (ROOT / "deploy" / "haproxy" / "haproxy.cfg").read_text()
    config.write_text(text.replace("tcp-check expect binary 00000000020801",
                                   "tcp-check expect binary 00000000020802"))
    result = _validate("--haproxy", str(config))
    assert result.returncode == 1
    assert "grpc_health_check.py" in result.stderr
