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

**The field's measures, beside ours** (PROTOCOLS §2, as the VGN/GIGA clutter-removal experiments
report them), with ``scene="pile"`` or ``"packed"`` (:class:`graspd.sim.scene.SceneStyle`; our
headline style is ``"drop"``): a scene is a *round*, and a round follows the field's rule
(:func:`round_stop`): it stops when the table is clear, when no grasp comes back, or after 2
failed grasps in a row, and executes only the top grasp of each plan. Besides our keys each row
reports **GSR** = held / executed grasps (a "no grasp" answer is not an executed grasp) with its
Wilson interval, **DR** = objects removed / objects placed, pooled over rounds, the number of
rounds, and both paired against random over the same rounds (:func:`field_measures`). Objects
pushed off the table or out of the planning area are taken out and not counted as removed.
``noise=True`` adds the per-frame depth-scale factor (σ = ``depth_scale_sigma``, 3 %) to the
D435 model (:func:`graspd.sim.camera.depth_scale_factor`); it is off for our headline.
``known_table=True`` gives the server the table plane (world z = ``TABLE_TOP_Z``), as a
calibrated cell would, so that it measures and undoes each frame's depth-scale factor
(``PlanGraspsRequest.support_plane_in_world``).
"""

from __future__ import annotations

import enum
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspd.errors import GraspdError
from graspd.eval.stats import newcombe_paired, paired_bootstrap, wilson

__all__ = [
    "FIELD_FAILURES_IN_A_ROW",
    "FIELD_HEADER",
    "HEADER",
    "KEEP_WITHIN",
    "SCENE_STYLES",
    "AttemptRecord",
    "EvalConfig",
    "FieldMeasures",
    "Outcome",
    "RankingSummary",
    "SceneRecord",
    "evaluate",
    "field_measures",
    "header",
    "round_stop",
    "run_scene",
    "summarise",
]

WORKSPACE = ((-0.3, -0.3, -0.05), (0.3, 0.3, 0.4))
"""World box handed to PlanGrasps (the 30 × 30 cm drop area with margin)."""
KEEP_WITHIN = 0.25
"""Pile and packed rounds take out objects whose centre leaves |x|, |y| <= this (m): 5 cm inside
the planning box, as the field removes objects that leave its workspace."""
SCENE_STYLES = ("drop", "pile", "packed")
"""Scene styles (:class:`graspd.sim.scene.SceneStyle`): ours (``drop``) and the field's."""
FIELD_FAILURES_IN_A_ROW = 2
"""The field's round rule: a round stops after this many failed grasps in a row."""


class Outcome(enum.StrEnum):
    """What one attempt came to, for the field's round rule."""

    HELD = "held"
    """A grasp was executed and held the object."""
    FAILED = "failed"
    """A grasp was executed and failed."""
    NO_GRASP = "no_grasp"
    """No grasp came back (not an executed grasp)."""


def round_stop(outcomes: Sequence[Outcome | str], objects_left: int, *,
               failures_in_a_row: int = FIELD_FAILURES_IN_A_ROW) -> str | None:
    """The field's round rule: why a round stops after ``outcomes``, or ``None`` to go on.

    ``"cleared"`` when no object is left, ``"no_grasp"`` when the last attempt got no grasp,
    ``"failures"`` after ``failures_in_a_row`` failed grasps in a row (a held grasp resets the
    count).

    >>> round_stop(["failed", "held", "failed"], 2) is None
    True
    >>> round_stop(["failed", "failed"], 3), round_stop(["held", "no_grasp"], 2)
    ('failures', 'no_grasp')
    """
    if objects_left <= 0:
        return "cleared"
    if outcomes and Outcome(outcomes[-1]) is Outcome.NO_GRASP:
        return "no_grasp"
    tail = [Outcome(o) for o in outcomes[-failures_in_a_row:]]
    if len(tail) == failures_in_a_row and all(o is Outcome.FAILED for o in tail):
        return "failures"
    return None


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
    scene: str = "drop"
    """Scene style: ``drop`` (ours), ``pile`` or ``packed`` (the field's, with its round rule)."""
    noise: bool = False
    """Add the per-frame depth-scale factor to the D435 model."""
    depth_scale_sigma: float = 0.03
    """σ of the depth-scale factor when ``noise`` is on."""
    box: float = 0.2
    """Side (m) of the pile's box and of the square the packed style places centres in."""
    known_table: bool = False
    """Give the server the table plane, so that it undoes the frame's depth-scale factor."""

    def __post_init__(self) -> None:
        if self.scene not in SCENE_STYLES:
            raise ValueError(f"scene: expected one of {', '.join(SCENE_STYLES)}, got "
                             f"{self.scene!r}")
        if self.field_rule and self.retries:
            raise ValueError("retries: the field's round rule executes one grasp per attempt")
        if self.field_rule and self.max_attempts is not None:
            raise ValueError("max_attempts: the field's round rule decides when a round stops")

    @property
    def field_rule(self) -> bool:
        """Whether rounds follow the field's rule (pile and packed) rather than ours."""
        return self.scene != "drop"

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

    @property
    def outcome(self) -> Outcome:
        """Held, failed, or no grasp (the first grasp of the attempt)."""
        if self.failure == Outcome.NO_GRASP:
            return Outcome.NO_GRASP
        return Outcome.HELD if self.success else Outcome.FAILED


@dataclass
class SceneRecord:
    """What one ranking did on one scene."""

    scene: int
    ranking: str
    objects: int
    cleared: int
    attempts: list[AttemptRecord] = field(default_factory=list)
    stop: str | None = None
    """Why the scene ended: ``cleared``, ``max_attempts``, or the field's ``no_grasp`` and
    ``failures``."""

    @property
    def successes(self) -> int:
        return sum(a.success for a in self.attempts)

    @property
    def executed(self) -> int:
        """Attempts that executed a grasp (a "no grasp" answer is not one)."""
        return sum(a.outcome is not Outcome.NO_GRASP for a in self.attempts)

    @property
    def successes_with_retries(self) -> int:
        return sum(a.success_with_retries for a in self.attempts)


def _seed(*parts: int) -> int:
    """A 32-bit seed derived from integers (stable across platforms and Python versions)."""
    return int(np.random.SeedSequence([int(p) & 0xFFFFFFFF for p in parts]).generate_state(1)[0])


def _stop(config: EvalConfig, outcomes: Sequence[Outcome], objects_left: int) -> str | None:
    """Why a scene ends now: the field's round rule, or ours (clear, or the attempt budget)."""
    if config.field_rule:
        return round_stop(outcomes, objects_left)
    if objects_left <= 0:
        return "cleared"
    if len(outcomes) >= config.attempts_per_scene:
        return "max_attempts"
    return None


def run_scene(client: Any, specs: Sequence[Any], config: EvalConfig, scene_index: int,
              ranking: str) -> SceneRecord:
    """Build scene ``scene_index`` from its seed and clear it with ``ranking``."""
    from graspd.sim.camera import D435Options, SimulatedD435, sample_camera_pose
    from graspd.sim.scene import TABLE_TOP_Z, make_scene
    from graspd.sim.trial import TrialOptions, run_grasp_trial

    scene_seed = _seed(config.seed, scene_index, 1)
    scene = make_scene(specs, seed=scene_seed, count=config.clutter, area=config.area,
                       style=config.scene, box=config.box, keep_within=KEEP_WITHIN)
    within = KEEP_WITHIN if config.field_rule else None
    try:
        names = {body: obj.name for body, obj in scene.objects.items()}
        record = SceneRecord(scene=scene_index, ranking=ranking, objects=len(scene.objects),
                             cleared=0)
        sigma = config.depth_scale_sigma if config.noise else 0.0
        camera = SimulatedD435(scene.client_id, options=D435Options(depth_scale_sigma=sigma))
        outcomes: list[Outcome] = []
        attempt = 0
        while (stop := _stop(config, outcomes, len(scene.objects))) is None:
            rng = np.random.default_rng(_seed(config.seed, scene_index, 2, attempt))
            world_from_camera = sample_camera_pose(rng)
            frame = camera.capture(world_from_camera, seed=_seed(config.seed, scene_index, 3,
                                                                 attempt))
            try:
                plan = client.plan_grasps(
                    **frame.plan_input(), workspace=WORKSPACE,
                    ranking=ranking, max_grasps=config.max_grasps,
                    seed=_seed(config.seed, scene_index, 4, attempt),
                    num_samples=config.num_samples,
                    support_plane=(0.0, 0.0, 1.0, -TABLE_TOP_Z) if config.known_table else None)
                grasps = plan.grasps
            except GraspdError:
                if ranking == "learned":
                    raise  # no model loaded: the caller drops the ranking
                grasps = []
            if not grasps:
                record.attempts.append(AttemptRecord(scene_index, attempt, False, False, 0,
                                                     str(Outcome.NO_GRASP), 0))
                outcomes.append(Outcome.NO_GRASP)
                attempt += 1
                continue
            first: bool | None = None
            any_success, failure, tries, held_name = False, None, 0, None
            for grasp in grasps[: 1 + config.retries]:
                tries += 1
                result = run_grasp_trial(scene, grasp.tcp_in_world, grasp.width,
                                         options=TrialOptions.executing(grasp))
                if first is None:
                    first = result.success
                    failure = None if result.success else str(result.failure)
                if result.success and result.object_id is not None:
                    held_name = names.get(result.object_id)
                    scene.remove_object(result.object_id)
                    record.cleared += 1
                    any_success = True
                for body in scene.strays(within=within):
                    scene.remove_object(body)
                scene.settle(max_time_s=2.0)
                if any_success or not scene.objects:
                    break
            done = AttemptRecord(scene_index, attempt, bool(first), any_success, tries, failure,
                                 len(grasps), held_name)
            record.attempts.append(done)
            outcomes.append(done.outcome)
            attempt += 1
        record.stop = stop
        return record
    finally:
        scene.close()


@dataclass(frozen=True)
class FieldMeasures:
    """The field's measures over rounds: GSR = held / executed, DR = removed / placed."""

    held: int
    executed: int
    removed: int
    placed: int
    rounds: int

    @property
    def gsr(self) -> float:
        """Grasp success rate (0 with no executed grasp)."""
        return self.held / self.executed if self.executed else 0.0

    @property
    def gsr_ci95(self) -> tuple[float, float]:
        """Wilson 95 % interval of the GSR."""
        return wilson(self.held, self.executed)

    @property
    def dr(self) -> float:
        """Declutter rate, pooled over rounds (0 with no object placed)."""
        return self.removed / self.placed if self.placed else 0.0


def field_measures(scenes: Sequence[SceneRecord]) -> FieldMeasures:
    """GSR and DR of one ranking's rounds (pooled: sums over rounds, then the ratios)."""
    return FieldMeasures(held=sum(s.successes for s in scenes),
                         executed=sum(s.executed for s in scenes),
                         removed=sum(s.cleared for s in scenes),
                         placed=sum(s.objects for s in scenes),
                         rounds=len(scenes))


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
        line = (f"{r['ranking']:<9} {r['trials']:>5} {100 * r['success']:6.1f} "
                f"[{100 * lo:4.1f}, {100 * hi:4.1f}] {retry:>8} {100 * r['cleared']:6.1f}  {vs}")
        if r.get("vs_analytic") is not None:
            alo, ahi = r["vs_analytic_ci95"]
            line += (f"  (vs analytic {100 * r['vs_analytic']:+.1f} "
                     f"[{100 * alo:+.1f}, {100 * ahi:+.1f}])")
        if r.get("gsr") is None:
            return line
        glo, ghi = r["gsr_ci95"]
        field_vs = ""
        for key in ("gsr", "dr"):
            if r.get(f"{key}_vs_random") is not None:
                dlo, dhi = r[f"{key}_vs_random_ci95"]
                field_vs += (f"  {100 * r[f'{key}_vs_random']:+6.1f} "
                             f"[{100 * dlo:+5.1f}, {100 * dhi:+5.1f}]")
        return (f"{line:<62} | {r['rounds']:>6} {r['executed']:>5} {100 * r['gsr']:6.1f} "
                f"[{100 * glo:4.1f}, {100 * ghi:4.1f}] {100 * r['dr']:6.1f}{field_vs}")


HEADER = (f"{'ranking':<9} {'tries':>5} {'succ%':>6} {'wilson95':<12} {'retry%':>8} "
          f"{'clear%':>6}  vs random (pts, 95 %)")
FIELD_HEADER = (f"{HEADER:<62} | {'rounds':>6} {'exec':>5} {'gsr%':>6} {'wilson95':<12} "
                f"{'dr%':>6}  gsr vs random         dr vs random")
"""The table's header with the field's columns (pile and packed runs)."""


def header(config: EvalConfig) -> str:
    """The human table's header for ``config``'s rows."""
    return FIELD_HEADER if config.field_rule else HEADER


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
            "scene": config.scene,
            "noise": config.noise,
            "depth_scale_sigma": config.depth_scale_sigma if config.noise else 0.0,
            "known_table": config.known_table,
        }
        if config.retries > 0:
            kr = sum(a.success_with_retries for a in attempts)
            row["success_with_retries"] = round(kr / n, 4) if n else 0.0
            row["success_with_retries_ci95"] = [round(v, 4) for v in wilson(kr, n)]
        if config.field_rule:
            row.update(_field_row(scenes, base, config))
        if base is not None:
            row.update(_versus(scenes, base, config, "random"))
        # The learned ranking is also paired against the analytic one it re-ranks.
        analytic = records.get("analytic")
        if ranking == "learned" and analytic is not None:
            row.update(_versus(scenes, analytic, config, "analytic"))
            if config.field_rule:
                row.update(_field_versus(scenes, analytic, config, "analytic"))
        out.append(RankingSummary(row))
    return out


def _versus(scenes: Sequence[SceneRecord], base: Sequence[SceneRecord], config: EvalConfig,
            name: str) -> dict[str, Any]:
    """Success per attempt against ``base`` on the same scenes: ``vs_<name>`` and its interval."""
    if not config.field_rule and config.attempts_per_scene == 1:
        # One attempt per scene: every attempt has its twin; Newcombe's paired interval.
        pairs = [(s.attempts[0].success, b.attempts[0].success)
                 for s, b in zip(scenes, base, strict=True) if s.attempts and b.attempts]
        diff, ci = newcombe_paired([p[0] for p in pairs], [p[1] for p in pairs])
        method = "newcombe paired (per scene-attempt)"
    else:
        diff, ci = paired_bootstrap(
            [s.successes for s in scenes], [len(s.attempts) for s in scenes],
            [b.successes for b in base], [len(b.attempts) for b in base], seed=config.seed)
        method = "bootstrap over paired scenes (4000)"
    return {f"vs_{name}": round(diff, 4), f"vs_{name}_ci95": [round(v, 4) for v in ci],
            f"vs_{name}_method": method}


def _field_versus(scenes: Sequence[SceneRecord], base: Sequence[SceneRecord],
                  config: EvalConfig, name: str) -> dict[str, Any]:
    """GSR and DR against ``base`` over the same rounds (percentile bootstrap over rounds)."""
    gsr, gsr_ci = paired_bootstrap(
        [s.successes for s in scenes], [s.executed for s in scenes],
        [b.successes for b in base], [b.executed for b in base], seed=config.seed)
    dr, dr_ci = paired_bootstrap(
        [s.cleared for s in scenes], [s.objects for s in scenes],
        [b.cleared for b in base], [b.objects for b in base], seed=config.seed)
    return {f"gsr_vs_{name}": round(gsr, 4), f"gsr_vs_{name}_ci95": [round(v, 4) for v in gsr_ci],
            f"dr_vs_{name}": round(dr, 4), f"dr_vs_{name}_ci95": [round(v, 4) for v in dr_ci]}


def _field_row(scenes: Sequence[SceneRecord], base: Sequence[SceneRecord] | None,
               config: EvalConfig) -> dict[str, Any]:
    """The field's keys of a pile or packed row: GSR (Wilson), DR, rounds, and both paired
    against the baseline over the same rounds (percentile bootstrap over rounds)."""
    m = field_measures(scenes)
    stops: dict[str, int] = {}
    for s in scenes:
        if s.stop is not None:
            stops[s.stop] = stops.get(s.stop, 0) + 1
    row: dict[str, Any] = {
        "gsr": round(m.gsr, 4),
        "gsr_ci95": [round(v, 4) for v in m.gsr_ci95],
        "dr": round(m.dr, 4),
        "rounds": m.rounds,
        "executed": m.executed,
        "held": m.held,
        "placed": m.placed,
        "round_stops": dict(sorted(stops.items())),
        "gsr_vs_random": None,
        "gsr_vs_random_ci95": None,
        "dr_vs_random": None,
        "dr_vs_random_ci95": None,
    }
    if base is not None:
        row.update(_field_versus(scenes, base, config, "random"))
    return row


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
            if config.field_rule:
                rates += " gsr " + " ".join(
                    f"{r}={100 * field_measures(records[r]).gsr:.0f}%" for r in rankings)
            progress(f"scene {scene_index}: {rates} ({time.perf_counter() - started:.0f} s)")
    return records


def stderr_progress(message: str) -> None:
    """A progress line on stderr."""
    print(f"[graspd-eval] {message}", file=sys.stderr, flush=True)
