"""Evaluation of pick policies per object set, paired against open-loop execution of the same
planned grasps.

For each held-out seed, :func:`run_closed_loop` runs one ``graspd/Pick-v0`` episode with the
policy (a local callable, or one StreamPolicy session per episode through the server), and
:func:`run_open_loop` executes the episode's conditioning grasp, on the same scene, with the grasp
protocol's executor (:func:`graspd.sim.trial.run_grasp_trial`: pre-grasp 10 cm back, approach,
close, lift 20 cm, hold; no shake, so both judge "held 10 cm above the table"). The two are
paired per seed: :func:`graspd.eval.stats.newcombe_paired` gives the difference's interval.

Evaluation sets must not share an object with the training split (:func:`check_held_out`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from graspd.eval.stats import newcombe_paired, wilson
from graspd.rl.evaluate import local_policy, per_episode, server_policy
from graspd.rl.pick import (
    ACTION_DIM,
    PickConfig,
    PickEnv,
    Planner,
    episode_seed_of,
    object_set,
    scripted_pick_action,
    setup_episode,
)

__all__ = ["EVAL_SEEDS", "check_held_out", "evaluate_policy", "evaluate_sets", "read_manifest",
           "run_closed_loop", "run_open_loop"]

#: Seeds of the reported evaluation (training uses 1 000 000 and up, validation 60 000 and up).
EVAL_SEEDS = range(20_000, 21_000)
Policy = Callable[[npt.NDArray[np.float32]], Any]


def check_held_out(eval_objects: str, train_objects: str = "train") -> None:
    """Raises ``ValueError`` if the evaluation set shares an object with the training split."""
    train = {s.name for s in object_set(train_objects)}
    shared = sorted(train & {s.name for s in object_set(eval_objects)})
    if shared:
        raise ValueError(f"evaluation objects {eval_objects!r} share {len(shared)} objects with "
                         f"the training split {train_objects!r} (e.g. {shared[0]})")


def run_closed_loop(act: Policy | None, config: PickConfig, planner: Planner,
                    seeds: Sequence[int] | range, *,
                    sessions: Callable[[], AbstractContextManager[Policy]] | None = None,
                    ) -> dict[str, Any]:
    """One episode per seed with the actions of ``act`` (or of a new session per episode)."""
    sessions = per_episode(act, sessions)
    env = PickEnv(config, planner=planner)
    outcomes: list[bool] = []
    lengths: list[int] = []
    targets: list[str] = []
    t0 = time.monotonic()
    try:
        for s in seeds:
            with sessions() as policy:
                obs, info = env.reset(seed=s)
                done, n = False, 0
                while not done:
                    action = np.asarray(policy(obs), dtype=np.float32).reshape(-1)
                    if action.shape != (ACTION_DIM,):
                        raise ValueError(f"policy returned {action.shape}, expected "
                                         f"({ACTION_DIM},)")
                    obs, _, terminated, truncated, info = env.step(action)
                    done = terminated or truncated
                    n += 1
            outcomes.append(bool(info.get("is_success")))
            lengths.append(n)
            targets.append(str(info.get("target", "")))
    finally:
        env.close()
    return _summary(outcomes, time.monotonic() - t0, mean_len=float(np.mean(lengths)),
                    targets=targets)


def run_open_loop(config: PickConfig, planner: Planner, seeds: Sequence[int] | range
                  ) -> dict[str, Any]:
    """The grasp protocol's executor on each seed's scene and conditioning grasp."""
    from graspd.sim.trial import TrialOptions, run_grasp_trial

    specs = object_set(config.objects)
    outcomes: list[bool] = []
    t0 = time.monotonic()
    for s in seeds:
        episode = setup_episode(config, specs, planner, episode_seed_of(s))
        try:
            g = episode.grasp
            result = run_grasp_trial(episode.scene, g.tcp_in_world, g.width,
                                     options=TrialOptions(open_width=g.opening,
                                                          shake_amplitude=0.0))
            outcomes.append(result.success)
        finally:
            episode.scene.close()
    return _summary(outcomes, time.monotonic() - t0)


def _summary(outcomes: list[bool], wall: float, **extra: Any) -> dict[str, Any]:
    wins = sum(outcomes)
    lo, hi = wilson(wins, len(outcomes))
    return {"episodes": len(outcomes), "success": wins / max(len(outcomes), 1),
            "wilson95": [lo, hi], "outcomes": outcomes, "wall_s": round(wall, 1), **extra}


def evaluate_sets(act: Policy | None, config: PickConfig, planner: Planner,
                  sets: Sequence[str], episodes: int, *, open_loop: bool = True,
                  sessions: Callable[[], AbstractContextManager[Policy]] | None = None,
                  first_seed: int = EVAL_SEEDS.start) -> list[dict[str, Any]]:
    """One row per object set: closed-loop success and, with ``open_loop``, the paired
    open-loop success and difference."""
    rows = []
    seeds = range(first_seed, first_seed + episodes)
    for name in sets:
        check_held_out(name)
        cfg = replace(config, objects=name)
        closed = run_closed_loop(act, cfg, planner, seeds, sessions=sessions)
        row: dict[str, Any] = {
            "protocol": "rl", "env": "graspd/Pick-v0", "objects": name,
            "observation": str(cfg.observation), "noise": cfg.noise,
            "distractors": list(cfg.distractors), "episodes": closed["episodes"],
            "seeds": f"{seeds.start}-{seeds.stop - 1}", "success": closed["success"],
            "wilson95": closed["wilson95"], "mean_len": closed["mean_len"],
        }
        if open_loop:
            base = run_open_loop(cfg, planner, seeds)
            diff, (lo, hi) = newcombe_paired(closed["outcomes"], base["outcomes"])
            row.update(open_loop_success=base["success"], open_loop_wilson95=base["wilson95"],
                       vs_open_loop=diff, vs_open_loop_ci95=[lo, hi])
        rows.append(row)
    return rows


def read_manifest(path: Path) -> dict[str, Any]:
    """A pick policy's manifest; checks it is for this environment and version."""
    import tomllib

    from graspd.rl.pick import ENV_ID, ENV_VERSION, obs_dim

    manifest = tomllib.loads(path.read_text())
    if manifest.get("env_id") != ENV_ID:
        raise ValueError(f"{path}: env_id {manifest.get('env_id')!r} is not {ENV_ID!r}")
    if manifest.get("env_version") != ENV_VERSION:
        raise ValueError(f"{path}: env_version {manifest.get('env_version')!r}, this "
                         f"environment is version {ENV_VERSION}")
    variant = manifest.get("observation_variant", "planned")
    if manifest.get("input_dim") != obs_dim(variant):
        raise ValueError(f"{path}: input_dim {manifest.get('input_dim')} is not the "
                         f"{obs_dim(variant)} values of the {variant!r} observation")
    return manifest


def evaluate_policy(*, manifest: Path, sets: Sequence[str], episodes: int, noise: bool,
                    distractors: tuple[int, int] = (0, 0), open_loop: bool = True,
                    rpc: str = "stream", address: str | None = None,
                    binary: Path | None = None, first_seed: int = EVAL_SEEDS.start,
                    ) -> list[dict[str, Any]]:
    """Evaluates the policy of ``manifest`` per object set. With ``rpc`` ``stream`` or
    ``step`` every action comes from the server (started on the manifest's folder unless
    ``address``), which also plans the grasps; ``local`` runs the TorchScript file here;
    ``scripted`` runs :func:`graspd.rl.pick.scripted_pick_action` instead of the policy (the
    baseline its demonstrations come from)."""
    from graspd.client import Client
    from graspd.process import ServerProcess
    from graspd.rl.pick import Observation, ServerPlanner

    info = read_manifest(manifest)
    for held_out in sets:
        check_held_out(held_out)
    config = PickConfig(observation=Observation(info.get("observation_variant", "planned")),
                        noise=noise, distractors=distractors)
    name = str(info["name"])

    def run(client: Any) -> list[dict[str, Any]]:
        planner = ServerPlanner(client)
        if rpc == "scripted":
            return evaluate_sets(scripted_pick_action, config, planner, sets, episodes,
                                 open_loop=open_loop, first_seed=first_seed)
        if rpc == "local":
            act = local_policy(manifest.parent / str(info["file"]))
            return evaluate_sets(act, config, planner, sets, episodes, open_loop=open_loop,
                                 first_seed=first_seed)
        if rpc == "step":
            return evaluate_sets(server_policy(client, name), config, planner, sets, episodes,
                                 open_loop=open_loop, first_seed=first_seed)
        return evaluate_sets(None, config, planner, sets, episodes, open_loop=open_loop,
                             sessions=lambda: client.policy_session(name),
                             first_seed=first_seed)

    if address is not None:
        with Client(address, busy_retries=20) as client:
            client.wait_until_serving(timeout=30.0)
            rows = run(client)
    else:
        with (ServerProcess(binary=binary, models_dir=manifest.parent) as server,
              server.client(busy_retries=20) as client):
            rows = run(client)
    for row in rows:
        row.update(policy=name, rpc=rpc, algo=info.get("algo"),
                   train_steps=info.get("train_steps"), train_wall_s=info.get("train_wall_s"),
                   env_steps_per_s=info.get("env_steps_per_s"))
    return rows
