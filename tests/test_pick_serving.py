"""``graspd/Pick-v0`` against a real server: episodes conditioned on PlanGrasps, a pick policy
served through StreamPolicy, and ``graspd-eval policy`` end to end."""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("stable_baselines3")

from graspd.process import ServerProcess
from graspd.rl.pick import (
    ACTION_DIM,
    Observation,
    PickConfig,
    PickEnv,
    ServerPlanner,
    obs_dim,
    scripted_pick_action,
)


@pytest.fixture(scope="module")
def policy_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An exported (untrained) PPO pick policy and its manifest."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from graspd.rl.export import export_pick
    from graspd.rl.pick import OraclePlanner

    folder = tmp_path_factory.mktemp("pick-models")
    venv = DummyVecEnv([lambda: PickEnv(PickConfig(), planner=OraclePlanner())])
    model = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [32, 32]}, seed=0, device="cpu")
    model.save(folder / "ppo")
    venv.close()
    export_pick(folder / "ppo.zip", "ppo", folder, config=PickConfig().as_dict(),
                summary={"algo": "PPO", "train_steps": 0})
    return folder


@pytest.fixture(scope="module")
def pick_server(policy_dir: Path) -> Iterator[ServerProcess]:
    with ServerProcess(models_dir=policy_dir) as process:
        yield process


@pytest.mark.parametrize("observation", list(Observation))
def test_check_env_with_plans_from_the_server(pick_server, observation):
    from gymnasium.utils.env_checker import check_env

    with pick_server.client(busy_retries=20) as client:
        env = PickEnv(PickConfig(objects="named", observation=observation, noise=True),
                      planner=ServerPlanner(client))
        try:
            check_env(env, skip_render_check=True)
            obs, info = env.reset(seed=20_000)
            assert obs.shape == (obs_dim(observation),)
            assert env.episode is not None
            # The episode is conditioned on one of the server's grasps, perturbed by the noise.
            assert env.episode.planned.width <= 0.08
            assert not np.array_equal(env.episode.grasp.tcp_in_world,
                                      env.episode.planned.tcp_in_world)
            # The truth observation's object is the one the plan grasps, named in the info.
            assert info["target"] in info["objects"]
            done = False
            while not done:
                obs, _, te, tr, info = env.step(scripted_pick_action(obs))
                done = te or tr
            assert isinstance(info["is_success"], bool)
        finally:
            env.close()


def test_the_served_policy_acts_as_its_file(pick_server, policy_dir):
    import torch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        module = torch.jit.load(str(policy_dir / "pick_policy.pt"))
    with pick_server.client() as client:
        listed = {m.name: m for m in client.list_models()}
        assert listed["pick"].input_dim == obs_dim("planned")
        assert 'env_id = "graspd/Pick-v0"' in listed["pick"].manifest
        rng = np.random.default_rng(1)
        rows = rng.uniform(-1, 1, size=(5, obs_dim("planned"))).astype(np.float32)
        with torch.no_grad():
            local = module(torch.from_numpy(rows)).numpy()
        with client.policy_session("pick") as act:
            streamed = np.stack([act(row) for row in rows])
        np.testing.assert_allclose(streamed, local, atol=1e-5)
        assert streamed.shape == (5, ACTION_DIM)


@pytest.mark.parametrize("rpc", ["stream", "scripted"])
def test_graspd_eval_policy_end_to_end(pick_server, policy_dir, capsys, rpc):
    from graspd.eval.cli import main

    address = f"127.0.0.1:{pick_server.port}"
    assert main(["policy", "--manifest", str(policy_dir / "pick_policy.toml"), "--sets", "named",
                 "--episodes", "2", "--noise", "--address", address, "--rpc", rpc]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines() if x.startswith("{")]
    assert len(lines) == 1
    row = lines[0]
    assert row["protocol"] == "rl"
    assert row["env"] == "graspd/Pick-v0"
    assert row["train_steps"] == 0  # the manifest's training figures come along
    assert row["objects"] == "named"
    assert row["episodes"] == 2
    assert row["rpc"] == rpc
    assert 0.0 <= row["success"] <= 1.0
    assert 0.0 <= row["open_loop_success"] <= 1.0
    assert row["vs_open_loop"] == pytest.approx(row["success"] - row["open_loop_success"])


def test_graspd_eval_policy_refuses_training_objects(policy_dir):
    from graspd.eval.cli import main

    with pytest.raises(ValueError, match="share"):
        main(["policy", "--manifest", str(policy_dir / "pick_policy.toml"), "--sets", "0-99",
              "--episodes", "1", "--address", "127.0.0.1:1"])


MODELS = Path(__file__).resolve().parents[1] / "models"


def test_the_shipped_pick_policy_matches_its_manifest():
    import torch

    from graspd.rl.pick_eval import read_manifest

    manifest = read_manifest(MODELS / "pick_policy.toml")
    assert manifest["observation_variant"] == "planned"
    assert manifest["noise"] is True
    assert manifest["train_wall_s"] <= 3600  # the training budget
    evaluated = {row["objects"]: row for row in manifest["evaluation"]}
    assert set(evaluated) == {"700-999", "named"}
    for row in evaluated.values():
        assert row["episodes"] >= 200 and row["noise"] and row["rpc"] == "stream"
        lo, hi = row["wilson95"]
        assert lo <= row["success"] <= hi
        assert row["vs_open_loop"] == pytest.approx(row["success"] - row["open_loop_success"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        module = torch.jit.load(str(MODELS / manifest["file"]))
    with torch.no_grad():
        out = module(torch.zeros(3, manifest["input_dim"])).numpy()
    assert out.shape == (3, ACTION_DIM)
    assert (out >= -1.0).all() and (out <= 1.0).all()


def test_the_shipped_pick_policy_picks_held_out_objects_through_stream_policy(client):
    from graspd.rl.pick_eval import run_closed_loop

    seeds = range(20_000, 20_006)
    result = run_closed_loop(None, PickConfig(objects="700-999", noise=True),
                             ServerPlanner(client), seeds,
                             sessions=lambda: client.policy_session("pick"))
    assert result["episodes"] == 6
    assert result["success"] >= 0.5
