"""``python -m graspd.train grasp-data ...`` (see :mod:`graspd.train.grasp_data`)."""

from __future__ import annotations

import sys

from graspd.train.grasp_data import main

if __name__ == "__main__":
    sys.exit(main())
