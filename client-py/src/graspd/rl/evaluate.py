"""Evaluation of the grasp-lift policy on seeds 10_000-10_099 (PROTOCOLS §6).

``python -m graspd.rl.evaluate --episodes 100`` runs the TorchScript module
``models/grasp_lift_policy.pt`` locally; ``--server ADDRESS`` takes every action from the
server's ``StepPolicy`` instead (``--rpc stream`` uses one ``StreamPolicy`` session per
episode). It prints a table and then one JSON line::

    {"protocol":"rl","env":"graspd/GraspLift-v0","episodes":100,"success":…,
     "train_steps":…,"train_wall_s":…,"env_steps_per_s":…}

The training figures come from ``--summary`` (the run's ``summary.json``, by default
``models/grasp_lift/summary.json``).

``--env pick`` evaluates a ``graspd/Pick-v0`` policy per object set instead (the same as
``graspd-eval policy``; see :mod:`graspd.rl.pick_eval`)::

    python -m graspd.rl.evaluate --env pick --manifest models/pick_policy.toml \
        --sets 700-999 named --episodes 200 --noise
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from graspd.client import Client
from graspd.rl.env import ACTION_DIM, GraspLiftEnv

__all__ = ["EVAL_SEEDS", "local_policy", "main", "per_episode", "run_episodes", "server_policy"]

EVAL_SEEDS = range(10_000, 10_100)
Policy = Callable[[npt.NDArray[np.float32]], npt.NDArray[np.float32]]


def local_policy(path: Path | str) -> Policy:
    """Actions from the TorchScript module at ``path``."""
    import torch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        module: torch.jit.ScriptModule = torch.jit.load(str(path), map_location="cpu").eval()
    torch.set_num_threads(1)

    def act(obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        with torch.no_grad():
            out: torch.Tensor = module(torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1))
        return np.asarray(out.numpy()[0], dtype=np.float32)

    return act


def server_policy(client: Client, model: str = "grasp_lift") -> Policy:
    """Actions from the server's unary ``StepPolicy``."""

    def act(obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        return client.step_policy(model, obs[None]).reshape(-1)

    return act


def per_episode(
    act: Policy | None, sessions: Callable[[], AbstractContextManager[Policy]] | None
) -> Callable[[], AbstractContextManager[Policy]]:
    """What an evaluation opens for each episode: a new session, or ``act`` itself (exactly one
    of the two must be given)."""
    if sessions is not None:
        if act is not None:
            raise ValueError("give act or sessions, not both")
        return sessions
    if act is None:
        raise ValueError("give act or sessions")
    every = act

    def same() -> AbstractContextManager[Policy]:
        return nullcontext(every)

    return same


def run_episodes(
    act: Policy | None = None,
    seeds: range | list[int] = EVAL_SEEDS,
    *,
    sessions: Callable[[], AbstractContextManager[Policy]] | None = None,
) -> dict[str, Any]:
    """Runs one episode per seed with the actions of ``act``, or of a new session per episode
    (``sessions``, e.g. :meth:`graspd.Client.policy_session` for one StreamPolicy stream each,
    closed when its episode ends)."""
    sessions = per_episode(act, sessions)
    env = GraspLiftEnv()
    wins, lengths, steps = 0, [], 0
    t0 = time.monotonic()
    for s in seeds:
        with sessions() as policy:
            obs, _ = env.reset(seed=s)
            done, n = False, 0
            info: dict[str, Any] = {}
            while not done:
                action = policy(obs)
                if action.shape != (ACTION_DIM,):
                    raise ValueError(
                        f"policy returned shape {action.shape}, expected ({ACTION_DIM},)")
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
                n += 1
        wins += bool(info.get("is_success"))
        lengths.append(n)
        steps += n
    env.close()
    wall = time.monotonic() - t0
    return {
        "episodes": len(seeds),
        "success": wins / len(seeds),
        "mean_len": float(np.mean(lengths)),
        "eval_steps_per_s": steps / wall if wall > 0 else 0.0,
    }


def main(argv: list[str] | None = None) -> None:
    """Command line of the evaluation."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", choices=["grasp_lift", "pick"], default="grasp_lift")
    ap.add_argument("--manifest", type=Path, default=Path("models/pick_policy.toml"),
                    help="--env pick: the policy's manifest")
    ap.add_argument("--sets", nargs="+", default=["700-999", "named"],
                    help="--env pick: held-out object sets")
    ap.add_argument("--noise", action="store_true", help="--env pick: perception/timing noise")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=EVAL_SEEDS.start)
    ap.add_argument("--model", type=Path, default=Path("models/grasp_lift_policy.pt"))
    ap.add_argument("--summary", type=Path, default=Path("models/grasp_lift/summary.json"))
    ap.add_argument("--server", default=None, help="take actions from graspd at this address")
    ap.add_argument("--rpc", choices=["step", "stream"], default="step")
    ap.add_argument("--name", default="grasp_lift", help="the policy's name on the server")
    args = ap.parse_args(argv)
    if args.env == "pick":
        from graspd.eval.cli import main as eval_main

        forwarded = ["policy", "--manifest", str(args.manifest), "--sets", *args.sets,
                     "--episodes", str(args.episodes), "--rpc", args.rpc]
        if args.server is not None:
            forwarded += ["--address", args.server]
        if args.noise:
            forwarded.append("--noise")
        if args.first_seed != EVAL_SEEDS.start:
            forwarded += ["--first-seed", str(args.first_seed)]
        eval_main(forwarded)
        return
    seeds = range(args.first_seed, args.first_seed + args.episodes)

    if args.server is None:
        source = f"local {args.model}"
        result = run_episodes(local_policy(args.model), seeds)
    else:
        source = f"server {args.server} ({args.rpc})"
        with Client(args.server) as client:
            client.wait_until_serving(timeout=30.0)
            if args.rpc == "step":
                result = run_episodes(server_policy(client, args.name), seeds)
            else:
                result = run_episodes(
                    seeds=seeds, sessions=lambda: client.policy_session(args.name))

    summary: dict[str, Any] = {}
    if args.summary.exists():
        summary = json.loads(args.summary.read_text())
    print(f"{'policy':<40} {'episodes':>8} {'success':>8} {'mean len':>9}")
    print(
        f"{source:<40} {result['episodes']:>8} {result['success']:>8.2f} {result['mean_len']:>9.1f}"
    )
    row = {
        "protocol": "rl",
        "env": "graspd/GraspLift-v0",
        "episodes": result["episodes"],
        "success": result["success"],
        "train_steps": summary.get("train_steps"),
        "train_wall_s": summary.get("train_wall_s"),
        "env_steps_per_s": summary.get("env_steps_per_s"),
        "eval_env_steps_per_s": round(result["eval_steps_per_s"], 1),
        "source": "server" if args.server else "local",
        "seeds": f"{seeds.start}-{seeds.stop - 1}",
    }
    print(json.dumps(row, separators=(",", ":")))


if __name__ == "__main__":
    main()
