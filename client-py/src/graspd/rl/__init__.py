"""Reinforcement learning: the ``graspd/GraspLift-v0`` environment, training and export.

Importing this package registers ``graspd/GraspLift-v0`` with Gymnasium:

>>> import gymnasium as gym
>>> import graspd.rl
>>> env = gym.make("graspd/GraspLift-v0")
>>> env.observation_space.shape, env.action_space.shape
((20,), (5,))
>>> env.close()

- :mod:`graspd.rl.env` — the environment (PyBullet, headless by default);
- :mod:`graspd.rl.pick` — ``graspd/Pick-v0``: the protocol's objects, conditioned on a planned
  grasp (:mod:`graspd.rl.pick_train` trains PPO and SAC on it, :mod:`graspd.rl.pick_eval`
  evaluates per object set against open-loop execution);
- :mod:`graspd.rl.train` — Stable-Baselines3 SAC training (``python -m graspd.rl.train``);
- :mod:`graspd.rl.export` — the deterministic actor as TorchScript plus its manifest;
- :mod:`graspd.rl.evaluate` — success over seeds 10_000-10_099, locally or through the server.

Needs ``pybullet`` and ``gymnasium``; training needs ``stable-baselines3`` and ``tensorboard``.
"""

from gymnasium.envs.registration import register, registry

from graspd.rl.env import ACTION_DIM, ACTION_SCALE, OBS_DIM, GraspLiftEnv, scripted_action
from graspd.rl.pick import ENV_ID as PICK_ENV_ID

ENV_ID = "graspd/GraspLift-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="graspd.rl.env:GraspLiftEnv", max_episode_steps=None)
if PICK_ENV_ID not in registry:
    register(id=PICK_ENV_ID, entry_point="graspd.rl.pick:PickEnv", max_episode_steps=None)

__all__ = ["ACTION_DIM", "ACTION_SCALE", "ENV_ID", "OBS_DIM", "PICK_ENV_ID", "GraspLiftEnv",
           "scripted_action"]
