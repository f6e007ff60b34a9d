"""Training on ``graspd/Pick-v0``: PPO and SAC (Stable-Baselines3) on the same environment and
budget, each with or without demonstrations, and the table that compares them.

``python -m graspd.rl.pick_train --algo ppo --demos 200 --minutes 15`` trains one run;
``python -m graspd.rl.pick_train --compare --minutes 10`` trains the four (PPO and SAC, with and
without demonstrations) one after another on the same budget, evaluates each on the same held-out
seeds and writes ``compare.json`` and a Markdown table (``make rl-compare``).

Demonstrations are episodes of :func:`graspd.rl.pick.scripted_pick_action` with Gaussian action
noise. SAC gets them in its replay buffer (as ``graspd.rl.train`` does for GraspLift); PPO starts
from an actor cloned from them (maximum likelihood of the demonstrated actions under the
policy's Gaussian, a few epochs) and then learns on-policy. The grasp source is the server's
PlanGrasps (``--planner server``, a server is started unless ``--address`` names one) or the
true-geometry oracle (``--planner oracle``, no server). Each run writes ``summary.json`` (env
steps, wall time, env steps/s, validation history), ``logs/progress.csv`` (the learner's
curves) and ``model.zip`` (the best validated).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from graspd.rl.pick import (
    ACTION_DIM,
    Observation,
    OraclePlanner,
    PickConfig,
    PickEnv,
    Planner,
    ServerPlanner,
    scripted_pick_action,
)
from graspd.rl.train import add_transitions, evaluate_policy_success

__all__ = ["ALGOS", "collect_demos", "main", "planner_context", "train"]

ALGOS = ("ppo", "sac")
DEFAULT_RUN = Path("/tmp/graspd-rl/pick")
#: Training-time validation seeds (training objects); the reported evaluation uses
#: :data:`graspd.rl.pick_eval.EVAL_SEEDS` on the held-out objects.
VALIDATION_SEEDS = range(60_000, 60_040)
TRAIN_SEED_BASE = 1_000_000


@contextlib.contextmanager
def planner_context(kind: str, *, address: str | None = None,
                    binary: Path | None = None, models_dir: Path | None = None
                    ) -> Iterator[Planner]:
    """The grasp source of a run: ``oracle``, or ``server`` (a started server unless
    ``address``)."""
    if kind == "oracle":
        yield OraclePlanner()
        return
    if kind != "server":
        raise ValueError(f"planner: expected 'server' or 'oracle', got {kind!r}")
    from graspd.client import Client
    from graspd.process import ServerProcess

    if address is not None:
        with Client(address, busy_retries=20) as client:
            client.wait_until_serving(timeout=30.0)
            yield ServerPlanner(client)
        return
    with (ServerProcess(binary=binary, models_dir=models_dir) as server,
          server.client(busy_retries=20) as client):
        yield ServerPlanner(client)


def collect_demos(config: PickConfig, planner: Planner, episodes: int, *, noise: float,
                  seed: int) -> list[tuple[Any, ...]]:
    """``(obs, next_obs, action, reward, terminated, truncated)`` rows of noisy scripted
    episodes (seeds ``seed`` …)."""
    env = PickEnv(config, planner=planner)
    rng = np.random.default_rng(seed)
    rows: list[tuple[Any, ...]] = []
    try:
        for ep in range(episodes):
            obs, _ = env.reset(seed=seed + ep)
            done = False
            while not done:
                noisy = scripted_pick_action(obs) + rng.normal(0.0, noise, size=ACTION_DIM)
                action = np.clip(noisy, -1.0, 1.0).astype(np.float32)
                nxt, reward, terminated, truncated, _ = env.step(action)
                done = terminated or truncated
                rows.append((obs, nxt, action, reward, terminated, truncated and not terminated))
                obs = nxt
    finally:
        env.close()
    return rows


def _clone(model: Any, rows: list[tuple[Any, ...]], *, updates: int, seed: int) -> float:
    """Behaviour cloning of PPO's Gaussian policy (and its log σ) on demonstrated actions,
    ``updates`` minibatches of 256; returns the final mean negative log-likelihood."""
    policy = model.policy
    obs = torch.as_tensor(np.stack([r[0] for r in rows]), dtype=torch.float32)
    act = torch.as_tensor(np.stack([r[2] for r in rows]), dtype=torch.float32)
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(seed)
    loss_value = float("nan")
    done = 0
    while done < updates:
        order = torch.randperm(len(obs), generator=gen)
        for start in range(0, len(obs), 256):
            idx = order[start : start + 256]
            _, log_prob, _ = policy.evaluate_actions(obs[idx], act[idx])
            loss = -log_prob.mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_value = float(loss.detach())
            done += 1
            if done >= updates:
                break
    return loss_value


def train(*, algo: str, config: PickConfig, planner: Planner, run: Path = DEFAULT_RUN,
          minutes: float = 15.0, max_steps: int = 1_000_000, demos: int = 0,
          demo_noise: float = 0.2, seed: int = 0, n_envs: int = 2,
          eval_every: int = 5_000, validation: range | list[int] = VALIDATION_SEEDS,
          net: tuple[int, ...] = (256, 256), verbose: int = 0) -> dict[str, Any]:
    """Trains one run for at most ``minutes`` of wall time (demonstrations included) or
    ``max_steps`` env steps; keeps the best validated model in ``run/model.zip``."""
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import configure as configure_logger
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    if algo not in ALGOS:
        raise ValueError(f"algo: expected one of {ALGOS}, got {algo!r}")
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    run.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()

    def make(i: int) -> Callable[[], Any]:
        return lambda: Monitor(PickEnv(config, planner=planner), info_keywords=("is_success",))

    venv = DummyVecEnv([make(i) for i in range(n_envs)])
    venv.seed(TRAIN_SEED_BASE + seed * 1000)
    policy_kwargs = {"net_arch": list(net)}
    if algo == "sac":
        model: Any = SAC("MlpPolicy", venv, learning_rate=7e-4, buffer_size=300_000,
                         learning_starts=500, batch_size=256, tau=0.01, gamma=0.97,
                         ent_coef="auto_0.1", policy_kwargs=policy_kwargs, seed=seed,
                         verbose=verbose, device="cpu")
    else:
        model = PPO("MlpPolicy", venv, learning_rate=3e-4, n_steps=1024, batch_size=256,
                    n_epochs=10, gamma=0.97, gae_lambda=0.95, ent_coef=0.0, clip_range=0.2,
                    policy_kwargs={**policy_kwargs, "log_std_init": -1.0}, seed=seed,
                    verbose=verbose, device="cpu")
    # Training curves go to the run (progress.csv), not to a folder of their own in /tmp.
    model.set_logger(configure_logger(str(run / "logs"), ["csv"]))
    demo_steps, clone_nll = 0, None
    if demos > 0:
        rows = collect_demos(config, planner, demos, noise=demo_noise,
                             seed=TRAIN_SEED_BASE + 500_000 + seed * 1000)
        demo_steps = len(rows)
        if algo == "sac":
            add_transitions(model, rows)
        else:
            clone_nll = _clone(model, rows, updates=3000, seed=seed)
    setup_wall = time.monotonic() - t_start
    val_env = PickEnv(config, planner=planner)
    best = {"success": -1.0, "steps": 0}
    history: list[dict[str, float]] = []

    def validate(steps: int) -> float:
        rate = evaluate_policy_success(lambda o: model.predict(o, deterministic=True)[0],
                                       validation, env=val_env)
        history.append({"steps": steps, "success": rate,
                        "minutes": round((time.monotonic() - t_start) / 60, 2)})
        if rate > best["success"]:
            best.update(success=rate, steps=steps)
            model.save(run / "model")
        return rate

    validate(0)
    t_learn = time.monotonic()

    class Budget(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next_eval = eval_every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += eval_every
                validate(self.num_timesteps)
            return (time.monotonic() - t_start) / 60 < minutes

    model.learn(total_timesteps=max_steps, callback=Budget(), progress_bar=False)
    learn_wall = time.monotonic() - t_learn
    validate(int(model.num_timesteps))
    val_env.close()
    venv.close()
    summary = {
        "algo": algo.upper(), "env": "graspd/Pick-v0", "config": config.as_dict(),
        "demo_episodes": demos, "demo_steps": demo_steps, "clone_nll": clone_nll,
        "train_steps": int(model.num_timesteps), "train_wall_s": round(time.monotonic()
                                                                       - t_start, 1),
        "setup_wall_s": round(setup_wall, 1),
        "env_steps_per_s": round(model.num_timesteps / max(learn_wall, 1e-9), 1),
        "n_envs": n_envs, "net": list(net), "seed": seed,
        "best_validation_success": best["success"], "best_steps": best["steps"],
        "validation_seeds": f"{validation[0]}-{validation[-1]}", "history": history,
    }
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _load(algo: str, path: Path) -> Any:
    from stable_baselines3 import PPO, SAC

    return (SAC if algo == "sac" else PPO).load(path, device="cpu")


def compare(*, config: PickConfig, planner: Planner, out: Path, minutes: float, demos: int,
            episodes: int, eval_objects: str, seed: int = 0) -> list[dict[str, Any]]:
    """PPO and SAC, without and with ``demos`` demonstration episodes, ``minutes`` each; each
    evaluated on ``episodes`` held-out seeds of ``eval_objects``."""
    from graspd.rl.pick_eval import EVAL_SEEDS, run_closed_loop

    rows: list[dict[str, Any]] = []
    eval_config = replace(config, objects=eval_objects)
    seeds = range(EVAL_SEEDS.start, EVAL_SEEDS.start + episodes)
    for algo in ALGOS:
        for n_demos in (0, demos):
            name = f"{algo}-demos{n_demos}"
            summary = train(algo=algo, config=config, planner=planner, run=out / name,
                            minutes=minutes, demos=n_demos, seed=seed)
            model = _load(algo, out / name / "model.zip")

            def act(obs: Any, m: Any = model) -> Any:
                return m.predict(obs, deterministic=True)[0]

            result = run_closed_loop(act, eval_config, planner, seeds)
            row = {"run": name, "algo": algo.upper(), "demo_episodes": n_demos,
                   "train_steps": summary["train_steps"],
                   "train_wall_s": summary["train_wall_s"],
                   "env_steps_per_s": summary["env_steps_per_s"],
                   "best_validation_success": summary["best_validation_success"],
                   "eval_objects": eval_objects, "eval_episodes": result["episodes"],
                   "eval_success": result["success"], "eval_wilson95": result["wilson95"]}
            rows.append(row)
            print(json.dumps(row), flush=True)
    (out / "compare.json").write_text(json.dumps(rows, indent=2))
    (out / "compare.md").write_text(table(rows))
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    """The comparison as a Markdown table."""
    lines = ["| run | env steps | wall s | steps/s | validation | held-out success (95 %) |",
             "|---|---:|---:|---:|---:|---|"]
    for r in rows:
        lo, hi = r["eval_wilson95"]
        lines.append(f"| {r['algo']}, {r['demo_episodes']} demo episodes | {r['train_steps']} "
                     f"| {r['train_wall_s']:.0f} | {r['env_steps_per_s']:.0f} | "
                     f"{r['best_validation_success']:.2f} | {r['eval_success']:.2f} "
                     f"[{lo:.2f}, {hi:.2f}] ({r['eval_episodes']} on {r['eval_objects']}) |")
    return "\n".join(lines) + "\n"


def _config(args: argparse.Namespace) -> PickConfig:
    return PickConfig(objects=args.objects, distractors=(args.distractors[0],
                                                         args.distractors[1]),
                      observation=Observation(args.observation), noise=args.noise)


def main(argv: list[str] | None = None) -> None:
    """Command line of the pick trainer."""
    ap = argparse.ArgumentParser(prog="python -m graspd.rl.pick_train",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--algo", choices=ALGOS, default="sac")
    ap.add_argument("--compare", action="store_true",
                    help="train PPO and SAC, without and with demonstrations, and tabulate")
    ap.add_argument("--run", type=Path, default=DEFAULT_RUN, help="run (or comparison) folder")
    ap.add_argument("--minutes", type=float, default=15.0, help="wall-clock budget per run")
    ap.add_argument("--max-steps", type=int, default=1_000_000)
    ap.add_argument("--demos", type=int, default=200, help="demonstration episodes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--objects", default="train", help="training objects (default: train)")
    ap.add_argument("--distractors", type=int, nargs=2, default=[0, 0], metavar=("MIN", "MAX"))
    ap.add_argument("--observation", choices=[str(o) for o in Observation], default="planned")
    ap.add_argument("--noise", action="store_true", help="perception and timing noise")
    ap.add_argument("--planner", choices=["server", "oracle"], default="server")
    ap.add_argument("--address", default=None, help="a running graspd (default: start one)")
    ap.add_argument("--server-binary", type=Path, default=None,
                    help="the graspd binary to start (default: the repository's debug build)")
    ap.add_argument("--eval-objects", default="700-999")
    ap.add_argument("--eval-episodes", type=int, default=100)
    ap.add_argument("--export", type=Path, default=None,
                    help="after training: evaluate on 700-999 and named (--eval-episodes each, "
                         "paired with open loop) and export the policy and its manifest here")
    ap.add_argument("--name", default="pick", help="the exported policy's name")
    args = ap.parse_args(argv)
    config = _config(args)
    with planner_context(args.planner, address=args.address,
                         binary=args.server_binary) as planner:
        if args.compare:
            rows = compare(config=config, planner=planner, out=args.run, minutes=args.minutes,
                           demos=args.demos, episodes=args.eval_episodes,
                           eval_objects=args.eval_objects, seed=args.seed)
            print(table(rows))
        else:
            summary = train(algo=args.algo, config=config, planner=planner, run=args.run,
                            minutes=args.minutes, max_steps=args.max_steps, demos=args.demos,
                            seed=args.seed)
            print(json.dumps({k: v for k, v in summary.items() if k != "history"}))
            if args.export is not None:
                _export(args, config, planner, summary)


def _export(args: argparse.Namespace, config: PickConfig, planner: Planner,
            summary: dict[str, Any]) -> None:
    from graspd.rl.export import export_pick
    from graspd.rl.pick_eval import evaluate_sets

    model = _load(args.algo, args.run / "model.zip")
    rows = evaluate_sets(lambda o: model.predict(o, deterministic=True)[0], config, planner,
                         ["700-999", "named"], args.eval_episodes)
    for row in rows:
        row.pop("outcomes", None)
        print(json.dumps(row))
    pt = export_pick(args.run / "model.zip", args.algo, args.export, name=args.name,
                     config=config.as_dict(), summary=summary, evaluation=rows)
    logs = args.export / args.name
    logs.mkdir(parents=True, exist_ok=True)
    (logs / "summary.json").write_text(json.dumps({**summary, "evaluation": rows}, indent=2))
    print(f"exported {pt}")


if __name__ == "__main__":
    main()
