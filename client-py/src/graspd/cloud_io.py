"""Reading point clouds from files (``.ply``, ``.pcd``, ``.xyz``, …) through open3d, and
``.npz``/``.npy`` arrays through numpy.

open3d's wheel links libusb; on machines without the system library, the copy that the
``libusb-package`` wheel ships is loaded first so the import succeeds.
"""

from __future__ import annotations

import ctypes
import glob
import os
from pathlib import Path
from types import ModuleType

import numpy as np
import numpy.typing as npt

__all__ = ["import_open3d", "read_cloud"]


def _preload_libusb() -> bool:
    try:
        import libusb_package
    except ImportError:
        return False
    folder = os.path.dirname(libusb_package.__file__)
    for path in sorted(glob.glob(os.path.join(folder, "libusb-1.0*.so*"))):
        ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
        return True
    return False


def import_open3d() -> ModuleType:
    """``import open3d``, loading a bundled libusb first if the system lacks one."""
    try:
        import open3d
    except ImportError as error:
        if "libusb" not in str(error) or not _preload_libusb():
            raise
        import open3d
    return open3d


def read_cloud(path: str | Path) -> npt.NDArray[np.float32]:
    """The points of a cloud file as an (N, 3) float32 array, metres, in the file's frame."""
    path = Path(path)
    if path.suffix == ".npy":
        points = np.load(path)
    elif path.suffix == ".npz":
        with np.load(path) as data:
            points = data["points"]
    else:
        o3d = import_open3d()
        cloud = o3d.io.read_point_cloud(str(path))
        points = np.asarray(cloud.points)
        if len(points) == 0:
            raise ValueError(f"{path}: no points read (unknown format or empty file)")
    points = np.asarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{path}: expected (N, 3) points, got shape {points.shape}")
    return points
