"""Policy serving end to end: StepPolicy and StreamPolicy against the exported TorchScript
module's own answers, bad observation sizes, unknown models, and a client that goes away
mid-stream. Served from ``target/testdata`` (the smoke module as a policy, made there by
``models/testdata/make_testdata.py``)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import grpc
import numpy as np
import pytest
import torch

from graspd import Client, GraspdError
from graspd.process import REPO_ROOT, ServerProcess
from graspd.v1 import policy_pb2

TESTDATA = REPO_ROOT / "target" / "testdata"


@pytest.fixture(scope="module")
def server() -> Iterator[ServerProcess]:
    with ServerProcess(models_dir=TESTDATA) as process:
        yield process


@pytest.fixture(scope="module")
def client(server: ServerProcess) -> Iterator[Client]:
    with server.client() as c:
        yield c


@pytest.fixture(scope="module")
def module() -> torch.jit.ScriptModule:
    return torch.jit.load(str(Path(TESTDATA) / "affine.pt"))


def _reference(module: torch.jit.ScriptModule, obs: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        out = module(torch.from_numpy(obs.astype(np.float32))).numpy()
    return np.clip(out, [-10.0, -1.0], [10.0, 1.0])


def test_list_models_shows_the_policy(client: Client) -> None:
    [model] = client.list_models()
    assert (model.name, model.kind, model.input_dim, model.output_dim) == ("affine", "policy", 3, 2)
    assert 'kind = "policy"' in model.manifest


def test_step_policy_equals_the_module(client: Client, module: torch.jit.ScriptModule) -> None:
    obs = np.random.default_rng(0).uniform(-2, 2, size=(16, 3)).astype(np.float32)
    actions = client.step_policy("affine", obs)
    np.testing.assert_allclose(actions, _reference(module, obs), atol=1e-6)
    one = client.step_policy("affine", obs[0])
    assert one.shape == (2,)
    np.testing.assert_allclose(one, actions[0], atol=1e-6)


def test_actions_are_clamped_to_the_manifest_bounds(client: Client) -> None:
    action = client.step_policy("affine", [10.0, 10.0, 10.0])
    assert action[0] == pytest.approx(10.0)


def test_stream_policy_answers_in_order(client: Client, module: torch.jit.ScriptModule) -> None:
    obs = np.random.default_rng(1).uniform(-1, 1, size=(50, 3)).astype(np.float32)
    answers = list(client.stream_policy("affine", obs))
    assert [seq for seq, _ in answers] == list(range(50))
    actions = np.array([a for _, a in answers])
    np.testing.assert_allclose(actions, _reference(module, obs), atol=1e-6)


def test_a_client_leaving_mid_stream_does_not_hurt_the_server(client: Client) -> None:
    def endless() -> Iterator[policy_pb2.PolicyStreamRequest]:
        i = 0
        while True:
            yield policy_pb2.PolicyStreamRequest(model="affine", sequence=i, observation=[0, 0, 0])
            i += 1

    call = client.stub.StreamPolicy(endless())
    for n, _ in enumerate(call):
        if n == 20:
            call.cancel()
            break
    # The server goes on serving new streams and unary calls.
    assert len(list(client.stream_policy("affine", np.zeros((5, 3))))) == 5
    assert client.step_policy("affine", [1, 2, 3]).shape == (2,)


def test_a_client_sending_faster_than_it_reads_is_slowed_not_cut_off(
    client: Client,
) -> None:
    """A stream of small observations from a client that stops reading its answers fills the
    flow-control windows; the server then stops reading too (backpressure), and must neither
    end the connection for "too many small frames" nor lose or reorder an answer."""
    sent = 0

    def endless() -> Iterator[policy_pb2.PolicyStreamRequest]:
        nonlocal sent
        while True:
            yield policy_pb2.PolicyStreamRequest(
                model="affine", sequence=sent, observation=[0, 0, 0]
            )
            sent += 1

    call = client.stub.StreamPolicy(endless())
    first = next(call)
    # While nothing is read, the sender runs until flow control stops it.
    time.sleep(2.0)
    flooded = sent
    sequences = [first.sequence] + [next(call).sequence for _ in range(2_000)]
    call.cancel()
    assert sequences == list(range(2_001))
    assert flooded > 5_000, f"only {flooded} observations went out: the windows never filled"
    assert client.step_policy("affine", [1, 2, 3]).shape == (2,)


def test_bad_observation_sizes_name_expected_and_got(client: Client) -> None:
    with pytest.raises(GraspdError) as err:
        client.step_policy("affine", np.zeros((2, 4)))
    assert err.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert "expected 2 × 3 = 6" in err.value.details and "got 8" in err.value.details
    with pytest.raises(GraspdError) as stream_err:
        list(client.stream_policy("affine", [np.zeros(3), np.zeros(2)]))
    assert stream_err.value.code == grpc.StatusCode.INVALID_ARGUMENT
    assert stream_err.value.details.startswith("observation:")


def test_unknown_model_is_not_found(client: Client) -> None:
    with pytest.raises(GraspdError) as err:
        client.step_policy("nope", np.zeros(3))
    assert err.value.code == grpc.StatusCode.NOT_FOUND
    assert "affine" in err.value.details
    with pytest.raises(GraspdError) as stream_err:
        list(client.stream_policy("nope", [np.zeros(3)]))
    assert stream_err.value.code == grpc.StatusCode.NOT_FOUND
