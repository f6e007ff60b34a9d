"""The evaluation package: interval estimates and a tiny end-to-end grasp evaluation."""

from __future__ import annotations

import json

import numpy as np
import pytest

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


ROW_KEYS = {"protocol", "objects", "clutter", "ranking", "trials", "success", "ci95", "retries",
            "cleared", "vs_random", "vs_random_ci95"}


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
