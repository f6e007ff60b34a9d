"""``graspd-eval``: the evaluation protocols of PROTOCOLS.md from the command line.

``graspd-eval grasps`` runs the grasp-success protocol (§2) and prints a table and one JSON line
per ranking::

    graspd-eval grasps --objects 700-999+hard --trials 300 --ranking all --clutter 5 --seed 7

and the field's clutter-removal protocol beside it (pile or packed scenes, the field's round
rule, GSR and DR, depth noise with a per-frame depth-scale factor)::

    graspd-eval grasps --scene pile --noise --objects 700-999+hard --clutter 5 --trials 100

``graspd-eval policy`` evaluates a ``graspd/Pick-v0`` policy the same way: a server is started
on the policy's folder, plans each episode's grasp and (``--rpc stream``, the default) serves
every action through one StreamPolicy session per episode; one JSON line per object set, with
the open-loop executor on the same scenes and plans beside it (paired)::

    graspd-eval policy --manifest models/pick_policy.toml --sets 700-999 named \
        --episodes 200 --noise
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["main"]

RANKINGS = ("analytic", "random", "learned")
SCENE_STYLES = ("drop", "pile", "packed")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="graspd-eval", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    g = sub.add_parser("grasps", help="grasp success in physics (PROTOCOLS §2)")
    g.add_argument("--objects", default="700-999+hard",
                   help="object set: an index range of random_urdfs, 'hard', 'named', 'cups' "
                        "(generated cups and mugs, not a protocol set), or a '+'-joined mix "
                        "(default 700-999+hard)")
    g.add_argument("--trials", type=int, default=300,
                   help="attempts per ranking, at least (default 300)")
    g.add_argument("--ranking", choices=[*RANKINGS, "all"], default="all")
    g.add_argument("--clutter", type=int, default=5, help="objects per scene (default 5)")
    g.add_argument("--seed", type=int, default=7)
    g.add_argument("--retries", type=int, default=0,
                   help="further grasps tried down the ranking after a failure (protocol: 3)")
    g.add_argument("--max-attempts", type=int, default=None,
                   help="attempts per scene (default 8 in clutter, 1 for single objects)")
    g.add_argument("--num-samples", type=int, default=0,
                   help="candidate draw of PlanGrasps (default: the server's)")
    g.add_argument("--scene", choices=SCENE_STYLES, default="drop",
                   help="scene style: 'drop' (ours: dropped one by one into a 30x30 cm area, "
                        "attempts until clear or --max-attempts), 'pile' (random orientations "
                        "dropped into a 20x20 cm box that is then removed) or 'packed' (upright, "
                        "none touching); pile and packed follow the field's round rule (stop "
                        "when clear, on no grasp, or after 2 failures in a row) and also report "
                        "GSR and DR (default drop)")
    g.add_argument("--noise", action="store_true",
                   help="add a per-frame depth-scale factor (mean 1, sigma "
                        "--depth-scale-sigma) to the D435 depth model (default off)")
    g.add_argument("--depth-scale-sigma", type=float, default=0.03,
                   help="sigma of the depth-scale factor with --noise (default 0.03)")
    g.add_argument("--known-table", action="store_true",
                   help="give the server the table plane (support_plane_in_world), as a "
                        "calibrated cell would, so that it measures and undoes each frame's "
                        "depth-scale factor (default off)")
    g.add_argument("--server-binary", type=Path, default=None,
                   help="start this graspd binary (default: the repository's build)")
    g.add_argument("--models-dir", type=Path, default=None,
                   help="the started server's models folder (default: models/); the learned "
                        "ranking needs a grasp-quality model there")
    g.add_argument("--address", default=None,
                   help="use a running server at HOST:PORT instead of starting one")
    g.add_argument("--json-out", type=Path, default=None,
                   help="also append the JSON lines to this file")
    g.add_argument("--quiet", action="store_true", help="no progress on stderr")
    pol = sub.add_parser("policy", help="a pick policy's success per object set (graspd/Pick-v0)")
    pol.add_argument("--manifest", type=Path, default=Path("models/pick_policy.toml"),
                     help="the policy's manifest (its folder is the started server's models)")
    pol.add_argument("--sets", nargs="+", default=["700-999", "named"],
                     help="held-out object sets, one row each (default 700-999 named)")
    pol.add_argument("--episodes", type=int, default=200, help="episodes per set (default 200)")
    pol.add_argument("--first-seed", type=int, default=20_000)
    pol.add_argument("--noise", action="store_true",
                     help="perception noise (depth scale, planned pose and width) and "
                          "action-timing noise")
    pol.add_argument("--distractors", type=int, nargs=2, default=[0, 0], metavar=("MIN", "MAX"))
    pol.add_argument("--rpc", choices=["stream", "step", "local", "scripted"], default="stream",
                     help="actions from StreamPolicy, StepPolicy, the TorchScript file here, or "
                          "the scripted executor the demonstrations come from (a baseline)")
    pol.add_argument("--no-open-loop", action="store_true",
                     help="skip the paired open-loop executor")
    pol.add_argument("--server-binary", type=Path, default=None)
    pol.add_argument("--address", default=None,
                     help="use a running server (serving the policy) at HOST:PORT")
    pol.add_argument("--json-out", type=Path, default=None)
    return parser


def _check(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.scene != "drop":
        if args.retries:
            parser.error("--retries: the field's round rule (--scene pile/packed) executes one "
                         "grasp per attempt")
        if args.max_attempts is not None:
            parser.error("--max-attempts: the field's round rule (--scene pile/packed) decides "
                         "when a round stops")
    if args.depth_scale_sigma < 0.0:
        parser.error("--depth-scale-sigma: expected >= 0")


def _grasps(args: argparse.Namespace) -> int:
    from graspd.client import Client
    from graspd.eval.grasps import EvalConfig, evaluate, header, stderr_progress, summarise
    from graspd.process import ServerProcess

    if args.ranking == "all":
        rankings: tuple[str, ...] = RANKINGS
    elif args.ranking == "random":
        rankings = ("random",)
    elif args.ranking == "learned":
        # The learned ranking is paired against both rankings it must beat, on the same scenes.
        rankings = ("analytic", "learned", "random")
    else:
        rankings = (args.ranking, "random")  # the baseline runs alongside, on the same scenes
    config = EvalConfig(objects=args.objects, clutter=args.clutter, attempts=args.trials,
                        rankings=rankings, seed=args.seed, retries=args.retries,
                        max_attempts=args.max_attempts, num_samples=args.num_samples,
                        scene=args.scene, noise=args.noise,
                        depth_scale_sigma=args.depth_scale_sigma, known_table=args.known_table)
    progress = None if args.quiet else stderr_progress
    if args.address is not None:
        with Client(args.address, busy_retries=20) as client:
            records = evaluate(client, config, progress=progress)
    else:
        with (ServerProcess(binary=args.server_binary, models_dir=args.models_dir) as server,
              server.client(busy_retries=20) as client):
            records = evaluate(client, config, progress=progress)
    rows = summarise(records, config)
    title = (f"grasp success, clutter {config.clutter}, objects {config.objects}, seed "
             f"{config.seed}, retries {config.retries}")
    if config.field_rule or config.noise:
        title += f", scene {config.scene}"
        if config.noise:
            title += f", depth-scale sigma {config.depth_scale_sigma:g}"
    if config.known_table:
        title += ", known table"
    print(title)
    print(header(config))
    for row in rows:
        print(row.human())
    _emit([row.row for row in rows], args.json_out)
    return 0


def _emit(rows: Sequence[dict[str, object]], json_out: Path | None) -> None:
    """One JSON line per row on stdout, and appended to ``json_out`` if given."""
    lines = [json.dumps(row, sort_keys=False) for row in rows]
    for line in lines:
        print(line)
    if json_out is not None:
        with json_out.open("a") as out:
            for line in lines:
                out.write(line + "\n")


def _policy(args: argparse.Namespace) -> int:
    from graspd.rl.pick_eval import evaluate_policy

    rows = evaluate_policy(manifest=args.manifest, sets=args.sets, episodes=args.episodes,
                           noise=args.noise, distractors=(args.distractors[0],
                                                          args.distractors[1]),
                           open_loop=not args.no_open_loop, rpc=args.rpc, address=args.address,
                           binary=args.server_binary, first_seed=args.first_seed)
    print(f"{'objects':<12} {'episodes':>8} {'success':>8} {'wilson95':<14} {'open loop':>9} "
          f"{'diff':>6} {'ci95':<16}")
    for r in rows:
        lo, hi = r["wilson95"]
        line = f"{r['objects']:<12} {r['episodes']:>8} {r['success']:>8.3f} [{lo:.3f},{hi:.3f}]"
        if "open_loop_success" in r:
            dlo, dhi = r["vs_open_loop_ci95"]
            line += (f" {r['open_loop_success']:>9.3f} {r['vs_open_loop']:>+6.3f} "
                     f"[{dlo:+.3f},{dhi:+.3f}]")
        print(line)
    _emit(rows, args.json_out)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "policy":
        if args.episodes < 1:
            parser.error("--episodes: expected at least 1")
        return _policy(args)
    if args.command == "grasps":
        _check(parser, args)
        return _grasps(args)
    return 2  # pragma: no cover - argparse refuses unknown commands


if __name__ == "__main__":
    sys.exit(main())
