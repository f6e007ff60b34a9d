"""The grasp-success protocol (PROTOCOLS §2): rankings against random on the same scenes.

One *scene* is ``clutter`` objects dropped into a 30 × 30 cm area from a seed. One *attempt*
captures a fresh frame from the simulated D435 (0.5–0.7 m away, 40–70° above the table, random
azimuth), plans on the full frame (table included) and executes the top grasp with the
free-floating Franka Hand; with ``retries`` it goes on down the ranking of the same plan until a
grasp succeeds or ``retries`` more have failed. Attempts go on until the table is clear or
``max_attempts`` (8 in clutter, 1 for single objects).

Every ranking runs on the **same scenes**: the scene is rebuilt from its seed for each ranking,
and the camera poses, depth noise and planning seeds of attempt ``k`` of scene ``s`` are the
same for every ranking, so the candidates of the first attempt are identical and the rankings
only differ in their order. Scenes are added until every ranking has made at least ``attempts``
attempts. Everything is deterministic for a seed.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspd.errors import GraspdError
from graspd.eval.stats import newcombe_paired, paired_bootstrap, wilson

__all__ = [
    "AttemptRecord",
    "EvalConfig",
    "RankingSummary",
    "SceneRecord",
    "evaluate",
    "run_scene",
    "summarise",
]

WORKSPACE = ((-0.3, -0.3, -0.05), (0.3, 0.3, 0.4))
"""World box handed to PlanGrasps (the 30 × 30 cm drop area with margin)."""


@dataclass(frozen=True)
class EvalConfig:
    """Settings of one evaluation run."""

    objects: str = "700-999+hard"
    clutter: int = 5
    attempts: int = 300
    rankings: tuple[str, ...] = ("analytic", "random")
    seed: int = 7
    retries: int = 0
    max_attempts: int | None = None
    """Attempts per scene (default 8 in clutter, 1 for single objects)."""
    area: float = 0.3
    max_grasps: int = 10
    num_samples: int = 0
    """Candidate draw of PlanGrasps (0: the server's default)."""

    @property
    def attempts_per_scene(self) -> int:
        if self.max_attempts is not None:
            return self.max_attempts
        return 8 if self.clutter > 1 else 1


@dataclass
class AttemptRecord:
    """One attempt: whether the first grasp succeeded, whether any of the retries did."""

    scene: int
    attempt: int
    success: bool
    success_with_retries: bool
    tries: int
    failure: str | None
    grasps: int
    object_name: str | None = None


@dataclass
class SceneRecord:
    """What one ranking did on one scene."""

    scene: int
    ranking: str
    objects: int
    cleared: int
    attempts: list[AttemptRecord] = field(default_factory=list)

    @property
    def successes(self) -> int:
        return sum(a.success for a in self.attempts)

    @property
    def successes_with_retries(self) -> int:
        return sum(a.success_with_retries for a in self.attempts)


def _seed(*parts: int) -> int:
    """A 32-bit seed derived from integers (stable across platforms and Python versions)."""
    return int(np.random.SeedSequence([int(p) & 0xFFFFFFFF for p in parts]).generate_state(1)[0])


def run_scene(client: Any, specs: Sequence[Any], config: EvalConfig, scene_index: int,
              ranking: str) -> SceneRecord:
    """Build scene ``scene_index`` from its seed and clear it with ``ranking``."""
    from graspd.sim.camera import SimulatedD435, sample_camera_pose
    from graspd.sim.scene import make_scene
    from graspd.sim.trial import run_grasp_trial

    scene_seed = _seed(config.seed, scene_index, 1)
    scene = make_scene(specs, seed=scene_seed, count=config.clutter, area=config.area)
    try:
        names = {body: obj.name for body, obj in scene.objects.items()}
        record = SceneRecord(scene=scene_index, ranking=ranking, objects=len(scene.objects),
                             cleared=0)
        camera = SimulatedD435(scene.client_id)
        k = camera.intrinsics
        for attempt in range(config.attempts_per_scene):
            if not scene.objects:
                break
            rng = np.random.default_rng(_seed(config.seed, scene_index, 2, attempt))
            world_from_camera = sample_camera_pose(rng)
            frame = camera.capture(world_from_camera, seed=_seed(config.seed, scene_index, 3,
                                                                 attempt))
            try:
                plan = client.plan_grasps(
                    depth=frame.depth_mm, intrinsics=(k.fx, k.fy, k.cx, k.cy),
                    world_from_camera=world_from_camera, workspace=WORKSPACE,
                    ranking=ranking, max_grasps=config.max_grasps,
                    seed=_seed(config.seed, scene_index, 4, attempt),
                    num_samples=config.num_samples)
                grasps = plan.grasps
            except GraspdError:
                if ranking == "learned":
                    raise  # no model loaded: the caller drops the ranking
                grasps = []
            if not grasps:
                record.attempts.append(AttemptRecord(scene_index, attempt, False, False, 0,
                                                     "no_grasp", 0))
                continue
            first: bool | None = None
            any_success, failure, tries, held_name = False, None, 0, None
            for grasp in grasps[: 1 + config.retries]:
                tries += 1
                result = run_grasp_trial(scene, grasp.tcp_in_world, grasp.width)
                if first is None:
                    first = result.success
                    failure = None if result.success else str(result.failure)
                if result.success and result.object_id is not None:
                    held_name = names.get(result.object_id)
                    scene.remove_object(result.object_id)
                    record.cleared += 1
                    any_success = True
                for body in list(scene.objects):
                    if not scene.on_table(body):
                        scene.remove_object(body)
                scene.settle(max_time_s=2.0)
                if any_success or not scene.objects:
                    break
            record.attempts.append(AttemptRecord(scene_index, attempt, bool(first), any_success,
                                                 tries, failure, len(grasps), held_name))
        return record
    finally:
        scene.close()


@dataclass
class RankingSummary:
    """The protocol's figures for one ranking (one JSON line)."""

    row: dict[str, Any]

    def human(self) -> str:
        r = self.row
        vs = ""
        if r.get("vs_random") is not None:
            lo, hi = r["vs_random_ci95"]
            vs = f"{100 * r['vs_random']:+6.1f} [{100 * lo:+5.1f}, {100 * hi:+5.1f}]"
        retry = ""
        if r.get("success_with_retries") is not None:
            retry = f"{100 * r['success_with_retries']:5.1f}"
        lo, hi = r["ci95"]
        return (f"{r['ranking']:<9} {r['trials']:>5} {100 * r['success']:6.1f} "
                f"[{100 * lo:4.1f}, {100 * hi:4.1f}] {retry:>8} {100 * r['cleared']:6.1f}  {vs}")


HEADER = (f"{'ranking':<9} {'tries':>5} {'succ%':>6} {'wilson95':<12} {'retry%':>8} "
          f"{'clear%':>6}  vs random (pts, 95 %)")


def summarise(records: dict[str, list[SceneRecord]], config: EvalConfig,
              *, baseline: str = "random") -> list[RankingSummary]:
    """One row per ranking; the paired difference against ``baseline`` on the same scenes."""
    out = []
    base = records.get(baseline)
    for ranking, scenes in records.items():
        attempts = [a for s in scenes for a in s.attempts]
        n = len(attempts)
        k = sum(a.success for a in attempts)
        objects = sum(s.objects for s in scenes)
        failures: dict[str, int] = {}
        for a in attempts:
            if a.failure is not None:
                failures[a.failure] = failures.get(a.failure, 0) + 1
        row: dict[str, Any] = {
            "protocol": "grasp",
            "objects": config.objects,
            "clutter": config.clutter,
            "ranking": ranking,
            "trials": n,
            "success": round(k / n, 4) if n else 0.0,
            "ci95": [round(v, 4) for v in wilson(k, n)],
            "retries": config.retries,
            "success_with_retries": None,
            "success_with_retries_ci95": None,
            "cleared": round(sum(s.cleared for s in scenes) / objects, 4) if objects else 0.0,
            "vs_random": None,
            "vs_random_ci95": None,
            "vs_random_method": None,
            "scenes": len(scenes),
            "seed": config.seed,
            "failures": dict(sorted(failures.items())),
        }
        if config.retries > 0:
            kr = sum(a.success_with_retries for a in attempts)
            row["success_with_retries"] = round(kr / n, 4) if n else 0.0
            row["success_with_retries_ci95"] = [round(v, 4) for v in wilson(kr, n)]
        if base is not None:
            if config.attempts_per_scene == 1:
                # One attempt per scene: every attempt has its twin; Newcombe's paired interval.
                pairs = [(s.attempts[0].success, b.attempts[0].success)
                         for s, b in zip(scenes, base, strict=True) if s.attempts and b.attempts]
                diff, ci = newcombe_paired([p[0] for p in pairs], [p[1] for p in pairs])
                row["vs_random_method"] = "newcombe paired (per scene-attempt)"
            else:
                diff, ci = paired_bootstrap(
                    [s.successes for s in scenes], [len(s.attempts) for s in scenes],
                    [b.successes for b in base], [len(b.attempts) for b in base],
                    seed=config.seed)
                row["vs_random_method"] = "bootstrap over paired scenes (4000)"
            row["vs_random"] = round(diff, 4)
            row["vs_random_ci95"] = [round(v, 4) for v in ci]
        out.append(RankingSummary(row))
    return out


def evaluate(client: Any, config: EvalConfig, *,
             progress: Callable[[str], None] | None = None) -> dict[str, list[SceneRecord]]:
    """Run every ranking of ``config`` on the same scenes until each has ``attempts`` attempts.

    A ranking the server cannot serve (``learned`` without a model) is dropped with a note to
    ``progress``. Returns the scene records per ranking, scenes in the same order for all.
    """
    from graspd.sim.objects import object_specs

    specs = object_specs(config.objects, seed=config.seed)
    rankings = list(config.rankings)
    records: dict[str, list[SceneRecord]] = {r: [] for r in rankings}
    started = time.perf_counter()
    scene_index = 0
    while rankings and min(sum(len(s.attempts) for s in records[r]) for r in rankings) \
            < config.attempts:
        for ranking in list(rankings):
            try:
                record = run_scene(client, specs, config, scene_index, ranking)
            except GraspdError as error:
                if progress is not None:
                    progress(f"ranking {ranking} dropped: {error}")
                rankings.remove(ranking)
                del records[ranking]
                continue
            records[ranking].append(record)
        scene_index += 1
        if progress is not None and rankings:
            done = {r: sum(len(s.attempts) for s in records[r]) for r in rankings}
            rates = " ".join(
                f"{r}={sum(s.successes for s in records[r])}/{done[r]}" for r in rankings)
            progress(f"scene {scene_index}: {rates} ({time.perf_counter() - started:.0f} s)")
    return records


def stderr_progress(message: str) -> None:
    """A progress line on stderr."""
    print(f"[graspd-eval] {message}", file=sys.stderr, flush=True)
