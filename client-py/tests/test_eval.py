"""The evaluation package: interval estimates and a tiny end-to-end grasp evaluation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspd.eval.grasps import RankingSummary, SceneRecord
from graspd.eval.stats import newcombe_paired, paired_bootstrap, wilson


@pytest.mark.parametrize(
    ("k", "n", "expected"),
    [
        (5, 10, (0.2366, 0.7634)),
        (0, 10, (0.0, 0.2775)),
        (1, 10, (0.0179, 0.4042)),
        (10, 10, (0.7225, 1.0)),
        (81, 263, (0.2553, 0.3662)),
        (0, 0, (0.0, 1.0)),
    ],
)
def test_wilson_matches_known_intervals(k: int, n: int, expected: tuple[float, float]) -> None:
    lo, hi = wilson(k, n)
    assert lo == pytest.approx(expected[0], abs=1e-4)
    assert hi == pytest.approx(expected[1], abs=1e-4)


def test_wilson_refuses_impossible_counts() -> None:
    with pytest.raises(ValueError, match="successes"):
        wilson(3, 2)


def _pairs(a: int, b: int, c: int, d: int) -> tuple[list[bool], list[bool]]:
    """Outcomes with a both-succeed, b first-only, c second-only and d both-fail pairs."""
    first = [True] * a + [True] * b + [False] * c + [False] * d
    second = [True] * a + [False] * b + [True] * c + [False] * d
    return first, second


def test_newcombe_paired_difference_and_interval() -> None:
    first, second = _pairs(12, 9, 2, 21)
    diff, (lo, hi) = newcombe_paired(first, second)
    assert diff == pytest.approx(7 / 44)
    assert lo < diff < hi
    assert 0.0 < lo < 0.05 and 0.25 < hi < 0.33
    # Swapping the methods mirrors the interval.
    back, (blo, bhi) = newcombe_paired(second, first)
    assert back == pytest.approx(-diff)
    assert (blo, bhi) == pytest.approx((-hi, -lo))


def test_newcombe_paired_uses_the_pairing() -> None:
    # Same marginals (30/60 against 20/60): concordant pairs narrow the interval.
    correlated = _pairs(20, 10, 0, 30)
    independent = _pairs(10, 20, 10, 20)
    d1, (lo1, hi1) = newcombe_paired(*correlated)
    d2, (lo2, hi2) = newcombe_paired(*independent)
    assert d1 == pytest.approx(d2)
    assert hi1 - lo1 < hi2 - lo2
    assert lo1 > 0.0  # 10 discordant pairs all one way: significant
    # No discordant pairs: no difference (the interval shrinks onto it, as method 10 does).
    d, (lo, hi) = newcombe_paired(*_pairs(5, 0, 0, 5))
    assert d == 0.0 and lo <= 0.0 <= hi
    with pytest.raises(ValueError, match="outcomes"):
        newcombe_paired([True], [True, False])


def test_paired_bootstrap_over_scenes() -> None:
    rng = np.random.default_rng(0)
    scenes = 60
    attempts = rng.integers(3, 9, size=scenes)
    good = rng.binomial(attempts, 0.8)
    bad = rng.binomial(attempts, 0.5)
    diff, (lo, hi) = paired_bootstrap(good, attempts, bad, attempts, seed=1)
    assert diff == pytest.approx(good.sum() / attempts.sum() - bad.sum() / attempts.sum())
    assert 0.0 < lo < diff < hi
    # Deterministic for a seed; a method against itself differs by exactly nothing.
    assert paired_bootstrap(good, attempts, bad, attempts, seed=1) == (diff, (lo, hi))
    assert paired_bootstrap(good, attempts, good, attempts) == (0.0, (0.0, 0.0))


def test_summary_rows_are_well_formed() -> None:
    from graspd.eval.grasps import AttemptRecord, EvalConfig, SceneRecord, summarise

    config = EvalConfig(objects="hard", clutter=5, attempts=4, seed=3, retries=3)

    def scene(index: int, ranking: str, outcomes: list[bool]) -> SceneRecord:
        record = SceneRecord(index, ranking, objects=5, cleared=sum(outcomes))
        record.attempts = [AttemptRecord(index, i, ok, ok, 1, None if ok else "dropped", 10)
                           for i, ok in enumerate(outcomes)]
        return record

    records = {
        "analytic": [scene(0, "analytic", [True, True, False]), scene(1, "analytic", [True])],
        "random": [scene(0, "random", [False, True]), scene(1, "random", [False, False])],
    }
    rows = {r.row["ranking"]: r.row for r in summarise(records, config)}
    a = rows["analytic"]
    assert a["trials"] == 4 and a["success"] == 0.75 and a["cleared"] == 0.3
    assert a["vs_random"] == pytest.approx(0.75 - 0.25)
    assert rows["random"]["vs_random"] == 0.0
    assert a["failures"] == {"dropped": 1}
    assert a["success_with_retries"] == 0.75
    assert "vs_analytic" not in a
    # A learned row is paired against the analytic ranking too, on the same scenes.
    records["learned"] = [scene(0, "learned", [True, True]), scene(1, "learned", [True])]
    rows = {r.row["ranking"]: r.row for r in summarise(records, config)}
    learned = rows["learned"]
    assert learned["vs_random"] == pytest.approx(1.0 - 0.25)
    assert learned["vs_analytic"] == pytest.approx(1.0 - 0.75)
    lo, hi = learned["vs_analytic_ci95"]
    assert lo <= learned["vs_analytic"] <= hi
    assert "vs analytic +25.0" in summarise(records, config)[2].human()


def _play(stream: list[str], objects: int, **rule: int) -> tuple[list[str], str]:
    """Feed outcomes one by one through the field's round rule, as a round would: a held grasp
    removes an object. Returns the outcomes the round used and why it stopped."""
    from graspd.eval.grasps import round_stop

    done: list[str] = []
    left = objects
    for outcome in stream:
        stop = round_stop(done, left, **rule)
        if stop is not None:
            return done, stop
        done.append(outcome)
        left -= outcome == "held"
    stop = round_stop(done, left, **rule)
    assert stop is not None, "the stream ran out before the round stopped"
    return done, stop


def test_the_fields_round_rule() -> None:
    from graspd.eval.grasps import FIELD_FAILURES_IN_A_ROW, Outcome, round_stop

    assert FIELD_FAILURES_IN_A_ROW == 2
    assert round_stop([], 3) is None
    assert round_stop([], 0) == "cleared"
    assert round_stop(["held", "failed"], 2) is None
    assert round_stop(["held", "failed", "failed"], 2) == "failures"
    assert round_stop(["failed", "held", "failed"], 2) is None  # a held grasp resets the count
    assert round_stop([Outcome.NO_GRASP], 3) == "no_grasp"
    assert round_stop(["held", "held"], 0) == "cleared"  # a clear table wins
    # Whole rounds: where does each stop?
    h, f, n = "held", "failed", "no_grasp"
    assert _play([h, h, h], 3) == ([h, h, h], "cleared")
    assert _play([f, h, f, f, h, h], 5) == ([f, h, f, f], "failures")
    assert _play([f, h, f, h, n, h], 5) == ([f, h, f, h, n], "no_grasp")
    assert _play([f, f, f, h], 2, failures_in_a_row=3) == ([f, f, f], "failures")
    assert _play([h, f, h, f, h], 3) == ([h, f, h, f, h], "cleared")
    with pytest.raises(ValueError, match="dropped"):
        round_stop(["dropped"], 2)


def _round(index: int, ranking: str, objects: int, outcomes: list[str]) -> SceneRecord:
    """A scene record from outcomes (held / failed / no_grasp), as run_scene writes them."""
    from graspd.eval.grasps import AttemptRecord, SceneRecord, round_stop

    record = SceneRecord(index, ranking, objects=objects, cleared=outcomes.count("held"))
    for i, outcome in enumerate(outcomes):
        held = outcome == "held"
        failure = None if held else ("no_grasp" if outcome == "no_grasp" else "empty")
        record.attempts.append(AttemptRecord(index, i, held, held, 0 if failure == "no_grasp"
                                             else 1, failure, 0 if failure == "no_grasp" else 5))
    record.stop = round_stop(outcomes, objects - outcomes.count("held"))
    assert record.stop is not None
    return record


def test_gsr_and_dr_pooled_over_rounds() -> None:
    from graspd.eval.grasps import EvalConfig, Outcome, field_measures, summarise

    h, f, n = "held", "failed", "no_grasp"
    analytic = [_round(0, "analytic", 5, [h, f, h, n]), _round(1, "analytic", 4, [f, f]),
                _round(2, "analytic", 3, [h, h, h])]
    random = [_round(0, "random", 5, [f, f]), _round(1, "random", 4, [n]),
              _round(2, "random", 3, [h, f, h, f, f])]
    assert [a.outcome for a in analytic[0].attempts] == [Outcome.HELD, Outcome.FAILED,
                                                         Outcome.HELD, Outcome.NO_GRASP]
    m = field_measures(analytic)
    # GSR: held / executed, the no-grasp answer left out; DR: removed / placed, pooled.
    assert (m.held, m.executed, m.removed, m.placed, m.rounds) == (5, 8, 5, 12, 3)
    assert m.gsr == 5 / 8 and m.dr == 5 / 12
    assert m.gsr_ci95 == wilson(5, 8)
    # Pooled, not the mean of per-round rates (which would be (2/3 + 0 + 1) / 3).
    assert m.gsr != pytest.approx((2 / 3 + 0 + 1) / 3)
    nothing = field_measures([_round(0, "random", 4, [n])])
    assert (nothing.gsr, nothing.gsr_ci95, nothing.dr) == (0.0, (0.0, 1.0), 0.0)

    config = EvalConfig(objects="700-999+hard", clutter=5, attempts=8, seed=3, scene="pile",
                        noise=True)
    rows = {r.row["ranking"]: r.row for r in summarise({"analytic": analytic, "random": random},
                                                       config)}
    a, r = rows["analytic"], rows["random"]
    assert a["scene"] == "pile" and a["noise"] is True and a["depth_scale_sigma"] == 0.03
    assert a["trials"] == 9 and a["success"] == round(5 / 9, 4)  # ours: every attempt counts
    assert a["gsr"] == round(5 / 8, 4) and a["gsr_ci95"] == [round(v, 4) for v in wilson(5, 8)]
    assert a["dr"] == round(5 / 12, 4) == a["cleared"]
    assert a["rounds"] == 3 and a["executed"] == 8 and a["held"] == 5 and a["placed"] == 12
    assert a["round_stops"] == {"cleared": 1, "failures": 1, "no_grasp": 1}
    assert r["round_stops"] == {"failures": 2, "no_grasp": 1}
    assert r["gsr"] == round(2 / 7, 4) and r["dr"] == round(2 / 12, 4)
    # Paired against random over the same rounds (pooled ratios, so the difference is exact).
    assert a["gsr_vs_random"] == pytest.approx(5 / 8 - 2 / 7, abs=1e-4)
    assert a["dr_vs_random"] == pytest.approx(5 / 12 - 2 / 12, abs=1e-4)
    lo, hi = a["dr_vs_random_ci95"]
    assert lo <= a["dr_vs_random"] <= hi
    assert r["gsr_vs_random"] == 0.0 and r["dr_vs_random_ci95"] == [0.0, 0.0]
    line = RankingSummary(a).human()
    assert " 62.5 [30.6, 86.3]   41.7" in line and "| " in line  # gsr, wilson, dr
    # Our headline rows carry no field keys.
    ours = summarise({"analytic": analytic}, EvalConfig(objects="hard", clutter=5, attempts=8))
    assert "gsr" not in ours[0].row and ours[0].row["scene"] == "drop"
    assert ours[0].row["noise"] is False and ours[0].row["depth_scale_sigma"] == 0.0


def test_field_options_are_checked() -> None:
    from graspd.eval.cli import main
    from graspd.eval.grasps import EvalConfig

    with pytest.raises(ValueError, match="retries"):
        EvalConfig(scene="pile", retries=3)
    with pytest.raises(ValueError, match="max_attempts"):
        EvalConfig(scene="packed", max_attempts=8)
    with pytest.raises(ValueError, match="scene"):
        EvalConfig(scene="heap")
    assert EvalConfig().scene == "drop" and EvalConfig().noise is False
    assert EvalConfig(scene="pile").field_rule and not EvalConfig().field_rule
    for argv in (["--scene", "pile", "--retries", "3"], ["--scene", "packed",
                 "--max-attempts", "8"], ["--scene", "heap"], ["--depth-scale-sigma", "-1"]):
        with pytest.raises(SystemExit):
            main(["grasps", *argv, "--address", "127.0.0.1:1", "--quiet"])


class _NoGrasps:
    """A stand-in client that answers every PlanGrasps with no grasp and keeps the frames."""

    def __init__(self) -> None:
        self.frames: list[np.ndarray] = []

    def plan_grasps(self, *, depth: np.ndarray, **_: object) -> object:
        from types import SimpleNamespace

        self.frames.append(depth.copy())
        return SimpleNamespace(grasps=[])


def test_rounds_stop_on_no_grasp_and_noise_scales_depth() -> None:
    pytest.importorskip("pybullet")
    from graspd.eval.grasps import EvalConfig, _seed, run_scene
    from graspd.sim.camera import depth_scale_factor
    from graspd.sim.objects import object_specs

    specs = object_specs("hard", seed=7)
    # The field's rule: a "no grasp" answer ends the round at once; nothing was executed.
    quiet, noisy = _NoGrasps(), _NoGrasps()
    pile = EvalConfig(objects="hard", clutter=3, scene="pile", seed=7)
    record = run_scene(quiet, specs, pile, 0, "analytic")
    assert record.stop == "no_grasp" and len(record.attempts) == 1 and record.executed == 0
    assert record.objects >= 2 and record.cleared == 0
    run_scene(noisy, specs, EvalConfig(objects="hard", clutter=3, scene="pile", seed=7,
                                       noise=True), 0, "analytic")
    # --noise: the same scene and camera, every depth times the frame's factor (± noise, 1 mm).
    clean, scaled = quiet.frames[0].astype(float), noisy.frames[0].astype(float)
    both = (clean > 0) & (scaled > 0)
    factor = depth_scale_factor(_seed(7, 0, 3, 0), 0.03)
    assert np.median(scaled[both] / clean[both]) == pytest.approx(factor, abs=2e-3)
    # Ours: attempts go on to the budget (8 in clutter).
    ours = _NoGrasps()
    drop = run_scene(ours, specs, EvalConfig(objects="hard", clutter=3, seed=7, max_attempts=3),
                     0, "analytic")
    assert drop.stop == "max_attempts" and len(drop.attempts) == 3


ROW_KEYS = {"protocol", "objects", "clutter", "ranking", "trials", "success", "ci95", "retries",
            "cleared", "vs_random", "vs_random_ci95"}
FIELD_KEYS = ROW_KEYS | {"scene", "gsr", "gsr_ci95", "dr", "rounds"}


@pytest.fixture(scope="module")
def server():  # type: ignore[no-untyped-def]
    from graspd.process import ServerProcess, default_binary

    if not default_binary().exists():
        pytest.skip("no graspd binary built")
    with ServerProcess() as process:
        yield process


def test_tiny_end_to_end_evaluation(server, capsys) -> None:  # type: ignore[no-untyped-def]
    """The CI smoke run of the protocol: 10 single-object trials of the hard set in physics,
    analytic against the random baseline on the same scenes, with the protocol's 3 retries."""
    pytest.importorskip("pybullet")
    from graspd.eval.cli import main

    trials = 10
    code = main(["grasps", "--objects", "hard", "--trials", str(trials), "--ranking", "analytic",
                 "--clutter", "1", "--seed", "7", "--retries", "3",
                 "--address", server.address, "--quiet"])
    assert code == 0
    out = capsys.readouterr().out
    rows = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert [r["ranking"] for r in rows] == ["analytic", "random"]
    for row in rows:
        assert row.keys() >= ROW_KEYS
        assert row["protocol"] == "grasp" and row["objects"] == "hard"
        assert row["clutter"] == 1 and row["retries"] == 3 and row["seed"] == 7
        # Single objects: one attempt per scene, so exactly `trials` scenes and attempts.
        assert row["trials"] == trials and row["scenes"] == trials
        successes = round(row["success"] * trials)
        assert row["success"] == successes / trials
        lo, hi = row["ci95"]
        assert 0.0 <= lo <= row["success"] <= hi <= 1.0
        assert (lo, hi) == pytest.approx(wilson(successes, trials), abs=1e-4)
        # The headline is the first attempt; the retries can only add successes.
        assert row["success"] <= row["success_with_retries"] <= 1.0
        rlo, rhi = row["success_with_retries_ci95"]
        assert rlo <= row["success_with_retries"] <= rhi
        # One object per scene: it is cleared exactly when some grasp of the attempt held it.
        assert row["cleared"] == row["success_with_retries"]
        # Every failed first attempt is counted under one reason.
        assert sum(row["failures"].values()) == trials - successes
        assert row["vs_random_method"] == "newcombe paired (per scene-attempt)"
        assert row["vs_random_ci95"][0] <= row["vs_random"] <= row["vs_random_ci95"][1]
    analytic, random = rows
    assert analytic["vs_random"] == pytest.approx(analytic["success"] - random["success"])
    assert random["vs_random"] == 0.0
    # Real physics ran: some grasp lifted and held an object.
    assert analytic["success_with_retries"] > 0.0
    lines = out.splitlines()
    assert lines[0].startswith("grasp success, clutter 1, objects hard, seed 7, retries 3")
    assert "ranking" in lines[1]


def test_tiny_field_evaluation(server, capsys) -> None:  # type: ignore[no-untyped-def]
    """The field's protocol end to end: packed rounds with the depth-scale factor, GSR and DR
    beside our keys, analytic against random on the same rounds."""
    pytest.importorskip("pybullet")
    from graspd.eval.cli import main

    code = main(["grasps", "--scene", "packed", "--noise", "--objects", "hard", "--trials", "3",
                 "--ranking", "analytic", "--clutter", "2", "--seed", "7",
                 "--address", server.address, "--quiet"])
    assert code == 0
    out = capsys.readouterr().out
    rows = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert [r["ranking"] for r in rows] == ["analytic", "random"]
    for row in rows:
        assert row.keys() >= FIELD_KEYS
        assert row["scene"] == "packed" and row["noise"] is True and row["retries"] == 0
        assert row["trials"] >= 3 and row["rounds"] == row["scenes"]
        assert sum(row["round_stops"].values()) == row["rounds"]
        assert set(row["round_stops"]) <= {"cleared", "no_grasp", "failures"}
        executed = row["trials"] - row["failures"].get("no_grasp", 0)
        assert row["executed"] == executed
        assert row["gsr"] == (round(row["held"] / executed, 4) if executed else 0.0)
        assert row["gsr_ci95"] == [round(v, 4) for v in wilson(row["held"], executed)]
        assert row["dr"] == round(row["held"] / row["placed"], 4) == row["cleared"]
        assert row["gsr_vs_random_ci95"][0] <= row["gsr_vs_random"] <= \
            row["gsr_vs_random_ci95"][1]
    assert rows[0]["placed"] == rows[1]["placed"]  # the same rounds for both rankings
    assert "scene packed" in out.splitlines()[0] and "gsr%" in out.splitlines()[1]


def test_planned_hands_clear_the_table_in_physics(server) -> None:  # type: ignore[no-untyped-def]
    """Objects a centimetre or two tall: every hand PlanGrasps returns, placed at its TCP pose
    with the fingers open, keeps off PyBullet's table (the planner's hand model holds for the
    Franka Hand's collision meshes)."""
    import pybullet as p

    from graspd.eval.grasps import WORKSPACE
    from graspd.sim.camera import SimulatedD435, sample_camera_pose
    from graspd.sim.hand import MAX_WIDTH, FrankaHand, world_from_hand_of_tcp
    from graspd.sim.objects import ObjectSet, ObjectSpec, Placement, Primitive, PrimitiveKind
    from graspd.sim.scene import make_scene

    shapes = [Primitive(PrimitiveKind.BOX, (0.06, 0.04, 0.015)),
              Primitive(PrimitiveKind.RING, (0.03, 0.008, 0.0)),
              Primitive(PrimitiveKind.PLATE, (0.07, 0.05, 0.008))]
    checked = 0
    with server.client() as client:
        for seed, shape in enumerate(shapes):
            spec = ObjectSpec(f"low-{shape.kind}", ObjectSet.HARD, primitive=shape,
                              placement=Placement.UPRIGHT)
            with make_scene([spec], seed=seed, count=1) as scene:
                camera = SimulatedD435(scene.client_id)
                k = camera.intrinsics
                world_from_camera = sample_camera_pose(np.random.default_rng(seed))
                frame = camera.capture(world_from_camera, seed=seed)
                plan = client.plan_grasps(depth=frame.depth_mm, intrinsics=(k.fx, k.fy, k.cx, k.cy),
                                          world_from_camera=world_from_camera,
                                          workspace=WORKSPACE, max_grasps=10, seed=seed)
                for grasp in plan.grasps:
                    hand = FrankaHand(scene.client_id, world_from_hand_of_tcp(grasp.tcp_in_world),
                                      width=MAX_WIDTH)
                    p.performCollisionDetection(physicsClientId=scene.client_id)
                    touching = hand.touches(scene.table_id)
                    hand.remove()
                    assert not touching, (shape, grasp.tcp_in_world, grasp.width)
                    checked += 1
    assert checked >= 10, checked
