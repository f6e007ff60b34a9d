"""The ``python -m graspd.train`` command line: one subcommand per stage of a grasp-quality
model, each owned by its module.

- ``grasp-data``: labels from physics (:mod:`graspd.train.grasp_data`);
- ``features``: the server's features of the labelled candidates (:mod:`graspd.train.features`);
- ``grasp-model``: train, check and export the model (:mod:`graspd.train.grasp_model`; it needs
  ``torch``, so it is imported, with its own arguments, only for that subcommand).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from graspd.train import features, grasp_data

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m graspd.train",
        description="A grasp-quality model: labels from physics, features from the server, "
        "training and export.")
    sub = parser.add_subparsers(dest="command", required=True)
    grasp_data.add_parser(sub)
    features.add_parser(sub)
    sub.add_parser("grasp-model", add_help=False,
                   help="train a grasp-quality model on feature files and export it "
                   "(TorchScript and manifest); see grasp-model --help")
    args, extra = parser.parse_known_args(argv)
    if args.command == "grasp-model":
        import graspd.train.grasp_model as grasp_model

        return grasp_model.main(extra)
    if extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    if args.command == "grasp-data":
        return grasp_data.run(args, parser)
    return features.run(args, parser)
