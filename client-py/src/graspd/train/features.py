"""Grasp-quality features of labelled candidates, from the server that will serve the model.

The features a learned grasp-quality model sees are computed by the server alone (PlanGrasps
with ``return_features``), so that a model is trained on exactly what it is served. This module
owns the layout constants of the version it reads (:data:`FEATURE_SPEC`, :data:`GRID`,
:data:`SCALARS`, :data:`D`) and the ``features_NNNNNN.npz`` files that pair a shard's labels
with its candidates' features.

For each ``scene_NNNNNN.npz`` of a grasp-data folder (:mod:`graspd.train.grasp_data`),
:func:`compute_features` repeats the shard's PlanGrasps calls — the stored frame, intrinsics
and camera pose, the folder's workspace, ``max_grasps`` and ``num_samples``, and the scene's
planning seed — with ``return_features``. The planner is deterministic for a seed, so each call
answers the grasps it answered when the shard was written, in the same order: every stored
candidate is matched to the returned grasp of its ``(ranking, rank_index)`` and kept only when
the poses agree (``grasp_in_world`` within :data:`POSE_TOLERANCE`). Candidates that do not match
are counted per reason and dropped, never paired with another grasp's features.

**Files** (:func:`save_features`, :func:`load_features`; no pickles): ``features`` float32
[k, D], ``feature_spec``, and per row ``held``, ``failure``, ``ranking``, ``rank_index``,
``analytic``; per scene ``index``, ``style``, ``object_names``, plus the source shard's name and
SHA-256 and the dropped candidates per reason. A file is up to date when its spec is
:data:`FEATURE_SPEC` and its SHA-256 is the shard's, so :func:`extract` is resumable: it skips
those and rewrites the others. Files are written atomically.

``python -m graspd.train features --data DIR`` runs it (against ``--address`` or a server of its
own, ``$GRASPD_BIN``), and prints the counts as one JSON line.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from graspd.errors import GraspdError
from graspd.train.grasp_data import (
    MANIFEST,
    RANKINGS,
    WORKSPACE,
    GraspDataConfig,
    SceneShard,
    load_shard,
    plan_seed,
    server_client,
)

__all__ = [
    "FEATURE_SPEC",
    "FILE_FORMAT",
    "GRID",
    "GRID_SIZE",
    "POSE_TOLERANCE",
    "SCALARS",
    "D",
    "ExtractStats",
    "FeatureFile",
    "FeatureSpecError",
    "add_parser",
    "compute_features",
    "extract",
    "feature_files",
    "features_path",
    "is_up_to_date",
    "load_features",
    "read_config",
    "run",
    "save_features",
]

FEATURE_SPEC = "graspd-grasp-features/1"
"""The feature layout this module reads; files and servers of another are refused."""
GRID = (3, 12, 12, 6)
"""Channels (observed surface, observed free, unknown) × approach x × closing y × z cells,
channel-major: index ((c·12 + ix)·12 + iy)·6 + iz."""
GRID_SIZE = GRID[0] * GRID[1] * GRID[2] * GRID[3]
SCALARS = (
    "width/max_width",
    "depth/finger_length",
    "analytic_prescore",
    "friction_needed",
    "log1p_points_in_hand/7",
    "approach_dot_down",
    "abs_closing_dot_table_normal",
    "centre_height/finger_length",
    "lowest_tip_height/finger_length",
    "abs_cos_normal_a_closing",
    "abs_cos_normal_b_closing",
    "abs_view_dot_closing",
    "view_dot_approach",
    "source_antipodal",
    "source_normal_aligned",
    "source_along_normal",
)
"""The scalar terms after the grid, in order."""
D = GRID_SIZE + len(SCALARS)
"""Values per candidate (2608)."""
FILE_FORMAT = "graspd-grasp-feature-file/1"
"""Version of the ``features_NNNNNN.npz`` layout (the features inside follow ``feature_spec``)."""
POSE_TOLERANCE = 1e-4
"""Largest element-wise difference between a stored and a returned ``grasp_in_world``."""


class FeatureSpecError(ValueError):
    """Features of a layout other than :data:`FEATURE_SPEC` (a file, or a server's answer)."""


# -- files --------------------------------------------------------------------------------------


@dataclass
class FeatureFile:
    """The features and labels of one scene's matched candidates."""

    index: int
    style: str
    object_names: list[str]
    features: npt.NDArray[np.float32]
    """k × :data:`D`, one row per kept candidate."""
    held: npt.NDArray[np.bool_]
    failure: npt.NDArray[np.str_]
    ranking: npt.NDArray[np.str_]
    rank_index: npt.NDArray[np.int64]
    analytic: npt.NDArray[np.float64]
    source: str
    """The shard's file name."""
    source_sha256: str
    dropped: dict[str, int] = field(default_factory=dict)
    """Candidates of the shard left out, per reason (``missing``, ``pose``, ``no_features``)."""
    feature_spec: str = FEATURE_SPEC

    @property
    def rows(self) -> int:
        return len(self.held)


def features_path(folder: Path, index: int) -> Path:
    return folder / f"features_{index:06d}.npz"


def feature_files(folder: Path) -> list[Path]:
    """The feature files of ``folder``, by scene index."""
    return sorted(folder.glob("features_*.npz"))


def save_features(path: Path, ff: FeatureFile) -> None:
    """Write a feature file atomically (a temporary file, then a rename)."""
    k = ff.rows
    features = np.asarray(ff.features, dtype=np.float32)
    if features.shape != (k, D):
        raise ValueError(f"features: expected shape ({k}, {D}), got {features.shape}")
    arrays: dict[str, npt.ArrayLike] = {
        "format": np.array(FILE_FORMAT),
        "feature_spec": np.array(ff.feature_spec),
        "index": np.int64(ff.index),
        "style": np.array(ff.style),
        "object_names": np.array(ff.object_names, dtype=np.str_).reshape(-1),
        "features": features,
        "held": np.asarray(ff.held, dtype=np.bool_).reshape(k),
        "failure": np.asarray(ff.failure, dtype=np.str_).reshape(k),
        "ranking": np.asarray(ff.ranking, dtype=np.str_).reshape(k),
        "rank_index": np.asarray(ff.rank_index, dtype=np.int64).reshape(k),
        "analytic": np.asarray(ff.analytic, dtype=np.float64).reshape(k),
        "source": np.array(ff.source),
        "source_sha256": np.array(ff.source_sha256),
        "dropped": np.array(json.dumps(ff.dropped, sort_keys=True)),
    }
    tmp = path.with_name(f"{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    with tmp.open("wb") as f:
        np.savez_compressed(f, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, path)


def _check_spec(path: Path, z: Any) -> None:
    if "format" not in z.files or str(z["format"]) != FILE_FORMAT:
        raise FeatureSpecError(f"{path}: not a feature file of format {FILE_FORMAT}")
    spec = str(z["feature_spec"])
    if spec != FEATURE_SPEC:
        raise FeatureSpecError(f"{path}: feature spec {spec!r}, this version reads "
                               f"{FEATURE_SPEC!r}")


def load_features(path: Path) -> FeatureFile:
    """Read a file written by :func:`save_features`; raises :class:`FeatureSpecError` when its
    layout is not :data:`FEATURE_SPEC` (or its rows are not :data:`D` long)."""
    with np.load(path, allow_pickle=False) as z:
        _check_spec(path, z)
        features = np.asarray(z["features"], dtype=np.float32)
        k = len(z["held"])
        if features.shape != (k, D):
            raise FeatureSpecError(f"{path}: features of shape {features.shape}, "
                                   f"{FEATURE_SPEC} has ({k}, {D})")
        return FeatureFile(
            index=int(z["index"]), style=str(z["style"]),
            object_names=[str(n) for n in z["object_names"]], features=features,
            held=z["held"].astype(np.bool_), failure=z["failure"], ranking=z["ranking"],
            rank_index=z["rank_index"].astype(np.int64), analytic=z["analytic"],
            source=str(z["source"]), source_sha256=str(z["source_sha256"]),
            dropped={str(k): int(v) for k, v in json.loads(str(z["dropped"])).items()},
            feature_spec=str(z["feature_spec"]))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def is_up_to_date(path: Path, shard_sha256: str) -> bool:
    """Whether ``path`` is a readable feature file of :data:`FEATURE_SPEC` made from the shard
    whose SHA-256 is ``shard_sha256``."""
    if not path.exists():
        return False
    try:
        with np.load(path, allow_pickle=False) as z:
            _check_spec(path, z)
            return str(z["source_sha256"]) == shard_sha256
    except (OSError, ValueError, KeyError):
        return False


# -- one scene ----------------------------------------------------------------------------------


def read_config(folder: Path) -> GraspDataConfig:
    """The configuration a grasp-data folder was written with (its ``manifest.json``)."""
    path = folder / MANIFEST
    if not path.exists():
        raise FileNotFoundError(f"{path}: no manifest (grasp-data writes it when a run ends)")
    return GraspDataConfig.from_json(json.loads(path.read_text())["config"])


def compute_features(client: Any, config: GraspDataConfig, shard: SceneShard, *,
                     source: str = "", source_sha256: str = "") -> FeatureFile:
    """The features of ``shard``'s candidates: its PlanGrasps calls again, with
    ``return_features``, each stored candidate matched to the grasp of its ``(ranking,
    rank_index)`` and kept when the poses agree within :data:`POSE_TOLERANCE`."""
    wanted = {c.ranking for c in shard.candidates}
    fx, fy, cx, cy = (float(v) for v in shard.intrinsics)
    returned: dict[tuple[str, int], Any] = {}
    for ranking, top in zip(RANKINGS, (config.top_k, config.random_k), strict=True):
        if top == 0 or ranking not in wanted:
            continue
        try:
            plan = client.plan_grasps(
                depth=shard.depth_mm, intrinsics=(fx, fy, cx, cy),
                world_from_camera=shard.world_from_camera, workspace=WORKSPACE, ranking=ranking,
                max_grasps=top, seed=plan_seed(config, shard.index),
                num_samples=config.num_samples, return_features=True)
        except GraspdError:
            continue  # no grasps now: the stored ones are counted as missing
        if plan.grasps and plan.feature_spec != FEATURE_SPEC:
            raise FeatureSpecError(
                f"the server answers features {plan.feature_spec!r}, this version reads "
                f"{FEATURE_SPEC!r}" if plan.feature_spec else
                "the server answered no features (a server without return_features)")
        returned.update(((ranking, i), g) for i, g in enumerate(plan.grasps))

    rows: list[tuple[int, npt.NDArray[np.float32]]] = []
    dropped: dict[str, int] = {}
    for j, c in enumerate(shard.candidates):
        grasp = returned.get((c.ranking, c.rank_index))
        if grasp is None:
            reason = "missing"
        elif grasp.features is None:
            reason = "no_features"
        elif np.max(np.abs(np.asarray(grasp.pose_in_world) - c.grasp_in_world)) > POSE_TOLERANCE:
            reason = "pose"
        else:
            f = np.asarray(grasp.features, dtype=np.float32)
            if f.shape != (D,):
                raise FeatureSpecError(f"a grasp with {f.size} features; {FEATURE_SPEC} has {D}")
            rows.append((j, f))
            continue
        dropped[reason] = dropped.get(reason, 0) + 1
    keep = [j for j, _ in rows]
    cands = [shard.candidates[j] for j in keep]
    return FeatureFile(
        index=shard.index, style=shard.style, object_names=list(shard.object_names),
        features=(np.stack([f for _, f in rows]) if rows else np.zeros((0, D), np.float32)),
        held=np.array([c.held for c in cands], dtype=np.bool_),
        failure=np.array([c.failure for c in cands], dtype=np.str_),
        ranking=np.array([c.ranking for c in cands], dtype=np.str_),
        rank_index=np.array([c.rank_index for c in cands], dtype=np.int64),
        analytic=np.array([c.analytic for c in cands], dtype=np.float64),
        source=source, source_sha256=source_sha256, dropped=dropped)


# -- a folder -----------------------------------------------------------------------------------


@dataclass
class ExtractStats:
    """What one :func:`extract` run did."""

    shards: int = 0
    written: int = 0
    up_to_date: int = 0
    failed: int = 0
    matched: int = 0
    mismatched: int = 0
    mismatch_reasons: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return {"shards": self.shards, "written": self.written, "up_to_date": self.up_to_date,
                "failed": self.failed, "matched": self.matched, "mismatched": self.mismatched,
                "mismatch_reasons": dict(sorted(self.mismatch_reasons.items())),
                "feature_spec": FEATURE_SPEC, "wall_s": round(self.wall_s, 1)}


def _progress(message: str) -> None:
    print(f"[graspd-features] {message}", file=sys.stderr, flush=True)


def _scene_index(path: Path) -> int:
    return int(path.stem.removeprefix("scene_"))


def extract(folder: Path, *, address: str | None = None, client: Any = None, workers: int = 1,
            progress: Callable[[str], None] | None = _progress) -> ExtractStats:
    """Write ``features_NNNNNN.npz`` for every shard of ``folder`` without an up-to-date one.

    The calls go to ``client`` when given, else to a client of ``address``, else of a server
    started for the run (only when some shard needs it). ``workers`` calls run at a time
    (threads sharing one client: the work is the server's).
    A server answering another layout, or none, stops the run (:class:`FeatureSpecError`);
    any other failure of a scene is reported and the run goes on without it.
    """
    config = read_config(folder)
    shards = sorted(folder.glob("scene_*.npz"))
    stats = ExtractStats(shards=len(shards))
    started = time.perf_counter()
    todo: list[tuple[Path, str]] = []
    for path in shards:
        digest = _sha256(path)
        if is_up_to_date(features_path(folder, _scene_index(path)), digest):
            stats.up_to_date += 1
        else:
            todo.append((path, digest))
    if progress is not None:
        progress(f"{len(todo)} scenes to do, {stats.up_to_date} up to date in {folder}")
    if todo:
        lock = threading.Lock()

        def one(client: Any, path: Path, digest: str) -> None:
            try:
                ff = compute_features(client, config, load_shard(path), source=path.name,
                                      source_sha256=digest)
                save_features(features_path(folder, _scene_index(path)), ff)
            except FeatureSpecError:
                raise
            except Exception as error:  # reported, the run goes on without the scene
                with lock:
                    stats.failed += 1
                if progress is not None:
                    progress(f"{path.name}: failed: {type(error).__name__}: {error}")
                return
            with lock:
                stats.written += 1
                stats.matched += ff.rows
                for reason, n in ff.dropped.items():
                    stats.mismatched += n
                    stats.mismatch_reasons[reason] = stats.mismatch_reasons.get(reason, 0) + n
                line = (f"{path.name}: {ff.rows} matched, {sum(ff.dropped.values())} dropped; "
                        f"{stats.written + stats.failed}/{len(todo)}")
            if progress is not None:
                progress(line)

        with contextlib.ExitStack() as stack:
            if client is None:
                client = stack.enter_context(server_client(address))
            if workers <= 1:
                for path, digest in todo:
                    one(client, path, digest)
            else:
                with ThreadPoolExecutor(max_workers=workers) as pool:
                    futures = [pool.submit(one, client, p, d) for p, d in todo]
                    try:
                        for future in futures:
                            future.result()
                    except FeatureSpecError:
                        pool.shutdown(cancel_futures=True)
                        raise
    stats.wall_s = time.perf_counter() - started
    if progress is not None:
        progress(f"{stats.written} written, {stats.matched} candidates matched, "
                 f"{stats.mismatched} dropped, {stats.failed} scenes failed "
                 f"in {stats.wall_s:.0f} s")
    return stats


# -- command line -------------------------------------------------------------------------------


def add_parser(sub: Any) -> None:
    """The ``features`` subcommand of ``python -m graspd.train``."""
    f = sub.add_parser("features", help="grasp-quality features of labelled candidates, from "
                       "the server (PlanGrasps return_features)")
    f.add_argument("--data", type=Path, required=True,
                   help="a grasp-data folder (scene_*.npz, manifest.json); features are "
                   "written beside the shards")
    f.add_argument("--address", help="a running server (default: start one, $GRASPD_BIN)")
    f.add_argument("--workers", type=int, default=1, help="calls at a time (default 1)")


def run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Run the ``features`` subcommand."""
    try:
        stats = extract(args.data, address=args.address, workers=args.workers)
    except (FileNotFoundError, FeatureSpecError) as error:
        parser.error(str(error))
    print(json.dumps({**stats.to_json(), "data": str(args.data)}))
    return 1 if stats.failed else 0

