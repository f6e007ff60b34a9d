"""Tests of graspd.rl: the GraspLift environment, SAC training, TorchScript export, evaluation."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("pybullet")

import pybullet as pb  # noqa: E402

from graspd.rl import ACTION_DIM, ENV_ID, OBS_DIM, GraspLiftEnv, scripted_action  # noqa: E402

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.fixture
def env():
    e = GraspLiftEnv()
    yield e
    e.close()


def _rollout(env: GraspLiftEnv, seed: int, n: int = 25) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    out = [obs]
    for _ in range(n):
        a = np.clip(scripted_action(obs) + rng.normal(0, 0.3, ACTION_DIM), -1, 1)
        obs, *_ = env.step(a.astype(np.float32))
        out.append(obs)
    return np.stack(out)


def test_registered_and_check_env():
    from gymnasium.utils.env_checker import check_env

    e = gym.make(ENV_ID)
    try:
        assert e.observation_space.shape == (OBS_DIM,)
        assert e.action_space.shape == (ACTION_DIM,)
        assert e.unwrapped.render_mode is None  # headless by default
        check_env(e.unwrapped, skip_render_check=True)
    finally:
        e.close()


def test_seeded_reset_and_rollout_are_deterministic(env):
    a = _rollout(env, seed=7)
    _rollout(env, seed=8)  # a different history in between
    b = _rollout(env, seed=7)
    np.testing.assert_array_equal(a, b)
    other = GraspLiftEnv()
    try:
        np.testing.assert_array_equal(a, _rollout(other, seed=7))
    finally:
        other.close()
    assert not np.array_equal(env.reset(seed=1)[0], env.reset(seed=2)[0])


def test_domain_randomisation_varies_the_box(env):
    sizes = {tuple(np.round(env.reset(seed=s)[1]["box_size"], 4)) for s in range(5)}
    assert len(sizes) == 5


def test_box_is_not_attached_open_fingers_leave_it_on_the_table(env):
    env.reset(seed=3)
    # Descend onto the box with the fingers open, then lift: nothing should come with the hand.
    obs = None
    for _ in range(6):
        obs, *_ = env.step(np.array([0, 0, -1, 0, 1], dtype=np.float32))
    for _ in range(12):
        obs, _, terminated, _, info = env.step(np.array([0, 0, 1, 0, 1], dtype=np.float32))
        assert not terminated
    assert info["lift"] < 0.005
    assert obs[14] * 0.1 < 0.005
    assert pb.getNumConstraints(physicsClientId=env._cid) == 0


def test_friction_grasp_lifts_and_succeeds(env):
    wins = 0
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(scripted_action(obs))
            assert pb.getNumConstraints(physicsClientId=env._cid) == 0
            done = terminated or truncated
        wins += info["is_success"]
    assert wins == 3


def test_opening_the_fingers_drops_a_lifted_box(env):
    obs, _ = env.reset(seed=4)
    for _ in range(40):
        obs, _, terminated, _, info = env.step(scripted_action(obs))
        if info["lift"] > 0.05:
            break
    assert info["lift"] > 0.05
    dropped = False
    for _ in range(20):
        obs, reward, terminated, _, info = env.step(np.array([0, 0, 0, 0, 1], dtype=np.float32))
        if terminated:
            dropped = info["dropped"]
            break
    assert dropped
    assert reward < -4


def _load(path: Path):
    import warnings

    import torch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return torch.jit.load(str(path))


def _untrained_sac(tmp_path: Path):
    sb3 = pytest.importorskip("stable_baselines3")
    model = sb3.SAC("MlpPolicy", GraspLiftEnv(), policy_kwargs={"net_arch": [32, 32]}, seed=0)
    path = tmp_path / "sac.zip"
    model.save(path)
    return model, path


def test_export_parity_and_manifest(tmp_path):
    import torch

    from graspd.rl.export import export

    model, path = _untrained_sac(tmp_path)
    pt = export(path, tmp_path / "models", summary={"train_steps": 0}, success=0.0)
    module = _load(pt)
    obs = np.random.default_rng(0).uniform(-2, 2, size=(64, OBS_DIM)).astype(np.float32)
    got = module(torch.from_numpy(obs)).detach().numpy()
    want, _ = model.predict(obs, deterministic=True)
    assert got.shape == (64, ACTION_DIM)
    np.testing.assert_allclose(got, want, atol=1e-5)
    manifest = tomllib.loads((tmp_path / "models" / "grasp_lift_policy.toml").read_text())
    assert manifest["name"] == "grasp_lift"
    assert manifest["kind"] == "policy"
    assert manifest["file"] == "grasp_lift_policy.pt"
    assert (manifest["input_dim"], manifest["output_dim"]) == (OBS_DIM, ACTION_DIM)
    assert manifest["action_low"] == [-1.0] * ACTION_DIM
    assert manifest["action_high"] == [1.0] * ACTION_DIM
    assert "obs[0:3]" in manifest["description"]


def test_evaluate_runs_a_torchscript_policy(tmp_path):
    from graspd.rl.evaluate import local_policy, run_episodes
    from graspd.rl.export import export

    _, path = _untrained_sac(tmp_path)
    pt = export(path, tmp_path)
    result = run_episodes(local_policy(pt), range(10_000, 10_002))
    assert result["episodes"] == 2
    assert 0.0 <= result["success"] <= 1.0


@pytest.mark.skipif(not (MODELS / "grasp_lift_policy.pt").exists(), reason="no trained policy")
def test_shipped_policy_matches_its_manifest():
    import torch

    manifest = tomllib.loads((MODELS / "grasp_lift_policy.toml").read_text())
    module = _load(MODELS / manifest["file"])
    out = module(torch.zeros(3, manifest["input_dim"]))
    assert out.shape == (3, manifest["output_dim"])
    low, high = np.array(manifest["action_low"]), np.array(manifest["action_high"])
    assert np.all(out.detach().numpy() >= low - 1e-6)
    assert np.all(out.detach().numpy() <= high + 1e-6)


@pytest.mark.slow
def test_shipped_policy_lifts_on_unseen_seeds():
    from graspd.rl.evaluate import local_policy, run_episodes

    if not (MODELS / "grasp_lift_policy.pt").exists():
        pytest.skip("no trained policy")
    result = run_episodes(local_policy(MODELS / "grasp_lift_policy.pt"), range(10_000, 10_020))
    assert result["success"] >= 0.8


@pytest.mark.slow
def test_short_training_improves_over_random(tmp_path):
    pytest.importorskip("stable_baselines3")
    from graspd.rl.train import train

    seeds = range(60_000, 60_005)

    def returns(act) -> float:
        e = GraspLiftEnv()
        total = 0.0
        for s in seeds:
            obs, _ = e.reset(seed=s)
            done = False
            while not done:
                obs, r, te, tr, _ = e.step(act(obs))
                total += r
                done = te or tr
        e.close()
        return total / len(seeds)

    rng = np.random.default_rng(0)
    random_return = returns(lambda _o: rng.uniform(-1, 1, ACTION_DIM).astype(np.float32))
    train(
        run=tmp_path, steps=3_000, n_envs=1, net=(64, 64), demo_episodes=40,
        eval_every=10**9, max_minutes=5, progress_bar=False,
    )  # fmt: skip
    from stable_baselines3 import SAC

    model = SAC.load(tmp_path / "final_model.zip", device="cpu")
    trained_return = returns(lambda o: model.predict(o, deterministic=True)[0])
    assert trained_return > random_return + 1.0


def test_evaluate_through_a_policy_server(tmp_path, capsys):
    """``evaluate --server`` over StepPolicy and StreamPolicy, against an in-process server."""
    import json
    from concurrent import futures

    import grpc
    import torch
    from grpc_health.v1 import health, health_pb2, health_pb2_grpc

    from graspd.rl import evaluate
    from graspd.rl.export import export
    from graspd.v1 import policy_pb2, service_pb2_grpc

    _, path = _untrained_sac(tmp_path)
    module = _load(export(path, tmp_path))

    def forward(rows: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return module(torch.from_numpy(rows)).numpy()

    class Servicer(service_pb2_grpc.GraspPlannerServicer):
        def StepPolicy(self, request, context):  # noqa: N802
            n = request.batch_size or 1
            rows = np.asarray(request.observations, dtype=np.float32).reshape(n, -1)
            out = forward(rows)
            return policy_pb2.StepPolicyResponse(
                actions=out.ravel(), batch_size=n, action_dim=out.shape[1]
            )

        def StreamPolicy(self, request_iterator, context):  # noqa: N802
            for req in request_iterator:
                out = forward(np.asarray(req.observation, dtype=np.float32)[None])
                yield policy_pb2.PolicyStreamResponse(sequence=req.sequence, action=out[0])

    server = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
    service_pb2_grpc.add_GraspPlannerServicer_to_server(Servicer(), server)
    health_servicer = health.HealthServicer()
    health_servicer.set("", health_pb2.HealthCheckResponse.SERVING)
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    try:
        local = evaluate.run_episodes(evaluate.local_policy(tmp_path / "grasp_lift_policy.pt"),
                                      range(10_000, 10_002))  # fmt: skip
        for rpc in ("step", "stream"):
            evaluate.main(
                ["--episodes", "2", "--server", f"127.0.0.1:{port}", "--rpc", rpc,
                 "--model", str(tmp_path / "grasp_lift_policy.pt"),
                 "--summary", str(tmp_path / "none.json")]
            )  # fmt: skip
            row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
            assert row["protocol"] == "rl"
            assert row["env"] == "graspd/GraspLift-v0"
            assert row["episodes"] == 2
            assert row["source"] == "server"
            assert row["success"] == local["success"]
    finally:
        server.stop(None)


def test_rgb_array_render():
    e = GraspLiftEnv(render_mode="rgb_array")
    try:
        e.reset(seed=0)
        frame = e.render()
        assert frame.shape == (240, 320, 3)
        assert frame.dtype == np.uint8
    finally:
        e.close()
