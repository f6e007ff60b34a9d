"""The grasp-quality model (graspd.train.grasp_model) and its feature files
(graspd.train.features): the object-disjoint split, learning a known rule from synthetic
features, the TorchScript export and its manifest, refused layouts, matching stored candidates
to the server's grasps; and, apart at the end, a real run against a server."""

from __future__ import annotations

import json
import tomllib
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("pybullet")

import torch

from graspd.train.features import (
    FEATURE_SPEC,
    GRID,
    GRID_SIZE,
    SCALARS,
    D,
    FeatureFile,
    FeatureSpecError,
    extract,
    features_path,
    is_up_to_date,
    load_features,
    save_features,
)
from graspd.train.grasp_data import (
    MANIFEST,
    WORKSPACE,
    Candidate,
    GraspDataConfig,
    SceneShard,
    plan_seed,
    save_shard,
    shard_path,
)
from graspd.train.grasp_model import (
    GraspQualityNet,
    LabelSet,
    TrainConfig,
    Trained,
    auc,
    count_macs,
    export,
    flip_features,
    label_set,
    load_label_set,
    split_by_object,
    top1,
    train,
)

# -- synthetic features -------------------------------------------------------------------------


def _synthetic(scenes: int, per_scene: int = 16, *, seed: int = 0,
               objects: int = 40) -> list[tuple[str, FeatureFile]]:
    """Scenes of random one-hot grids and normal scalars, labelled by a known rule that is
    symmetric under the half turn: held when 1.5·s0 − s4 + 20·(surface fraction of the first
    half along the approach − 1/3) > 0."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(scenes):
        k = per_scene
        channel = rng.integers(0, 3, size=(k, *GRID[1:]))
        grid = np.stack([channel == c for c in range(GRID[0])], axis=1).astype(np.float32)
        scalars = rng.normal(size=(k, len(SCALARS))).astype(np.float32)
        surface = grid[:, 0, : GRID[1] // 2].mean(axis=(1, 2, 3))
        held = 1.5 * scalars[:, 0] - scalars[:, 4] + 20.0 * (surface - 1.0 / 3.0) > 0.0
        names = [f"obj/{n:03d}" for n in rng.choice(objects, size=int(rng.integers(1, 4)),
                                                     replace=False)]
        half = k // 2
        out.append(("synthetic", FeatureFile(
            index=i, style=("single", "pile")[i % 2], object_names=names,
            features=np.concatenate([grid.reshape(k, GRID_SIZE), scalars], axis=1),
            held=held, failure=np.where(held, "", "dropped"),
            ranking=np.array(["analytic"] * half + ["random"] * (k - half)),
            rank_index=np.concatenate([np.arange(half), np.arange(k - half)]),
            analytic=np.zeros(k), source=f"scene_{i:06d}.npz", source_sha256="-")))
    return out


QUICK = TrainConfig(epochs=6, batch_size=128, seed=3, split_seed=1, validation_fraction=0.15)


@pytest.fixture(scope="module")
def trained() -> tuple[LabelSet, Trained]:
    labels = label_set(_synthetic(240))
    return labels, train(labels, QUICK, progress=False)


# -- the split ----------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_split_is_disjoint_in_objects(seed: int) -> None:
    rng = np.random.default_rng(seed)
    scenes = [[f"o{int(n)}" for n in rng.choice(60, size=int(rng.integers(1, 6)), replace=False)]
              for _ in range(200)]
    split = split_by_object(scenes, fraction=0.12, seed=seed)
    held_out = set(split.validation_objects)
    assert split.objects == len({n for s in scenes for n in s})
    assert len(held_out) == round(0.12 * split.objects)
    assert not any(held_out & set(scenes[i]) for i in split.train_scenes)
    assert all(held_out & set(scenes[i]) for i in split.validation_scenes)
    assert sorted([*split.train_scenes, *split.validation_scenes]) == list(range(200))
    again = split_by_object(scenes, fraction=0.12, seed=seed)
    assert again.validation_objects == split.validation_objects
    np.testing.assert_array_equal(again.validation_scenes, split.validation_scenes)
    assert split_by_object(scenes, fraction=0.12, seed=seed + 100).validation_objects != \
        split.validation_objects


# -- metrics and the network --------------------------------------------------------------------


def test_auc_and_top1_on_known_answers() -> None:
    assert auc([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]) == 0.75
    assert auc([0.5, 0.5], [0, 1]) == 0.5 and np.isnan(auc([0.1, 0.2], [1, 1]))
    files = _synthetic(2, per_scene=4)
    for _, f in files:
        f.held = np.array([False, True, False, False])  # analytic first fails, next holds
    labels = label_set(files)
    rows = np.arange(labels.rows)
    scores = np.tile([0.0, 1.0, 0.0, 0.0], 2)
    t = top1(scores, labels, rows)
    assert (t["scenes"], t["learned"], t["analytic"], t["random"], t["oracle"]) == \
        (2, 1.0, 0.0, 0.25, 1.0)
    assert set(t["by_style"]) == {"single", "pile"}


def test_network_size_and_half_turn() -> None:
    model = GraspQualityNet(np.zeros(len(SCALARS)), np.ones(len(SCALARS)))
    assert 300_000 <= count_macs(model) <= 700_000
    x = torch.from_numpy(np.concatenate([f.features for _, f in _synthetic(1)]))
    turned = flip_features(x)
    assert not torch.equal(turned, x) and torch.equal(flip_features(turned), x)
    grid, turned_grid = (v[:, :GRID_SIZE].reshape(-1, *GRID) for v in (x, turned))
    assert torch.equal(turned_grid[:, :, :, 0, 0], grid[:, :, :, -1, -1])  # y and z mirrored
    a, b = GRID_SIZE + SCALARS.index("abs_cos_normal_a_closing"), GRID_SIZE + SCALARS.index(
        "abs_cos_normal_b_closing")
    assert torch.equal(turned[:, [a, b]], x[:, [b, a]])
    rest = [i for i in range(GRID_SIZE, D) if i not in (a, b)]
    assert torch.equal(turned[:, rest], x[:, rest])


# -- training -----------------------------------------------------------------------------------


def test_training_learns_a_known_rule_deterministically(trained: tuple[LabelSet, Trained]) -> None:
    labels, result = trained
    val = result.validation
    assert val["auc"] > 0.9, val
    top = val["top1"]
    assert top["learned"] > top["random"] + 0.2 and top["learned"] > top["analytic"]
    assert result.history[-1]["train_loss"] < result.history[0]["train_loss"]
    held_out = set(result.split.validation_objects)
    assert not any(held_out & set(labels.scenes[i].object_names)
                   for i in result.split.train_scenes)
    # Same seed, same data: the same weights and metrics.
    small = TrainConfig(epochs=2, seed=5, split_seed=1)
    subset = label_set(_synthetic(80))
    a, b = (train(subset, small, progress=False) for _ in range(2))
    assert a.history == b.history
    for (name, p), (_, q) in zip(a.model.state_dict().items(), b.model.state_dict().items(),
                                 strict=True):
        assert torch.equal(p, q), name


# -- export -------------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore:.*torch.jit.load.*:DeprecationWarning")
def test_export_matches_eager_and_writes_the_manifest(trained: tuple[LabelSet, Trained],
                                                      tmp_path: Path) -> None:
    labels, result = trained
    summary = export(result, labels, tmp_path, name="gq_test")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "gq_test.pt", "gq_test.summary.json", "gq_test.toml"]
    module = torch.jit.load(str(tmp_path / "gq_test.pt"))
    x = torch.from_numpy(labels.features[:300])
    with torch.no_grad():
        got, want = module(x), result.model(x)
    assert got.shape == (300, 1) and got.dtype == torch.float32
    assert float((got - want).abs().max()) <= 1e-6
    assert bool(((got >= 0) & (got <= 1)).all())

    manifest = tomllib.loads((tmp_path / "gq_test.toml").read_text())
    assert {k: manifest[k] for k in ("name", "kind", "file", "input_dim", "output_dim",
                                     "feature_spec")} == {
        "name": "gq_test", "kind": "grasp_quality", "file": "gq_test.pt", "input_dim": D,
        "output_dim": 1, "feature_spec": FEATURE_SPEC}
    assert D == 2608 and FEATURE_SPEC == "graspd-grasp-features/1"
    description = manifest["description"]
    assert "\n" not in description and "Split by object" in description
    assert f"AUC {summary['validation']['auc']}" in description

    on_disk = json.loads((tmp_path / "gq_test.summary.json").read_text())
    assert on_disk["export"]["max_abs_diff"] <= 1e-6
    assert on_disk["labels"]["labels"] == labels.rows
    assert set(on_disk["success_by_style_and_ranking"]) == {"single", "pile"}
    assert on_disk["split"]["train"]["scenes"] + on_disk["split"]["validation"]["scenes"] == 240
    assert {"learned", "analytic", "random"} <= set(on_disk["validation"]["top1"])
    assert on_disk["network"]["macs_per_candidate"] == count_macs(result.model)
    assert on_disk["network"]["parameters"] > 0 and on_disk["training"]["epochs"] == 6


# -- feature files ------------------------------------------------------------------------------


def test_feature_files_round_trip_and_other_specs_are_refused(tmp_path: Path) -> None:
    _, ff = _synthetic(1, per_scene=5)[0]
    path = features_path(tmp_path, 0)
    save_features(path, ff)
    back = load_features(path)
    np.testing.assert_array_equal(back.features, ff.features)
    assert back.features.dtype == np.float32 and back.feature_spec == FEATURE_SPEC
    assert (back.object_names, back.style, list(back.ranking)) == (
        ff.object_names, ff.style, list(ff.ranking))
    assert is_up_to_date(path, "-") and not is_up_to_date(path, "another shard")

    ff.feature_spec = "graspd-grasp-features/2"
    save_features(path, ff)
    with pytest.raises(FeatureSpecError, match="graspd-grasp-features/2"):
        load_features(path)
    with pytest.raises(FeatureSpecError):
        load_label_set([tmp_path])
    assert not is_up_to_date(path, "-")  # so a run rewrites it


# -- matching stored candidates to the server's grasps ------------------------------------------


CONFIG = GraspDataConfig(top_k=3, random_k=2, styles=("pile",), num_samples=500)


def _shard(index: int) -> SceneShard:
    rng = np.random.default_rng(index)
    cands = []
    for ranking, k in (("analytic", 3), ("random", 2)):
        for i in range(k):
            pose = np.eye(4)
            pose[:3, 3] = rng.normal(size=3) * 0.1
            cands.append(Candidate(
                ranking=ranking, rank_index=i, grasp_in_world=pose, tcp_in_world=np.eye(4),
                width=0.03, depth=0.01, analytic=0.5, rank_score=0.5,
                contacts_in_camera=np.zeros((2, 3)), held=bool(i % 2), failure="" if i % 2
                else "dropped", held_object="", sim_time_s=3.0))
    return SceneShard(
        index=index, scene_seed=index, style="pile",
        object_names=["random_urdfs/001", f"random_urdfs/{index + 10:03d}"],
        world_from_objects=np.stack([np.eye(4)] * 2),
        depth_mm=rng.integers(300, 900, size=(24, 32)).astype(np.uint16),
        intrinsics=np.array([30.0, 30.0, 16.0, 12.0]), world_from_camera=np.eye(4),
        depth_scale=1.0, candidates=cands)


class FakeServer:
    """Answers a shard's calls as the planner did, with features; ``moved`` candidates come
    back elsewhere and ``lost`` ones not at all."""

    def __init__(self, shards: list[SceneShard], *, spec: str = FEATURE_SPEC,
                 moved: frozenset[tuple[int, str, int]] = frozenset(),
                 lost: frozenset[tuple[int, str, int]] = frozenset()) -> None:
        self.by_seed = {plan_seed(CONFIG, s.index): s for s in shards}
        self.spec, self.moved, self.lost = spec, moved, lost
        self.calls: list[dict[str, Any]] = []

    def plan_grasps(self, **kw: Any) -> SimpleNamespace:
        self.calls.append(kw)
        shard = self.by_seed[kw["seed"]]
        grasps = []
        for c in shard.candidates:
            key = (shard.index, c.ranking, c.rank_index)
            if c.ranking != kw["ranking"] or key in self.lost:
                continue
            pose = c.grasp_in_world.copy()
            if key in self.moved:
                pose[0, 3] += 1e-3
            features = np.full(D, shard.index + c.rank_index / 10, dtype=np.float32)
            grasps.append(SimpleNamespace(pose_in_world=pose, features=features))
        return SimpleNamespace(grasps=grasps, feature_spec=self.spec)


def _folder(tmp_path: Path, scenes: int) -> list[SceneShard]:
    shards = [_shard(i) for i in range(scenes)]
    for s in shards:
        save_shard(shard_path(tmp_path, s.index), s)
    (tmp_path / MANIFEST).write_text(json.dumps({"config": CONFIG.to_json()}))
    return shards


def test_extract_matches_by_rank_counts_mismatches_and_resumes(tmp_path: Path) -> None:
    shards = _folder(tmp_path, 3)
    server = FakeServer(shards, moved=frozenset({(1, "analytic", 2)}),
                        lost=frozenset({(2, "random", 1)}))
    stats = extract(tmp_path, client=server, progress=None)
    assert (stats.written, stats.matched, stats.mismatched) == (3, 13, 2)
    assert stats.mismatch_reasons == {"missing": 1, "pose": 1}
    call = server.calls[0]
    assert (call["max_grasps"], call["num_samples"], call["return_features"],
            call["workspace"]) == (3, 500, True, WORKSPACE)
    assert call["seed"] == plan_seed(CONFIG, 0) and call["depth"].dtype == np.uint16
    assert len(server.calls) == 6
    one = load_features(features_path(tmp_path, 1))
    assert one.rows == 4 and one.dropped == {"pose": 1}
    assert [(str(r), int(i)) for r, i in zip(one.ranking, one.rank_index, strict=True)] == [
        ("analytic", 0), ("analytic", 1), ("random", 0), ("random", 1)]
    np.testing.assert_allclose(one.features[:, 0], [1.0, 1.1, 1.0, 1.1], rtol=1e-6)
    np.testing.assert_array_equal(one.held, [c.held for c in shards[1].candidates
                                             if (c.ranking, c.rank_index) != ("analytic", 2)])

    # A second run calls nothing; a changed shard is the only one redone.
    stats = extract(tmp_path, client=SimpleNamespace(), progress=None)
    assert (stats.written, stats.up_to_date) == (0, 3)
    changed = _shard(0)
    changed.candidates = changed.candidates[:2]
    save_shard(shard_path(tmp_path, 0), changed)
    stats = extract(tmp_path, client=FakeServer([changed]), progress=None)
    assert (stats.written, stats.up_to_date, stats.matched) == (1, 2, 2)


def test_extract_refuses_a_server_of_another_layout(tmp_path: Path) -> None:
    shards = _folder(tmp_path, 2)
    with pytest.raises(FeatureSpecError, match="graspd-grasp-features/9"):
        extract(tmp_path, client=FakeServer(shards, spec="graspd-grasp-features/9"),
                progress=None, workers=2)
    with pytest.raises(FeatureSpecError, match="no features"):
        extract(tmp_path, client=FakeServer(shards, spec=""), progress=None)
    assert not list(tmp_path.glob("features_*.npz"))


# -- end to end, against a real server ----------------------------------------------------------
#
# Needs a graspd binary whose PlanGrasps answers `return_features` (skipped without a binary).


@pytest.fixture(scope="module")
def server() -> Iterator[Any]:
    from graspd.process import ServerProcess, default_binary

    if not default_binary().exists():
        pytest.skip("no graspd binary built")
    with ServerProcess() as process:
        yield process


@pytest.mark.slow
def test_end_to_end_features_of_real_scenes(server: Any, tmp_path: Path) -> None:
    from graspd.train.cli import main
    from graspd.train.grasp_data import generate

    out = tmp_path / "data"
    config = GraspDataConfig(styles=("single",), top_k=2, random_k=1)
    generate(config, out, 3, address=server.address, progress=None)
    labels = json.loads((out / MANIFEST).read_text())["labels"]
    assert labels >= 1, "no candidates on 3 single-object training scenes"

    stats = extract(out, address=server.address, progress=None)
    assert (stats.written, stats.failed) == (3, 0)
    assert (stats.matched, stats.mismatched) == (labels, 0), stats.mismatch_reasons
    for path in sorted(out.glob("features_*.npz")):
        ff = load_features(path)
        assert ff.feature_spec == FEATURE_SPEC and ff.features.shape == (ff.rows, D)
        assert ff.features.dtype == np.float32 and np.isfinite(ff.features).all()
        grid = ff.features[:, :GRID_SIZE].reshape(ff.rows, GRID[0], -1)
        np.testing.assert_array_equal(grid.sum(axis=1), 1.0)  # one channel a cell
    before = {p: p.stat().st_mtime_ns for p in out.glob("features_*.npz")}
    assert main(["features", "--data", str(out), "--address", server.address]) == 0
    assert {p: p.stat().st_mtime_ns for p in out.glob("features_*.npz")} == before
