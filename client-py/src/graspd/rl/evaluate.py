"""Evaluation of the grasp-lift policy on seeds 10_000-10_099 (PROTOCOLS §6).

``python -m graspd.rl.evaluate --episodes 100`` runs the TorchScript module
``models/grasp_lift_policy.pt`` locally; ``--server ADDRESS`` takes every action from the
server's ``StepPolicy`` instead (``--rpc stream`` uses one ``StreamPolicy`` session per
episode). It prints a table and then one JSON line::

    {"protocol":"rl","env":"graspd/GraspLift-v0","episodes":100,"success":…,
     "train_steps":…,"train_wall_s":…,"env_steps_per_s":…}

The training figures come from ``--summary`` (the run's ``summary.json``, by default
``models/grasp_lift/summary.json``).
"""

from __future__ import annotations

import argparse
import json
import queue
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from graspd.rl.env import ACTION_DIM, GraspLiftEnv

__all__ = ["EVAL_SEEDS", "local_policy", "main", "run_episodes", "server_policy"]

EVAL_SEEDS = range(10_000, 10_100)
Policy = Callable[[npt.NDArray[np.float32]], npt.NDArray[np.float32]]


def local_policy(path: Path | str) -> Policy:
    """Actions from the TorchScript module at ``path``."""
    import torch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        module = torch.jit.load(str(path), map_location="cpu").eval()
    torch.set_num_threads(1)

    def act(obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        with torch.no_grad():
            out = module(torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1))
        return out.numpy()[0]

    return act


def server_policy(client: Any, model: str = "grasp_lift") -> Policy:
    """Actions from the server's unary ``StepPolicy``."""
    from graspd.v1 import policy_pb2

    def act(obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        if hasattr(client, "step_policy"):
            return np.asarray(client.step_policy(model, obs[None]), dtype=np.float32).reshape(-1)
        req = policy_pb2.StepPolicyRequest(
            model=model, observations=[float(x) for x in obs], batch_size=1
        )
        resp = client.stub.StepPolicy(req, timeout=5.0)
        return np.asarray(resp.actions, dtype=np.float32).reshape(-1)

    return act


class _Stream:
    """One ``StreamPolicy`` session: send an observation, read back the matching action."""

    def __init__(self, client: Any, model: str) -> None:
        from graspd.v1 import policy_pb2

        self._pb = policy_pb2
        self._model = model
        self._out: queue.Queue[Any] = queue.Queue()
        self._seq = 0
        self._responses = client.stub.StreamPolicy(self._requests())

    def _requests(self) -> Iterator[Any]:
        while True:
            item = self._out.get()
            if item is None:
                return
            yield item

    def __call__(self, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        self._out.put(
            self._pb.PolicyStreamRequest(
                model=self._model if self._seq == 0 else "",
                sequence=self._seq,
                observation=[float(x) for x in obs],
            )
        )
        resp = next(self._responses)
        if resp.sequence != self._seq:
            raise RuntimeError(f"stream answered tick {resp.sequence}, expected {self._seq}")
        self._seq += 1
        return np.asarray(resp.action, dtype=np.float32)

    def close(self) -> None:
        self._out.put(None)


def run_episodes(
    act: Policy | Callable[[], Policy], seeds: range | list[int], *, per_episode: bool = False
) -> dict[str, Any]:
    """Runs one episode per seed; ``per_episode`` makes ``act()`` a factory called per episode."""
    env = GraspLiftEnv()
    wins, lengths, steps = 0, [], 0
    t0 = time.monotonic()
    for s in seeds:
        policy = act() if per_episode else act  # type: ignore[operator]
        obs, _ = env.reset(seed=s)
        done, info, n = False, {}, 0
        while not done:
            action = policy(obs)
            if action.shape != (ACTION_DIM,):
                raise ValueError(f"policy returned shape {action.shape}, expected ({ACTION_DIM},)")
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            n += 1
        if per_episode and hasattr(policy, "close"):
            policy.close()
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
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=EVAL_SEEDS.start)
    ap.add_argument("--model", type=Path, default=Path("models/grasp_lift_policy.pt"))
    ap.add_argument("--summary", type=Path, default=Path("models/grasp_lift/summary.json"))
    ap.add_argument("--server", default=None, help="take actions from graspd at this address")
    ap.add_argument("--rpc", choices=["step", "stream"], default="step")
    ap.add_argument("--name", default="grasp_lift", help="the policy's name on the server")
    args = ap.parse_args(argv)
    seeds = range(args.first_seed, args.first_seed + args.episodes)

    client = None
    if args.server is None:
        source = f"local {args.model}"
        result = run_episodes(local_policy(args.model), seeds)
    else:
        from graspd import Client

        client = Client(args.server)
        client.wait_until_serving(timeout=30.0)
        source = f"server {args.server} ({args.rpc})"
        if args.rpc == "step":
            result = run_episodes(server_policy(client, args.name), seeds)
        else:
            result = run_episodes(lambda: _Stream(client, args.name), seeds, per_episode=True)
        client.close()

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
