"""Drawing graspd's answers in rerun (the ``viz`` extra): where a recording goes, and the gripper
drawn from the geometry the server reports.

Every ``--rerun`` flag takes the forms of ``graspd serve --rerun``, with the same meaning:

* ``off`` (or nothing): no recording;
* ``save:DIR``: a new ``.rrd`` file in the folder ``DIR`` (created), one per run, named
  ``APP-SECONDS-PID.rrd``; a path ending in ``.rrd`` names the file itself;
* ``connect:ADDR``: stream to a running viewer or server at ``ADDR``, a rerun URL such as
  ``rerun+http://127.0.0.1:9876/proxy``; a bare ``HOST:PORT`` stands for
  ``rerun+http://HOST:PORT/proxy``.

The Python side adds ``connect`` alone (the viewer's default address) and ``spawn`` (start a
local viewer).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from graspd.client import GripperGeometry

if TYPE_CHECKING:
    import rerun as rr

__all__ = ["RerunTarget", "gripper_strips", "open_recording", "parse_rerun_target"]

RERUN_FORMS = "off, save:DIR, connect:ADDR, connect or spawn"


@dataclass(frozen=True)
class RerunTarget:
    """A parsed ``--rerun`` value: ``kind`` and, for ``save`` and ``connect``, ``where`` (the
    folder or ``.rrd`` file; the URL, empty for the viewer's default)."""

    kind: Literal["off", "save", "connect", "spawn"]
    where: str = ""

    @property
    def on(self) -> bool:
        return self.kind != "off"

    def save_path(self, application_id: str) -> Path:
        """The ``.rrd`` file that ``save`` writes for one run of ``application_id``."""
        if self.kind != "save":
            raise ValueError(f"not a save target: {self.kind}")
        path = Path(self.where)
        if path.suffix == ".rrd":
            return path
        return path / f"{application_id}-{int(time.time())}-{os.getpid()}.rrd"


def parse_rerun_target(text: str) -> RerunTarget:
    """A ``--rerun`` value (see the module docs); a ``ValueError`` names the accepted forms."""
    kind, colon, where = text.partition(":")
    if text in ("", "off"):
        return RerunTarget("off")
    if kind == "save" and where:
        return RerunTarget("save", where)
    if kind == "connect" and (where or not colon):
        if where and "://" not in where:
            where = f"rerun+http://{where}/proxy"
        return RerunTarget("connect", where)
    if text == "spawn":
        return RerunTarget("spawn")
    raise ValueError(f"`{text}`: expected {RERUN_FORMS}")


def open_recording(target: RerunTarget, application_id: str) -> rr.RecordingStream | None:
    """A rerun recording stream sending to ``target``, or ``None`` for ``off``."""
    import rerun as rr

    if not target.on:
        return None
    recording = rr.RecordingStream(application_id)
    if target.kind == "save":
        path = target.save_path(application_id)
        path.parent.mkdir(parents=True, exist_ok=True)
        recording.save(path)
    elif target.kind == "spawn":
        recording.spawn()
    elif target.where:
        recording.connect_grpc(target.where)
    else:
        recording.connect_grpc()
    return recording


def gripper_strips(
    pose: npt.ArrayLike, width: float, depth: float, gripper: GripperGeometry
) -> list[npt.NDArray[np.float64]]:
    """A grasp's gripper as two 3D line strips in the frame of ``pose`` (the 4×4 grasp pose: x =
    approach, y = closing axis, origin between the contacts), drawn as the server's recordings
    draw it: the fingers and the palm as one U, through the fingers' mid-planes
    (``width / 2 + finger_thickness / 2`` either side) from the fingertips ``depth`` past the
    contacts back ``finger_length`` to the palm, then a stem of ``palm_depth`` back along the
    approach."""
    m = np.asarray(pose, dtype=np.float64)
    half = max(width, 0.005) / 2.0 + gripper.finger_thickness / 2.0
    base = depth - gripper.finger_length
    jaw = np.array([[depth, -half, 0.0], [base, -half, 0.0], [base, half, 0.0],
                    [depth, half, 0.0]])
    stem = np.array([[base, 0.0, 0.0], [base - gripper.palm_depth, 0.0, 0.0]])
    return [local @ m[:3, :3].T + m[:3, 3] for local in (jaw, stem)]
