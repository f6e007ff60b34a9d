"""PlanGrasps on the frames of a RealSense source."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import grpc

from graspd.client import Client, PlanResult
from graspd.errors import GraspdError
from graspd.realsense.capture import DepthCapture, RealSenseSource

__all__ = ["plan_stream"]


def plan_stream(
    source: RealSenseSource,
    client: Client,
    *,
    frames: int | None = None,
    every: int = 1,
    **plan_kwargs: Any,
) -> Iterator[tuple[DepthCapture, PlanResult | GraspdError]]:
    """PlanGrasps for every ``every``-th frame of a started ``source`` (the first included),
    until ``frames`` frames were planned or the source ends. ``plan_kwargs`` go to
    :meth:`graspd.Client.plan_grasps` (``world_from_camera``, ``workspace``, ``max_grasps``,
    …). A frame the server refuses yields its :class:`GraspdError`; an unreachable server
    (``UNAVAILABLE``) raises it."""
    if every < 1:
        raise ValueError(f"every: expected >= 1, got {every}")
    if frames is not None and frames < 1:
        return
    planned = 0
    for capture in source.frames():
        if capture.index % every:
            continue
        planned += 1
        try:
            result: PlanResult | GraspdError = client.plan_grasps(
                depth=capture.depth, intrinsics=capture.intrinsics,
                depth_scale=capture.depth_scale, **plan_kwargs)
        except GraspdError as error:
            if error.code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.UNIMPLEMENTED):
                raise
            result = error
        yield capture, result
        if frames is not None and planned >= frames:
            return
