"""Training of the ``graspd/GraspLift-v0`` policy with Stable-Baselines3 SAC.

``python -m graspd.rl.train`` (or ``graspd-train-policy``) trains on vectorised environments with
a progress bar, TensorBoard logs (``<run>/tb``), checkpoints with the replay buffer
(``<run>/checkpoints``), a periodic evaluation on held-out seeds that keeps the best model
(``<run>/best_model.zip``), and a ``summary.json`` (steps, wall time, env steps/s). ``--resume``
continues from the newest checkpoint of the run directory. ``--export`` writes the TorchScript
policy and its manifest when training ends (see :mod:`graspd.rl.export`).

The replay buffer may be seeded with ``--demo-episodes`` episodes of the noisy hand-written
controller :func:`graspd.rl.env.scripted_action` (off-policy learning from demonstrations); the
learned policy is the SAC actor alone.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from graspd.rl.env import GraspLiftEnv, scripted_action

__all__ = ["add_transitions", "evaluate_policy_success", "fill_demos", "main", "make_vec_env",
           "train"]

DEFAULT_RUN = Path("/tmp/graspd-rl/grasp_lift")
#: Seeds the training-time evaluation uses (the reported evaluation uses 10_000-10_099).
VALIDATION_SEEDS = range(50_000, 50_030)


def make_vec_env(n_envs: int, seed: int, *, subprocess: bool = False) -> Any:
    """``n_envs`` monitored environments, in this process or one process each."""
    from stable_baselines3.common.env_util import make_vec_env as sb3_make
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    cls = SubprocVecEnv if subprocess and n_envs > 1 else DummyVecEnv
    return sb3_make(
        GraspLiftEnv, n_envs=n_envs, seed=seed, vec_env_cls=cls,
        monitor_kwargs={"info_keywords": ("is_success",)},
    )  # fmt: skip


def fill_demos(model: Any, episodes: int, *, noise: float, seed: int) -> int:
    """Adds ``episodes`` noisy scripted episodes to the model's replay buffer; returns steps."""
    env = GraspLiftEnv()
    rng = np.random.default_rng(seed)
    rows: list[tuple[Any, ...]] = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done = False
        while not done:
            action = scripted_action(obs) + rng.normal(0.0, noise, size=5).astype(np.float32)
            action = np.clip(action, -1.0, 1.0)
            nxt, reward, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            rows.append((obs, nxt, action, reward, terminated, truncated and not terminated))
            obs = nxt
    env.close()
    return add_transitions(model, rows)


def add_transitions(model: Any, rows: list[tuple[Any, ...]]) -> int:
    """Adds ``(obs, next_obs, action, reward, terminated, truncated)`` rows to an off-policy
    model's replay buffer; returns how many went in (a multiple of its environments).

    The buffer stores one row per vectorised env; each row keeps its own next observation, so
    transitions from different episodes can share an insertion.
    """
    n = int(model.replay_buffer.n_envs)
    steps = len(rows) - len(rows) % n
    for i in range(0, steps, n):
        chunk = rows[i : i + n]
        model.replay_buffer.add(
            np.stack([r[0] for r in chunk]), np.stack([r[1] for r in chunk]),
            np.stack([r[2] for r in chunk]), np.array([r[3] for r in chunk]),
            np.array([r[4] for r in chunk]), [{"TimeLimit.truncated": r[5]} for r in chunk],
        )  # fmt: skip
    return steps


def evaluate_policy_success(
    act: Any, seeds: range | list[int], *, env: Any | None = None
) -> float:
    """Success rate of ``act(obs) -> action`` over one episode per seed, in ``env`` (any
    environment whose last ``info`` says ``is_success``; a new GraspLift one by default)."""
    own = env is None
    env = env or GraspLiftEnv()
    wins = 0
    for s in seeds:
        obs, _ = env.reset(seed=s)
        done = False
        info: dict[str, Any] = {}
        while not done:
            obs, _, terminated, truncated, info = env.step(act(obs))
            done = terminated or truncated
        wins += bool(info.get("is_success"))
    if own:
        env.close()
    return wins / len(seeds)


def _latest_checkpoint(run: Path) -> tuple[Path, Path | None] | None:
    ckpts = sorted(
        (run / "checkpoints").glob("sac_*_steps.zip"),
        key=lambda p: int(re.findall(r"(\d+)_steps", p.name)[0]),
    )
    if not ckpts:
        return None
    last = ckpts[-1]
    n = re.findall(r"(\d+)_steps", last.name)[0]
    buf = run / "checkpoints" / f"sac_replay_buffer_{n}_steps.pkl"
    return last, (buf if buf.exists() else None)


def train(
    *,
    run: Path = DEFAULT_RUN,
    steps: int = 300_000,
    n_envs: int = 2,
    seed: int = 0,
    net: tuple[int, ...] = (256, 256),
    demo_episodes: int = 300,
    demo_noise: float = 0.3,
    eval_every: int = 10_000,
    max_minutes: float = 50.0,
    target_success: float = 0.97,
    resume: bool = False,
    progress_bar: bool = True,
    subprocess: bool = False,
    verbose: int = 0,
) -> dict[str, Any]:
    """Trains SAC; returns (and writes to ``run/summary.json``) the run's summary."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback

    torch.set_num_threads(1)
    run.mkdir(parents=True, exist_ok=True)
    venv = make_vec_env(n_envs, seed, subprocess=subprocess)
    t_start = time.monotonic()
    prior_wall = 0.0
    demo_steps = 0
    found = _latest_checkpoint(run) if resume else None
    if found is not None:
        model = SAC.load(found[0], env=venv, tensorboard_log=str(run / "tb"))
        if found[1] is not None:
            model.load_replay_buffer(found[1])
        summary_path = run / "summary.json"
        if summary_path.exists():
            prior = json.loads(summary_path.read_text())
            prior_wall = float(prior.get("train_wall_s", 0.0))
            demo_steps = int(prior.get("demo_steps", 0))
    else:
        model = SAC(
            "MlpPolicy", venv, learning_rate=7e-4, buffer_size=300_000, learning_starts=1_000,
            batch_size=256, tau=0.01, gamma=0.95, train_freq=1, gradient_steps=1,
            ent_coef="auto_0.1",
            policy_kwargs={"net_arch": list(net)}, tensorboard_log=str(run / "tb"),
            seed=seed, verbose=verbose, device="cpu",
        )  # fmt: skip
        demo_steps = fill_demos(model, demo_episodes, noise=demo_noise, seed=1_000_000 + seed)

    t0 = time.monotonic()
    demo_wall = t0 - t_start
    best = {"success": -1.0, "steps": 0}
    history: list[dict[str, float]] = []

    class Periodic(BaseCallback):
        def _on_step(self) -> bool:
            minutes = (time.monotonic() - t_start + prior_wall) / 60
            if self.n_calls % max(eval_every // n_envs, 1) == 0:
                rate = evaluate_policy_success(
                    lambda o: self.model.predict(o, deterministic=True)[0], VALIDATION_SEEDS
                )
                self.logger.record("eval/success_rate", rate)
                history.append(
                    {"steps": self.num_timesteps, "success": rate, "minutes": round(minutes, 2)}
                )
                if rate > best["success"]:
                    best.update(success=rate, steps=self.num_timesteps)
                    self.model.save(run / "best_model")
                if rate >= target_success:
                    return False
            return minutes < max_minutes

    callbacks = CallbackList(
        [
            CheckpointCallback(
                save_freq=max(25_000 // n_envs, 1),
                save_path=str(run / "checkpoints"),
                name_prefix="sac",
                save_replay_buffer=True,
            ),
            Periodic(),
        ]
    )
    start_steps = model.num_timesteps
    model.learn(
        total_timesteps=max(steps - start_steps, 1), callback=callbacks,
        progress_bar=progress_bar, reset_num_timesteps=found is None, tb_log_name="sac",
    )  # fmt: skip
    learn_wall = time.monotonic() - t0
    wall = time.monotonic() - t_start + prior_wall
    model.save(run / "final_model")
    # A checkpoint at the end too, so that --resume continues from here.
    n = model.num_timesteps
    model.save(run / "checkpoints" / f"sac_{n}_steps")
    model.save_replay_buffer(run / "checkpoints" / f"sac_replay_buffer_{n}_steps")
    venv.close()
    summary = {
        "algo": "SAC",
        "train_steps": int(model.num_timesteps),
        "demo_steps": demo_steps,
        "train_wall_s": round(wall, 1),
        "setup_wall_s": round(demo_wall, 1),
        "env_steps_per_s": round((model.num_timesteps - start_steps) / learn_wall, 1),
        "n_envs": n_envs,
        "net": list(net),
        "seed": seed,
        "best_validation_success": best["success"],
        "best_steps": best["steps"],
        "history": history,
    }
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def main(argv: list[str] | None = None) -> None:
    """Command line of the trainer."""
    ap = argparse.ArgumentParser(prog="graspd-train-policy", description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, default=DEFAULT_RUN, help="run directory (logs, models)")
    ap.add_argument("--steps", type=int, default=300_000, help="total environment steps")
    ap.add_argument("--envs", type=int, default=2, help="vectorised environments")
    ap.add_argument("--subprocess", action="store_true", help="one process per environment")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--net", type=int, nargs="+", default=[256, 256], help="hidden layer sizes")
    ap.add_argument("--demo-episodes", type=int, default=300, help="scripted episodes in buffer")
    ap.add_argument("--demo-noise", type=float, default=0.3)
    ap.add_argument("--eval-every", type=int, default=10_000, help="steps between validations")
    ap.add_argument("--max-minutes", type=float, default=50.0, help="wall-clock budget")
    ap.add_argument("--target-success", type=float, default=0.97, help="stop once validated")
    ap.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--export", type=Path, default=None, help="models directory to export into")
    ap.add_argument("--export-model", choices=["best", "final"], default="best")
    args = ap.parse_args(argv)
    summary = train(
        run=args.run, steps=args.steps, n_envs=args.envs, seed=args.seed, net=tuple(args.net),
        demo_episodes=args.demo_episodes, demo_noise=args.demo_noise,
        eval_every=args.eval_every, max_minutes=args.max_minutes,
        target_success=args.target_success, resume=args.resume,
        progress_bar=not args.no_progress, subprocess=args.subprocess,
    )  # fmt: skip
    print(json.dumps({k: v for k, v in summary.items() if k != "history"}))
    if args.export is not None:
        from graspd.rl.evaluate import EVAL_SEEDS, local_policy, run_episodes
        from graspd.rl.export import export

        name = "best_model" if args.export_model == "best" else "final_model"
        pt = export(args.run / f"{name}.zip", args.export, summary=summary)
        result = run_episodes(local_policy(pt), EVAL_SEEDS)
        export(args.run / f"{name}.zip", args.export, summary=summary, success=result["success"])
        logs = args.export / "grasp_lift"
        logs.mkdir(parents=True, exist_ok=True)
        (logs / "summary.json").write_text(
            json.dumps({**summary, "eval_success_10000_10099": result["success"]}, indent=2)
        )
        print(f"exported {pt}; success on seeds 10000-10099: {result['success']:.2f}")


if __name__ == "__main__":
    main()
