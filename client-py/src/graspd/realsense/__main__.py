"""``python -m graspd.realsense``: the ``graspd-realsense`` command line."""

import sys

from graspd.realsense.cli import main

sys.exit(main())
