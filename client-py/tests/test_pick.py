"""Tests of ``graspd/Pick-v0`` with the oracle grasp source (no server): variants, determinism,
held-out splits, demonstrations, a short training run, export and its manifest."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("pybullet")

from graspd.rl import PICK_ENV_ID  # noqa: E402
from graspd.rl.pick import (  # noqa: E402
    ACTION_DIM,
    OBSERVATION_LAYOUTS,
    Observation,
    OraclePlanner,
    PickConfig,
    PickEnv,
    episode_seed_of,
    object_set,
    obs_dim,
    scripted_pick_action,
    setup_episode,
)


def _rollout(env: PickEnv, seed: int, n: int = 20) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(5)
    out = [obs]
    for _ in range(n):
        a = np.clip(scripted_pick_action(obs) + rng.normal(0, 0.2, ACTION_DIM), -1, 1)
        obs, _, terminated, truncated, _ = env.step(a.astype(np.float32))
        out.append(obs)
        if terminated or truncated:
            break
    return np.stack(out)


@pytest.mark.parametrize("observation", list(Observation))
@pytest.mark.parametrize("noise", [False, True])
def test_check_env_for_every_variant(observation, noise):
    from gymnasium.utils.env_checker import check_env

    env = PickEnv(PickConfig(observation=observation, noise=noise, distractors=(0, 2)))
    try:
        assert env.observation_space.shape == (obs_dim(observation),)
        check_env(env, skip_render_check=True)
    finally:
        env.close()


def test_registered_with_gymnasium():
    env = gym.make(PICK_ENV_ID, observation="truth", distractors=(1, 1))
    try:
        obs, info = env.reset(seed=3)
        assert obs.shape == (obs_dim("truth"),)
        assert len(info["objects"]) == 2  # the target and one distractor
    finally:
        env.close()


def test_layouts_name_every_value():
    assert obs_dim("planned") == 25
    assert obs_dim("truth") == 32
    for layout in OBSERVATION_LAYOUTS.values():
        names = [name for name, _, _ in layout]
        assert len(names) == len(set(names))


@pytest.mark.parametrize("noise", [False, True])
def test_seeded_episodes_are_deterministic(noise):
    env = PickEnv(PickConfig(noise=noise, distractors=(0, 3)))
    other = PickEnv(PickConfig(noise=noise, distractors=(0, 3)))
    try:
        a = _rollout(env, seed=11)
        _rollout(env, seed=12)  # another episode in between
        np.testing.assert_array_equal(a, _rollout(env, seed=11))
        np.testing.assert_array_equal(a, _rollout(other, seed=11))
        assert not np.array_equal(a[0], _rollout(env, seed=13)[0])
    finally:
        env.close()
        other.close()


def test_the_open_loop_baseline_sees_the_episodes_scene_and_plan():
    config = PickConfig(noise=True)
    env = PickEnv(config)
    try:
        env.reset(seed=21)
        assert env.episode is not None
        mine = env.episode.grasp.tcp_in_world
        twin = setup_episode(config, object_set("train"), OraclePlanner(), episode_seed_of(21))
        try:
            np.testing.assert_array_equal(twin.grasp.tcp_in_world, mine)
            assert sorted(twin.names.values()) == sorted(env.episode.names.values())
            # The noise moved the plan away from what the planner said.
            assert not np.array_equal(twin.grasp.tcp_in_world, twin.planned.tcp_in_world)
        finally:
            twin.scene.close()
    finally:
        env.close()


def test_evaluation_sets_never_overlap_training():
    from graspd.rl.pick_eval import check_held_out

    train = {s.name for s in object_set("train")}
    assert len(train) > 700  # random_urdfs 000-699 and the training seed's shapes
    assert not train & {s.name for s in object_set("700-999")}
    assert not train & {s.name for s in object_set("named")}
    assert not train & {s.name for s in object_set("eval-shapes")}
    for held_out in ("700-999", "named", "eval-shapes"):
        check_held_out(held_out)
    with pytest.raises(ValueError, match="share"):
        check_held_out("690-710")


def test_scripted_execution_of_the_plan_succeeds_and_an_idle_policy_does_not():
    env = PickEnv(PickConfig())
    try:
        wins = idle = 0
        for seed in range(8):
            obs, _ = env.reset(seed=seed)
            done, info = False, {}
            while not done:
                obs, _, te, tr, info = env.step(scripted_pick_action(obs))
                done = te or tr
            wins += info["is_success"]
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                obs, _, te, tr, info = env.step(np.zeros(ACTION_DIM, dtype=np.float32))
                done = te or tr
            idle += info["is_success"]
        assert wins >= 6
        assert idle == 0
    finally:
        env.close()


def test_bad_configs_and_actions_are_refused():
    with pytest.raises(ValueError, match="distractors"):
        PickConfig(distractors=(0, 4))
    with pytest.raises(ValueError, match="max_steps"):
        PickConfig(max_steps=0)
    env = PickEnv(PickConfig())
    try:
        with pytest.raises(RuntimeError, match="reset"):
            env.step(np.zeros(ACTION_DIM, dtype=np.float32))
        env.reset(seed=0)
        with pytest.raises(ValueError, match="action"):
            env.step(np.zeros(3, dtype=np.float32))
    finally:
        env.close()


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_short_training_runs_and_exports(tmp_path, algo):
    """PPO cloned from 30 demonstrations beats a random policy on unseen seeds; SAC's short run
    (demonstrations in its replay buffer) trains, keeps its best model and exports it."""
    pytest.importorskip("stable_baselines3")
    import torch

    from graspd.rl.export import export_pick
    from graspd.rl.pick_eval import read_manifest, run_closed_loop
    from graspd.rl.pick_train import _load, train

    config = PickConfig()
    seeds = range(60_100, 60_110)
    summary = train(algo=algo, config=config, planner=OraclePlanner(), run=tmp_path,
                    minutes=3.0, max_steps=300, demos=30, n_envs=1, net=(64, 64),
                    eval_every=10**9, validation=range(60_200, 60_202))
    assert summary["demo_steps"] > 0
    assert summary["train_steps"] >= 300
    assert summary["history"][0]["steps"] == 0
    model = _load(algo, tmp_path / "model.zip")
    if algo == "ppo":
        rng = np.random.default_rng(0)
        random = run_closed_loop(lambda _o: rng.uniform(-1, 1, ACTION_DIM), config,
                                 OraclePlanner(), seeds)
        trained = run_closed_loop(lambda o: model.predict(o, deterministic=True)[0], config,
                                  OraclePlanner(), seeds)
        assert random["success"] == 0.0
        assert trained["success"] >= 0.2

    pt = export_pick(tmp_path / "model.zip", algo, tmp_path / "models", config=config.as_dict(),
                     summary=summary)
    manifest = read_manifest(pt.with_suffix(".toml"))
    assert manifest["env_id"] == PICK_ENV_ID
    assert manifest["input_dim"] == 25
    assert manifest["env_version"] == 0
    fields = manifest["observation"]
    assert sum(f["width"] for f in fields) == 25
    assert [f["offset"] for f in fields][:3] == [0, 3, 9]
    module = torch.jit.load(str(pt))
    env = PickEnv(config)
    try:
        obs, _ = env.reset(seed=60_300)
        with torch.no_grad():
            ours = module(torch.as_tensor(obs)[None]).numpy()[0]
        np.testing.assert_allclose(ours, model.predict(obs, deterministic=True)[0], atol=1e-5)
    finally:
        env.close()
    text = tomllib.loads(Path(pt.with_suffix(".toml")).read_text())
    assert text["kind"] == "policy"
