"""Training labels from physics (graspd.train.grasp_data): the training-only rule, shards,
resuming, and a tiny real run against a server."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pybullet")

from graspd.errors import GraspdError
from graspd.sim.objects import Primitive, cups, hard_set, named_set, random_urdfs
from graspd.sim.trial import Failure
from graspd.train.grasp_data import (
    TRAIN_SEED_MIN,
    Candidate,
    GraspDataConfig,
    NotTrainingError,
    SceneShard,
    check_training_spec,
    generate,
    generate_scene,
    load_shard,
    save_shard,
    scene_plan,
    shard_path,
    training_specs,
)

FAILURES = {str(f) for f in Failure}


# -- the training-only rule ---------------------------------------------------------------------


def test_training_pool_is_urdfs_0_699_and_hard_shapes_of_a_training_seed() -> None:
    specs = training_specs(TRAIN_SEED_MIN, hard_count=20)
    names = [s.name for s in specs]
    assert names[0] == "random_urdfs/000" and "random_urdfs/699" in names
    assert not any(n == "random_urdfs/700" for n in names)
    hard = [n for n in names if n.startswith("hard@")]
    assert len(hard) == 20 and hard[0].startswith(f"hard@{TRAIN_SEED_MIN}/000-box")


@pytest.mark.parametrize("index", [700, 850, 999])
def test_rule_refuses_validation_urdfs(index: int) -> None:
    with pytest.raises(NotTrainingError, match="outside the training range"):
        check_training_spec(random_urdfs([index])[0])


def test_rule_refuses_named_meshes_and_the_evaluation_hard_set() -> None:
    for spec in named_set():
        with pytest.raises(NotTrainingError, match="evaluation only"):
            check_training_spec(spec)
    for spec in hard_set(seed=7, count=5):  # the evaluation's hard set
        with pytest.raises(NotTrainingError, match="without a training seed"):
            check_training_spec(spec)
    renamed = dataclasses.replace(hard_set(seed=7, count=1)[0], name="hard@7/000-box")
    with pytest.raises(NotTrainingError, match="below"):
        check_training_spec(renamed)


def test_rule_refuses_a_forged_training_name() -> None:
    real = training_specs(TRAIN_SEED_MIN, hard_count=1)[-1]
    assert real.primitive is not None
    forged = dataclasses.replace(real, primitive=Primitive(real.primitive.kind, (0.05, 0.05, 0.05)))
    with pytest.raises(NotTrainingError, match="not what hard_set"):
        check_training_spec(forged)
    elsewhere = dataclasses.replace(random_urdfs([3])[0], urdf=random_urdfs([803])[0].urdf)
    with pytest.raises(NotTrainingError, match="not the stock"):
        check_training_spec(elsewhere)


def test_cups_join_the_pool_under_the_same_rule() -> None:
    pool = training_specs(TRAIN_SEED_MIN, hard_count=2, cup_count=3)
    assert [s.name for s in pool[-3:]] == [
        f"cups@{TRAIN_SEED_MIN}/" + s.name.removeprefix("cups/")
        for s in cups(seed=TRAIN_SEED_MIN, count=3)]
    assert len(training_specs(TRAIN_SEED_MIN, hard_count=2)) == len(pool) - 3
    for spec in cups(seed=7, count=2):  # not renamed: no training seed
        with pytest.raises(NotTrainingError, match="without a training seed"):
            check_training_spec(spec)
    real = pool[-1]
    assert real.primitive is not None
    other = dataclasses.replace(real.primitive, handle=not real.primitive.handle)
    forged = dataclasses.replace(real, primitive=other)
    with pytest.raises(NotTrainingError, match="not what cups"):
        check_training_spec(forged)
    early = dataclasses.replace(real, name=real.name.replace(str(TRAIN_SEED_MIN), "7"))
    with pytest.raises(NotTrainingError, match="below"):
        check_training_spec(early)
    with pytest.raises(ValueError, match="cup_count"):
        GraspDataConfig(cup_count=-1)


def test_evaluation_seeds_are_refused() -> None:
    with pytest.raises(NotTrainingError):
        GraspDataConfig(seed=7)
    with pytest.raises(NotTrainingError):
        training_specs(TRAIN_SEED_MIN - 1)


def test_scene_plans_cover_styles_and_sizes() -> None:
    config = GraspDataConfig()
    plans = [scene_plan(config, i) for i in range(60)]
    assert {s for s, _, _ in plans} == {"single", "pile", "packed"}
    assert all((n == 1) == (s == "single") and 1 <= n <= 8 for s, n, _ in plans)
    assert plans == [scene_plan(config, i) for i in range(60)]  # deterministic


# -- shards -------------------------------------------------------------------------------------


def _shard(index: int, candidates: int) -> SceneShard:
    rng = np.random.default_rng(index)
    return SceneShard(
        index=index, scene_seed=1234 + index, style="pile",
        object_names=["random_urdfs/001", f"hard@{TRAIN_SEED_MIN}/002-sphere"],
        world_from_objects=np.stack([np.eye(4), np.eye(4)]),
        depth_mm=rng.integers(0, 2000, size=(48, 64)).astype(np.uint16),
        intrinsics=np.array([385.0, 385.0, 320.0, 240.0]), world_from_camera=np.eye(4),
        depth_scale=1.02,
        candidates=[Candidate(ranking=("analytic", "random")[i % 2], rank_index=i,
                              grasp_in_world=np.eye(4) * (i + 1), tcp_in_world=np.eye(4),
                              width=0.01 * i, depth=0.02, analytic=0.5, rank_score=0.25,
                              contacts_in_camera=rng.normal(size=(2, 3)), held=i % 2 == 0,
                              failure="" if i % 2 == 0 else "empty",
                              held_object="random_urdfs/001" if i % 2 == 0 else "",
                              sim_time_s=3.0)
                    for i in range(candidates)],
        timings_s={"build": 0.5})


@pytest.mark.parametrize("candidates", [0, 3])
def test_shard_round_trip(tmp_path: Path, candidates: int) -> None:
    shard = _shard(4, candidates)
    path = shard_path(tmp_path, 4)
    save_shard(path, shard)
    assert path.name == "scene_000004.npz" and list(tmp_path.iterdir()) == [path]
    back = load_shard(path)
    assert back.depth_mm.dtype == np.uint16
    np.testing.assert_array_equal(back.depth_mm, shard.depth_mm)
    for name in ("world_from_objects", "intrinsics", "world_from_camera"):
        np.testing.assert_array_equal(getattr(back, name), getattr(shard, name))
    assert (back.index, back.scene_seed, back.style, back.object_names, back.depth_scale,
            back.timings_s) == (shard.index, shard.scene_seed, shard.style, shard.object_names,
                                shard.depth_scale, shard.timings_s)
    assert len(back.candidates) == candidates
    for a, b in zip(back.candidates, shard.candidates, strict=True):
        for f in dataclasses.fields(Candidate):
            np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name))
        assert isinstance(a.held, bool)


def test_second_run_writes_nothing_and_other_configs_are_refused(tmp_path: Path) -> None:
    config = GraspDataConfig()
    for i in range(3):
        save_shard(shard_path(tmp_path, i), _shard(i, 3))
    before = {p: p.stat().st_mtime_ns for p in tmp_path.glob("scene_*.npz")}
    # Every scene is already there: no server is needed (the address is never dialled).
    stats = generate(config, tmp_path, 3, address="127.0.0.1:1", progress=None)
    assert (stats.written, stats.skipped, stats.labels) == (0, 3, 0)
    assert {p: p.stat().st_mtime_ns for p in tmp_path.glob("scene_*.npz")} == before
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert (manifest["scenes"], manifest["labels"], manifest["positives"]) == (3, 9, 6)
    assert manifest["by_style"]["pile"] == {"scenes": 3, "labels": 9, "positives": 6}
    assert manifest["failures"] == {"empty": 3} and manifest["scene_indices"] == "0-2"
    assert manifest["runs"][-1]["scenes_skipped"] == 3
    with pytest.raises(ValueError, match="another configuration"):
        generate(GraspDataConfig(top_k=3), tmp_path, 3, address="127.0.0.1:1", progress=None)


# -- a tiny real run ----------------------------------------------------------------------------


class _Refusing:
    """A client whose every PlanGrasps fails with ``code``."""

    def __init__(self, code: Any) -> None:
        self.code = code
        self.calls = 0

    def plan_grasps(self, **_: Any) -> Any:
        self.calls += 1
        raise GraspdError("PlanGrasps", self.code, "refused")


def test_a_failed_plan_call_fails_the_scene_unless_the_frame_is_unusable(
        tmp_path: Path) -> None:
    import grpc

    config = GraspDataConfig(styles=("single",), top_k=1, random_k=1)
    unusable = _Refusing(grpc.StatusCode.INVALID_ARGUMENT)
    shard = generate_scene(unusable, config, 0)
    assert unusable.calls == 2 and shard.candidates == []
    for code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.RESOURCE_EXHAUSTED,
                 grpc.StatusCode.DEADLINE_EXCEEDED):
        with pytest.raises(GraspdError, match=code.name):
            generate_scene(_Refusing(code), config, 0)


@pytest.fixture(scope="module")
def server() -> Iterator[Any]:
    from graspd.process import ServerProcess, default_binary

    if not default_binary().exists():
        pytest.skip("no graspd binary built")
    with ServerProcess() as process:
        yield process


def _single_scene_with_grasps(client: Any) -> tuple[GraspDataConfig, int, SceneShard]:
    config = GraspDataConfig(styles=("single",), top_k=1, random_k=1)
    for index in range(5):
        shard = generate_scene(client, config, index, max_candidates=2)
        if shard.candidates:
            return config, index, shard
    pytest.fail("no grasps on 5 single-object training scenes")


def test_real_scene_labels_and_restored_state_agree(server: Any, tmp_path: Path) -> None:
    import pybullet as p

    from graspd.sim.scene import make_scene
    from graspd.sim.trial import run_grasp_trial
    from graspd.train.grasp_data import KEEP_WITHIN

    with server.client(timeout=120.0) as client:
        config, index, shard = _single_scene_with_grasps(client)
        assert 1 <= len(shard.candidates) <= 2 and len(shard.object_names) == 1
        for c in shard.candidates:
            assert isinstance(c.held, bool) and c.ranking in ("analytic", "random")
            assert (c.failure == "") == c.held and (c.held or c.failure in FAILURES)
            assert c.tcp_in_world.shape == (4, 4) and c.width > 0.0
        assert shard.depth_mm.dtype == np.uint16 and shard.depth_mm.shape == (480, 640)

        # Rebuilt from its seed, the scene gives the label the run recorded for its last
        # candidate (which ran after a restore that followed another trial), and two runs of
        # that grasp from one saved state agree.
        _, count, scene_seed = scene_plan(config, index)
        specs = training_specs(config.seed, hard_count=config.hard_count)
        last = shard.candidates[-1]
        with make_scene(specs, seed=scene_seed, count=count, keep_within=KEEP_WITHIN) as scene:
            for body in scene.strays(within=KEEP_WITHIN):
                scene.remove_object(body)
            state = p.saveState(physicsClientId=scene.client_id)
            start = scene.snapshot()
            results = []
            for _ in range(2):
                p.restoreState(stateId=state, physicsClientId=scene.client_id)
                for body, pose_before in start.items():
                    np.testing.assert_allclose(scene.world_from_object(body), pose_before,
                                               atol=1e-12)
                results.append(run_grasp_trial(scene, last.tcp_in_world, last.width))
        a, b = results
        assert (a.success, a.failure, a.object_id) == (b.success, b.failure, b.object_id)
        assert a.sim_time_s == b.sim_time_s
        assert (a.success, str(a.failure or "")) == (last.held, last.failure)
        if np.isfinite(a.object_height):
            assert a.object_height == pytest.approx(b.object_height, abs=1e-4)  # 0.1 mm

        # A one-scene run, then a second run that writes nothing new.
        out = tmp_path / "data"
        first = generate(config, out, index + 1, address=server.address, progress=None)
        assert first.written == index + 1
        second = generate(config, out, index + 1, address=server.address, progress=None)
        assert (second.written, second.skipped) == (0, index + 1)
        manifest = json.loads((out / "manifest.json").read_text())
        assert manifest["scenes"] == index + 1 and manifest["labels"] >= 1
        assert manifest["config"]["seed"] >= TRAIN_SEED_MIN
        assert [r["scenes_written"] for r in manifest["runs"]] == [index + 1, 0]
