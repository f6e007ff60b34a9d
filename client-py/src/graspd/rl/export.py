"""Export of a trained SAC actor as a TorchScript policy plus the manifest the server reads.

The exported module is the actor's deterministic forward, ``tanh(μ(obs))`` mapped linearly onto
``[action_low, action_high]`` (here the environment's ``[-1, 1]``; the physical scaling of each
action is :data:`graspd.rl.env.ACTION_SCALE`, written in the manifest). It takes a float32
tensor ``(batch, input_dim)`` and returns ``(batch, output_dim)``. Observations are used as the
environment emits them (already scaled to about unit range), so there is no normaliser to fold.

``python -m graspd.rl.export RUN/best_model.zip --out models`` writes
``models/grasp_lift_policy.pt`` and ``models/grasp_lift_policy.toml``.
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from graspd.rl.env import ACTION_DIM, ACTION_SCALE, CONTROL_HZ, OBS_DIM, PHYSICS_HZ

if TYPE_CHECKING:
    from stable_baselines3.sac.policies import Actor

__all__ = ["DeterministicActor", "GaussianMean", "export", "export_pick", "manifest_text",
           "pick_manifest_text"]

NAME = "grasp_lift"
FILE = "grasp_lift_policy.pt"

OBS_LAYOUT = (
    "obs[0:3] hand (grasp frame) position - (0.55, 0, table) / 0.2 m; obs[3:5] sin, cos hand "
    "yaw; obs[5] finger opening / 0.08 m; obs[6:9] hand velocity / 0.5 m/s; obs[9:12] box "
    "centre - hand (world axes) / 0.1 m; obs[12:14] sin 4θ, cos 4θ of box yaw relative to "
    "hand; obs[14] box lift above table / 0.1 m; obs[15:18] box velocity / 0.5 m/s; "
    "obs[18:20] left, right finger touches box (0/1)."
)


class DeterministicActor(nn.Module):
    """``obs -> low + (tanh(μ(obs)) + 1) / 2 · (high - low)`` of an SB3 SAC actor."""

    low: torch.Tensor
    high: torch.Tensor

    def __init__(self, actor: Actor, low: np.ndarray, high: np.ndarray) -> None:
        super().__init__()
        self.latent_pi = actor.latent_pi
        self.mu = actor.mu
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        squashed = torch.tanh(self.mu(self.latent_pi(obs.float())))
        return self.low + (squashed + 1.0) * 0.5 * (self.high - self.low)


class GaussianMean(nn.Module):
    """``obs -> clip(μ(obs), low, high)`` of an SB3 PPO policy (what ``predict`` returns with
    ``deterministic=True``)."""

    low: torch.Tensor
    high: torch.Tensor

    def __init__(self, policy: Any, low: np.ndarray, high: np.ndarray) -> None:
        super().__init__()
        self.policy_net = policy.mlp_extractor.policy_net
        self.action_net = policy.action_net
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        mean = self.action_net(self.policy_net(obs.float()))
        return torch.maximum(torch.minimum(mean, self.high), self.low)


def manifest_text(
    *, low: list[float], high: list[float], summary: dict[str, Any] | None, success: float | None
) -> str:
    """The ``grasp_lift_policy.toml`` text."""
    s = summary or {}
    run = (
        f"Training: {s.get('algo', 'SAC')} (Stable-Baselines3), {s.get('train_steps', '?')} env "
        f"steps on {s.get('n_envs', '?')} environments (+{s.get('demo_steps', 0)} scripted "
        f"demonstration steps in the replay buffer), {s.get('train_wall_s', '?')} s wall on 2 CPU "
        f"cores (of which {s.get('setup_wall_s', 0)} s collecting demonstrations), "
        f"{s.get('env_steps_per_s', '?')} env steps/s while learning; actor MLP "
        f"{s.get('net', '?')}."
    )
    ev = (
        f"Evaluation: deterministic policy, 100 episodes, seeds 10000-10099: success {success:.2f}."
        if success is not None
        else "Evaluation: not run."
    )
    scale = ", ".join(f"{v:g}" for v in ACTION_SCALE)
    desc = (
        f"Environment graspd/GraspLift-v0 (PyBullet Panda, {PHYSICS_HZ} Hz physics, "
        f"{CONTROL_HZ} Hz control). {OBS_LAYOUT} Actions in [-1, 1]: dx, dy, dz "
        f"(x {ACTION_SCALE[0]:g} m per step), dyaw (x {ACTION_SCALE[3]:g} rad per step), "
        f"gripper (-1 closed ... +1 open "
        f"{ACTION_SCALE[4]:g} m); physical scale per action [{scale}]. {run} {ev}"
    )

    def fmt(xs: list[float]) -> str:
        return "[" + ", ".join(f"{x:.1f}" for x in xs) + "]"

    return (
        f'name = "{NAME}"\n'
        'kind = "policy"\n'
        f'file = "{FILE}"\n'
        f"input_dim = {OBS_DIM}\n"
        f"output_dim = {ACTION_DIM}\n"
        f"action_low = {fmt(low)}\n"
        f"action_high = {fmt(high)}\n"
        f'description = """{desc}"""\n'
    )


def export(
    model_path: Path | str,
    out_dir: Path | str,
    *,
    summary: dict[str, Any] | None = None,
    success: float | None = None,
) -> Path:
    """Traces the deterministic actor of ``model_path`` into ``out_dir``; returns the .pt path."""
    from stable_baselines3 import SAC

    model = SAC.load(model_path, device="cpu")
    if not isinstance(model.action_space, spaces.Box):
        raise ValueError(f"{model_path}: expected a Box action space, got {model.action_space}")
    low = model.action_space.low.astype(np.float32)
    high = model.action_space.high.astype(np.float32)
    module = DeterministicActor(model.policy.actor, low, high).eval()
    example = torch.zeros(1, OBS_DIM)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pt = out / FILE
    # The server loads TorchScript (libtorch through tch); torch 2.13 flags jit as deprecated.
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)
        traced = torch.jit.trace(module, example)
        traced.save(str(pt))
    (out / "grasp_lift_policy.toml").write_text(
        manifest_text(low=low.tolist(), high=high.tolist(), summary=summary, success=success)
    )
    return pt


def pick_manifest_text(*, name: str, file: str, config: dict[str, Any], low: list[float],
                       high: list[float], summary: dict[str, Any] | None,
                       evaluation: list[dict[str, Any]] | None) -> str:
    """The manifest of a ``graspd/Pick-v0`` policy: env id and version, the environment
    variant, the observation layout (one table per field), training and evaluation."""
    from graspd.rl.pick import ENV_ID, ENV_VERSION, OBSERVATION_LAYOUTS, Observation

    variant = Observation(config["observation"])
    layout = OBSERVATION_LAYOUTS[variant]
    s = summary or {}
    desc = (f"{s.get('algo', '?')} (Stable-Baselines3) on {ENV_ID} v{ENV_VERSION}, "
            f"{s.get('train_steps', '?')} env steps in {s.get('train_wall_s', '?')} s wall on "
            f"{s.get('n_envs', '?')} environments ({s.get('demo_episodes', 0)} demonstration "
            f"episodes), {s.get('env_steps_per_s', '?')} env steps/s; validation success "
            f"{s.get('best_validation_success', '?')} (the exported model is the best "
            f"validated, after {s.get('best_steps', '?')} env steps). Actions in [-1, 1]: dx, "
            "dy, dz of the "
            "hand target in the hand frame (x 0.01 m), rotation about the approach (x 0.1 rad), "
            "gripper (below 0 closes with the grip force, g >= 0 opens to g x 0.08 m).")
    for row in evaluation or []:
        desc += (f" Evaluation on {row['objects']}: {row['success']:.3f} over "
                 f"{row['episodes']} episodes (seeds {row['seeds']})")
        if "open_loop_success" in row:
            desc += f", open loop on the same plans {row['open_loop_success']:.3f}"
        desc += "."

    def fmt(xs: list[float]) -> str:
        return "[" + ", ".join(f"{x:.1f}" for x in xs) + "]"

    lines = [
        f'name = "{name}"', 'kind = "policy"', f'file = "{file}"',
        f"input_dim = {sum(w for _, w, _ in layout)}", "output_dim = 5",
        f"action_low = {fmt(low)}", f"action_high = {fmt(high)}",
        f'env_id = "{ENV_ID}"', f"env_version = {ENV_VERSION}",
        f'observation_variant = "{variant}"',
        f"noise = {str(bool(config.get('noise'))).lower()}",
        f'train_objects = "{config.get("objects", "train")}"',
        f'algo = "{s.get("algo", "?")}"', f"train_steps = {int(s.get('train_steps', 0))}",
        f"train_wall_s = {float(s.get('train_wall_s', 0.0))}",
        f"env_steps_per_s = {float(s.get('env_steps_per_s', 0.0))}",
        f"model_steps = {int(s.get('best_steps', s.get('train_steps', 0)))}",
        f'description = """{desc}"""', "",
    ]
    offset = 0
    for field, width, unit in layout:
        lines += ["[[observation]]", f'field = "{field}"', f"offset = {offset}",
                  f"width = {width}", f'unit = "{unit}"', ""]
        offset += width
    for row in evaluation or []:
        lines += ["[[evaluation]]", f'objects = "{row["objects"]}"',
                  f"episodes = {int(row['episodes'])}", f'seeds = "{row["seeds"]}"',
                  f"noise = {str(bool(row.get('noise'))).lower()}",
                  f'rpc = "{row.get("rpc", "local")}"', f"success = {float(row['success'])}",
                  f"wilson95 = [{row['wilson95'][0]}, {row['wilson95'][1]}]"]
        if "open_loop_success" in row:
            lo, hi = row["vs_open_loop_ci95"]
            lines += [f"open_loop_success = {float(row['open_loop_success'])}",
                      f"vs_open_loop = {float(row['vs_open_loop'])}",
                      f"vs_open_loop_ci95 = [{lo}, {hi}]"]
        lines.append("")
    return "\n".join(lines)


def export_pick(model_path: Path | str, algo: str, out_dir: Path | str, *, name: str = "pick",
                config: dict[str, Any], summary: dict[str, Any] | None = None,
                evaluation: list[dict[str, Any]] | None = None) -> Path:
    """Traces a pick policy (SAC actor or PPO mean) into ``out_dir/NAME_policy.pt`` with its
    manifest ``NAME_policy.toml``; returns the .pt path."""
    from stable_baselines3 import PPO, SAC

    from graspd.rl.pick import obs_dim

    model: Any = (SAC if algo.lower() == "sac" else PPO).load(model_path, device="cpu")
    if not isinstance(model.action_space, spaces.Box):
        raise ValueError(f"{model_path}: expected a Box action space, got {model.action_space}")
    low = model.action_space.low.astype(np.float32)
    high = model.action_space.high.astype(np.float32)
    module: nn.Module
    if algo.lower() == "sac":
        module = DeterministicActor(model.policy.actor, low, high).eval()
    else:
        module = GaussianMean(model.policy, low, high).eval()
    n = obs_dim(config["observation"])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pt = out / f"{name}_policy.pt"
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.jit.trace(module, torch.zeros(1, n)).save(str(pt))
    (out / f"{name}_policy.toml").write_text(pick_manifest_text(
        name=name, file=pt.name, config=config, low=low.tolist(), high=high.tolist(),
        summary=summary, evaluation=evaluation))
    return pt


def main(argv: list[str] | None = None) -> None:
    """Command line: export a saved SAC model (GraspLift), or with ``--pick ALGO`` a
    ``graspd/Pick-v0`` policy, its manifest holding the run's summary and the evaluation rows
    of ``--evaluation`` (``graspd-eval policy --json-out``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", type=Path, help="a Stable-Baselines3 .zip")
    ap.add_argument("--out", type=Path, default=Path("models"))
    ap.add_argument("--summary", type=Path, default=None, help="the run's summary.json")
    ap.add_argument("--success", type=float, default=None, help="evaluation success rate")
    ap.add_argument("--pick", choices=["ppo", "sac"], default=None,
                    help="a graspd/Pick-v0 policy trained with this algorithm")
    ap.add_argument("--name", default="pick", help="--pick: the policy's name")
    ap.add_argument("--evaluation", type=Path, default=None,
                    help="--pick: JSON lines of graspd-eval policy for the manifest")
    args = ap.parse_args(argv)
    summary = json.loads(args.summary.read_text()) if args.summary else None
    if args.pick is None:
        print(export(args.model, args.out, summary=summary, success=args.success))
        return
    rows = ([json.loads(line) for line in args.evaluation.read_text().splitlines() if line]
            if args.evaluation else None)
    config = (summary or {}).get("config")
    if config is None:
        raise SystemExit("--pick needs --summary with the run's environment config")
    print(export_pick(args.model, args.pick, args.out, name=args.name, config=config,
                      summary=summary, evaluation=rows))


if __name__ == "__main__":
    main()
