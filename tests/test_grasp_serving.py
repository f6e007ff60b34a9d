"""Learned grasp ranking end to end: a server with a grasp-quality model ranks PlanGrasps by it,
its scores are the TorchScript module's own answers on the features the server returns (one
feature path; model parity Python ↔ tch), the model is picked by name, and broken models are
refused at load with a named reason while the server serves the rest. Served from
``target/testdata/grasp_models`` (made by ``models/testdata/make_testdata.py``)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import grpc
import numpy as np
import pytest
import torch

from graspd import Client, GraspdError
from graspd.process import REPO_ROOT, ServerProcess
from graspd.sim.camera import DepthFrame
from graspd.sim.frames import simulate_frame
from graspd.v1 import policy_pb2

MODELS = REPO_ROOT / "target" / "testdata" / "grasp_models"
SPEC = "graspd-grasp-features/1"
FEATURE_LEN = 2608
WORKSPACE = [[-0.25, -0.25, -0.02], [0.25, 0.25, 0.3]]


@pytest.fixture(scope="module")
def client() -> Iterator[Client]:
    with ServerProcess(models_dir=MODELS) as process, process.client(timeout=60) as c:
        yield c


@pytest.fixture(scope="module")
def frame() -> DepthFrame:
    return simulate_frame(seed=11, objects="700-999", clutter=4, rgb=False)


def _kwargs(frame: DepthFrame) -> dict[str, Any]:
    return {**frame.plan_input(), "workspace": WORKSPACE, "max_grasps": 20, "seed": 5}


def test_list_models_shows_the_grasp_model_and_what_was_refused(client: Client) -> None:
    models = {m.name: m for m in client.list_models()}
    assert set(models) == {"width_logistic"}
    m = models["width_logistic"]
    assert (m.kind, m.input_dim, m.output_dim, m.feature_spec, m.is_default) == (
        "grasp_quality", FEATURE_LEN, 1, SPEC, True)
    response = client.stub.ListModels(policy_pb2.ListModelsRequest())
    refused = {Path(r.path).name: r.reason for r in response.refused}
    assert set(refused) == {"nan.toml", "throws.toml", "corrupt.toml", "missing.toml",
                            "old_spec.toml"}
    assert "non-finite" in refused["nan.toml"]
    assert "always fails" in refused["throws.toml"]
    assert "corrupt.pt" in refused["corrupt.toml"]
    assert "missing.pt" in refused["missing.toml"]
    assert "graspd-grasp-features/0" in refused["old_spec.toml"]


def test_learned_scores_are_the_modules_answers_on_the_returned_features(
        client: Client, frame: DepthFrame) -> None:
    result = client.plan_grasps(**_kwargs(frame), ranking="auto", return_features=True)
    assert result.ranking == "LEARNED"
    assert result.grasp_model == "width_logistic"
    assert result.feature_spec == SPEC
    assert len(result.grasps) >= 3
    features = np.stack([g.features for g in result.grasps if g.features is not None])
    assert features.shape == (len(result.grasps), FEATURE_LEN)
    module = torch.jit.load(str(MODELS / "width_logistic.pt"))
    with torch.no_grad():
        expected = module(torch.from_numpy(features)).numpy()[:, 0]
    learned = np.array([g.learned for g in result.grasps])
    np.testing.assert_allclose(learned, expected, atol=1e-5)
    # The learned ranking orders by the model's probability times the analytic score.
    rank = np.array([g.rank for g in result.grasps])
    np.testing.assert_allclose(rank, learned * np.array([g.analytic for g in result.grasps]),
                               atol=1e-6)
    assert list(rank) == sorted(rank, reverse=True)
    # Feature 2592 is width / largest opening; the gripper reports the opening.
    assert result.gripper is not None
    np.testing.assert_allclose(features[:, 2592],
                               [g.width / result.gripper.max_width for g in result.grasps],
                               atol=1e-6)
    # Each crop cell is in exactly one of the three channels.
    grid = features[:, :2592].reshape(-1, 3, 864)
    np.testing.assert_array_equal(grid.sum(axis=1), 1.0)


def test_learned_ranking_is_deterministic_and_named(client: Client, frame: DepthFrame) -> None:
    a = client.plan_grasps(**_kwargs(frame), ranking="learned", grasp_model="width_logistic")
    b = client.plan_grasps(**_kwargs(frame), ranking="learned")
    assert [g.tcp_in_world.tobytes() for g in a.grasps] == \
        [g.tcp_in_world.tobytes() for g in b.grasps]
    assert [g.learned for g in a.grasps] == [g.learned for g in b.grasps]
    analytic = client.plan_grasps(**_kwargs(frame), ranking="analytic")
    assert analytic.grasp_model == "" and all(np.isnan(g.learned) for g in analytic.grasps)
    assert all(g.features is None for g in analytic.grasps)
    with pytest.raises(GraspdError) as unknown:
        client.plan_grasps(**_kwargs(frame), ranking="learned", grasp_model="nan")
    assert unknown.value.code == grpc.StatusCode.NOT_FOUND
    assert unknown.value.details.startswith("grasp_model:")
    assert "width_logistic" in unknown.value.details


def test_a_server_without_grasp_models_refuses_learned_ranking(tmp_path: Path,
                                                               frame: DepthFrame) -> None:
    with ServerProcess(models_dir=tmp_path) as process, process.client(timeout=60) as c:
        with pytest.raises(GraspdError) as refused:
            c.plan_grasps(**_kwargs(frame), ranking="learned")
        assert refused.value.code == grpc.StatusCode.FAILED_PRECONDITION
        assert c.plan_grasps(**_kwargs(frame), ranking="auto").ranking == "ANALYTIC"


def _wait_for(predicate: Any, timeout: float = 20.0) -> None:
    import time

    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)


def test_sighup_reloads_models_and_keeps_each_one_whose_new_file_is_refused(
        tmp_path: Path, frame: DepthFrame) -> None:
    import shutil

    for file in ["width_logistic.pt", "width_logistic.toml"]:
        shutil.copy(MODELS / file, tmp_path / file)
    with ServerProcess(models_dir=tmp_path) as process, process.client(timeout=60) as c:
        def learned() -> list[float]:
            return [g.learned for g in c.plan_grasps(**_kwargs(frame), ranking="learned").grasps]

        before = learned()
        # The file is corrupted and a model that answers NaN is added: after SIGHUP the old
        # model still ranks, and ListModels says what was refused.
        (tmp_path / "width_logistic.pt").write_bytes(b"not a model")
        for file in ["nan.pt", "nan.toml"]:
            shutil.copy(MODELS / file, tmp_path / file)
        process.hangup()

        def refused() -> set[str]:
            response = c.stub.ListModels(policy_pb2.ListModelsRequest())
            return {Path(r.path).name for r in response.refused}

        _wait_for(lambda: refused() == {"width_logistic.toml", "nan.toml"})
        assert [m.name for m in c.list_models()] == ["width_logistic"]
        assert learned() == before
        # A good file again, under a new name: served after the next SIGHUP.
        shutil.copy(MODELS / "width_logistic.pt", tmp_path / "width_logistic.pt")
        (tmp_path / "nan.toml").unlink()
        process.hangup()
        _wait_for(lambda: refused() == set())
        assert learned() == before
