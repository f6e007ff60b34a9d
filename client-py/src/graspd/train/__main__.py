"""``python -m graspd.train grasp-data|features|grasp-model ...`` (see :mod:`graspd.train.cli`)."""

from __future__ import annotations

import sys

from graspd.train.cli import main

if __name__ == "__main__":
    sys.exit(main())
