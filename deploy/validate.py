#!/usr/bin/env python3
"""Offline checks of the deployment files (`make deploy-validate`, part of `make lint`).

1. deploy/k8s: renders the kustomization (its `resources`, `namespace` and `images`; where
   `kubectl kustomize` runs, its output must be the same objects) and validates every object
   against the Kubernetes OpenAPI schemas that kubernetes-validate ships, strict (no unknown
   fields), for the oldest and newest Kubernetes releases supported here; then the rules the
   schemas cannot say: probes on the gRPC port, non-root, read-only root filesystem, limits,
   the robot store ReadWriteMany and mounted where GRASPD_ROBOT_STORE points, selectors that
   match, a grace period longer than the preStop pause plus the drain.
2. deploy/compose.yaml: ports published on 127.0.0.1 only, limits and a read-only root on every
   service, the robot store shared by the replicas.
3. deploy/haproxy/haproxy.cfg: its gRPC health check is what grpc_health_check.py generates.

Exits 1 with one line per problem. Usage: python3 deploy/validate.py [--k8s-dir DIR]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import kubernetes_validate
import yaml

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "haproxy"))
import grpc_health_check  # noqa: E402

# Oldest with GA gRPC probes (1.27) and the newest kubernetes-validate ships schemas for.
KUBERNETES_VERSIONS = ("1.27.0", "1.37.0")
CLUSTER_SCOPED = {"Namespace", "PersistentVolume", "StorageClass", "ClusterRole",
                  "ClusterRoleBinding", "PriorityClass"}
GRPC_PORT = 50051
PLANNER = "graspd.v1.GraspPlanner"
Doc = dict[str, Any]


def _load_yaml(path: Path) -> Iterator[Doc]:
    with path.open() as f:
        for doc in yaml.safe_load_all(f):
            if doc:
                yield doc


def render(directory: Path) -> list[Doc]:
    """What `kustomize build` gives for the subset used here: resources (files or folders
    with their own kustomization), then namespace and images."""
    kustomization = next(iter(_load_yaml(directory / "kustomization.yaml")))
    unknown = set(kustomization) - {"apiVersion", "kind", "namespace", "resources", "images"}
    if unknown:
        raise ValueError(f"{directory}/kustomization.yaml: this renderer does not know "
                         f"{sorted(unknown)}")
    docs: list[Doc] = []
    for resource in kustomization.get("resources", []):
        path = directory / resource
        docs.extend(render(path) if path.is_dir() else _load_yaml(path))
    namespace = kustomization.get("namespace")
    for doc in docs:
        if namespace and doc["kind"] not in CLUSTER_SCOPED:
            doc.setdefault("metadata", {})["namespace"] = namespace
        for container in _containers(doc):
            for image in kustomization.get("images", []):
                name, _, tag = container["image"].partition(":")
                if name == image["name"]:
                    new_name = image.get("newName", name)
                    new_tag = image.get("newTag", tag)
                    container["image"] = f"{new_name}:{new_tag}" if new_tag else new_name
    return docs


def _pod_spec(doc: Doc) -> Doc | None:
    if doc.get("kind") in {"Deployment", "StatefulSet", "DaemonSet", "ReplicaSet", "Job"}:
        spec: Doc = doc["spec"]["template"]["spec"]
        return spec
    return None


def _containers(doc: Doc) -> list[Doc]:
    spec = _pod_spec(doc)
    if spec is None:
        return []
    return [*spec.get("initContainers", []), *spec.get("containers", [])]


def _key(doc: Doc) -> tuple[str, str, str]:
    meta = doc.get("metadata", {})
    return (doc.get("kind", ""), meta.get("namespace", ""), meta.get("name", ""))


def kubectl_kustomize(directory: Path) -> list[Doc] | None:
    """`kubectl kustomize` of the folder where kubectl is installed and works offline."""
    if shutil.which("kubectl") is None:
        return None
    try:
        result = subprocess.run(["kubectl", "kustomize", str(directory)], capture_output=True,
                                text=True, timeout=20, check=False)
    except subprocess.TimeoutExpired:
        return None
    if result.returncode != 0:
        return None
    return [doc for doc in yaml.safe_load_all(result.stdout) if doc]


def schema_problems(docs: list[Doc]) -> list[str]:
    problems = []
    for doc in docs:
        for version in KUBERNETES_VERSIONS:
            try:
                kubernetes_validate.validate(doc, version, strict=True)
            except kubernetes_validate.ValidationError as error:
                path = ".".join(str(p) for p in error.path)
                problems.append(f"{'/'.join(_key(doc))}: Kubernetes {version}: {path}: "
                                f"{error.message}")
            except kubernetes_validate.SchemaNotFoundError as error:
                problems.append(f"{'/'.join(_key(doc))}: {error.message}")
    return problems


def _by_kind(docs: list[Doc], kind: str) -> list[Doc]:
    return [d for d in docs if d.get("kind") == kind]


def _matches(selector: dict[str, str], labels: dict[str, str]) -> bool:
    return all(labels.get(k) == v for k, v in selector.items())


def rule_problems(docs: list[Doc]) -> list[str]:
    """What the schemas cannot check."""
    problems: list[str] = []

    def need(condition: bool, what: str) -> None:
        if not condition:
            problems.append(what)

    config = {k: v for cm in _by_kind(docs, "ConfigMap") for k, v in cm.get("data", {}).items()}
    store_path = config.get("GRASPD_ROBOT_STORE")
    need(store_path is not None, "ConfigMap: no GRASPD_ROBOT_STORE")
    claims = {c["metadata"]["name"]: c for c in _by_kind(docs, "PersistentVolumeClaim")}
    deployments = _by_kind(docs, "Deployment")
    need(len(deployments) == 1, f"expected one Deployment, found {len(deployments)}")
    for deployment in deployments:
        name = deployment["metadata"]["name"]
        spec = deployment["spec"]
        pod = spec["template"]["spec"]
        pod_labels = spec["template"]["metadata"].get("labels", {})
        need(_matches(spec["selector"]["matchLabels"], pod_labels),
             f"Deployment {name}: selector does not match the pod labels")
        need(spec.get("strategy", {}).get("rollingUpdate", {}).get("maxUnavailable") == 0,
             f"Deployment {name}: a rollout may drop capacity (maxUnavailable is not 0)")
        pod_security = pod.get("securityContext", {})
        need(pod_security.get("runAsNonRoot") is True, f"Deployment {name}: runAsNonRoot unset")
        need(pod_security.get("runAsUser", 0) != 0, f"Deployment {name}: runs as uid 0")
        volumes = {v["name"]: v for v in pod.get("volumes", [])}
        for container in _containers(deployment):
            where = f"Deployment {name}, container {container['name']}"
            security = container.get("securityContext", {})
            need(security.get("readOnlyRootFilesystem") is True,
                 f"{where}: root filesystem not read-only")
            need(security.get("allowPrivilegeEscalation") is False,
                 f"{where}: privilege escalation allowed")
            need("ALL" in security.get("capabilities", {}).get("drop", []),
                 f"{where}: capabilities not dropped")
            resources = container.get("resources", {})
            for kind in ("requests", "limits"):
                for resource in ("cpu", "memory"):
                    need(resource in resources.get(kind, {}),
                         f"{where}: no {resource} in resources.{kind}")
            ports = {p.get("name"): p["containerPort"] for p in container.get("ports", [])}
            need(ports.get("grpc") == GRPC_PORT, f"{where}: no port grpc={GRPC_PORT}")
            for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
                grpc = container.get(probe, {}).get("grpc")
                need(grpc is not None and grpc.get("port") == GRPC_PORT,
                     f"{where}: {probe} is not a gRPC probe on {GRPC_PORT}")
            need(container.get("readinessProbe", {}).get("grpc", {}).get("service") == PLANNER,
                 f"{where}: readinessProbe must ask for {PLANNER} (NOT_SERVING while draining)")
            need(container.get("livenessProbe", {}).get("grpc", {}).get("service", "") == "",
                 f"{where}: livenessProbe must ask for the whole server (SERVING while draining)")
            env_from = {e["configMapRef"]["name"] for e in container.get("envFrom", [])
                        if "configMapRef" in e}
            need(bool(env_from & {cm["metadata"]["name"] for cm in _by_kind(docs, "ConfigMap")}),
                 f"{where}: takes no ConfigMap as its environment")
            mounts = {m["mountPath"]: m["name"] for m in container.get("volumeMounts", [])}
            store_volume = volumes.get(mounts.get(store_path or "", ""), {})
            claim_name = store_volume.get("persistentVolumeClaim", {}).get("claimName")
            need(claim_name in claims,
                 f"{where}: no PersistentVolumeClaim mounted at GRASPD_ROBOT_STORE={store_path}")
            if claim_name in claims:
                need("ReadWriteMany" in claims[claim_name]["spec"].get("accessModes", []),
                     f"PersistentVolumeClaim {claim_name}: replicas share it: ReadWriteMany")
            need("/tmp" in mounts, f"{where}: no writable /tmp under a read-only root")
            pre_stop = container.get("lifecycle", {}).get("preStop", {}).get("exec", {})
            pause = next((float(a) for a in pre_stop.get("command", [])[1:2]
                          if a.replace(".", "", 1).isdigit()), 0.0)
            need(pause > 0, f"{where}: no preStop pause before the drain")
            drain = float(config.get("GRASPD_SHUTDOWN_GRACE_SECS", 30))
            grace = pod.get("terminationGracePeriodSeconds", 30)
            need(grace > pause + drain,
                 f"Deployment {name}: terminationGracePeriodSeconds {grace} <= preStop {pause} "
                 f"+ GRASPD_SHUTDOWN_GRACE_SECS {drain}")
        for service in _by_kind(docs, "Service"):
            if _matches(service["spec"].get("selector", {}), pod_labels):
                continue
            problems.append(f"Service {service['metadata']['name']}: selects no graspd pod")
        for kind in ("HorizontalPodAutoscaler",):
            for hpa in _by_kind(docs, kind):
                need(hpa["spec"]["scaleTargetRef"]["name"] == name,
                     f"{kind} {hpa['metadata']['name']}: does not scale Deployment {name}")
                need(hpa["spec"].get("minReplicas", 1) >= 2,
                     f"{kind} {hpa['metadata']['name']}: minReplicas below 2")
        for pdb in _by_kind(docs, "PodDisruptionBudget"):
            need(_matches(pdb["spec"]["selector"]["matchLabels"], pod_labels),
                 f"PodDisruptionBudget {pdb['metadata']['name']}: selects no graspd pod")
    services = _by_kind(docs, "Service")
    need(any(s["spec"].get("clusterIP") == "None" for s in services),
         "no headless Service for client-side balancing")
    for kind in ("HorizontalPodAutoscaler", "PodDisruptionBudget", "PersistentVolumeClaim"):
        need(bool(_by_kind(docs, kind)), f"no {kind}")
    return problems


def compose_problems(path: Path) -> list[str]:
    problems: list[str] = []
    compose = next(iter(_load_yaml(path)))
    services = compose["services"]
    for name, service in services.items():
        for port in service.get("ports", []):
            if not str(port).startswith("127.0.0.1:"):
                problems.append(f"{path.name}: {name} publishes {port} beyond 127.0.0.1")
        if not service.get("read_only"):
            problems.append(f"{path.name}: {name} has a writable root filesystem")
        limits = service.get("deploy", {}).get("resources", {}).get("limits", {})
        if not {"cpus", "memory"} <= set(limits):
            problems.append(f"{path.name}: {name} has no cpus and memory limits")
    graspd = services.get("graspd", {})
    store = graspd.get("environment", {}).get("GRASPD_ROBOT_STORE")
    mounts = [str(v).split(":") for v in graspd.get("volumes", [])]
    if not any(len(m) >= 2 and m[1] == store and m[0] in compose.get("volumes", {})
               for m in mounts):
        problems.append(f"{path.name}: graspd's GRASPD_ROBOT_STORE ({store}) is not a named "
                        "volume the replicas share")
    return problems


def haproxy_problems(path: Path) -> list[str]:
    text = [line.strip() for line in path.read_text().splitlines()]
    expected = grpc_health_check.config_lines()
    start = text.index(expected[0]) if expected[0] in text else -1
    if start < 0 or text[start:start + len(expected)] != expected:
        return [f"{path}: the tcp-check lines differ from `python3 "
                "deploy/haproxy/grpc_health_check.py`; paste its output"]
    return []


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--k8s-dir", type=Path, default=HERE / "k8s")
    parser.add_argument("--compose", type=Path, default=HERE / "compose.yaml")
    parser.add_argument("--haproxy", type=Path, default=HERE / "haproxy" / "haproxy.cfg")
    args = parser.parse_args()

    docs = render(args.k8s_dir)
    problems = []
    reference = kubectl_kustomize(args.k8s_dir)
    if reference is not None:
        ours = sorted(docs, key=_key)
        theirs = sorted(reference, key=_key)
        if ours != theirs:
            problems.append(f"{args.k8s_dir}: this renderer and `kubectl kustomize` disagree "
                            f"({[_key(d) for d in ours]} vs {[_key(d) for d in theirs]})")
    problems += schema_problems(docs)
    if not problems:  # the rules read fields the schemas have checked
        problems += rule_problems(docs)
    problems += compose_problems(args.compose)
    problems += haproxy_problems(args.haproxy)
    for problem in problems:
        print(f"deploy-validate: {problem}", file=sys.stderr)
    if problems:
        return 1
    kinds = ", ".join(sorted({d["kind"] for d in docs}))
    print(f"deploy-validate: {len(docs)} Kubernetes objects ({kinds}) valid for Kubernetes "
          f"{' and '.join(KUBERNETES_VERSIONS)}"
          f"{', same as kubectl kustomize' if reference is not None else ''}; compose.yaml "
          "and haproxy.cfg consistent")
    return 0


if __name__ == "__main__":
    sys.exit(main())
