"""A learned grasp-quality model: P(held) of a PlanGrasps candidate from the server's features.

This module owns the model, its training and its export. It reads the feature files of one or
more grasp-data folders (:mod:`graspd.train.features`; another layout than
:data:`~graspd.train.features.FEATURE_SPEC` is refused) and:

- **splits by object** (:func:`split_by_object`): a fraction of the object names (about 12 %,
  drawn from a seed) are validation objects; every scene holding one of them is a validation
  scene, the others train, so no training scene holds a validation object;
- **trains** :class:`GraspQualityNet` (two strided 3-D convolutions over the 3 × 12 × 12 × 6
  grid, concatenated with the standardised scalar terms, two dense layers; about 0.43 M
  multiply-adds a candidate) with binary cross-entropy on ``held``, AdamW and a cosine learning
  rate, deterministically for a seed (``torch.manual_seed``, a fixed thread count, seeded
  batches). The grid and the contact terms are symmetric under a half turn about the approach
  (the parallel hand is): each sample is seen turned with probability ½ (``flip``);
- **measures** on the validation scenes (:func:`evaluate`): loss, AUC, and the held rate of the
  first choice per scene over the candidates of both of its calls (analytic ∪ random): the one
  the model ranks first, the analytic order's first (``rank_index`` 0 of ``analytic``), a random
  one (the scene's mean held rate) and the best possible (any candidate held);
- **exports** (:func:`export`) ``NAME.pt`` (TorchScript: float32 [N, D] → [N, 1] probabilities,
  the standardisation inside, checked against the eager model before it is written),
  ``NAME.toml`` (the manifest the server reads) and ``NAME.summary.json`` (data, labels, split,
  metrics, time, size). Files are written atomically.

``python -m graspd.train grasp-model --data DIR --out models --name grasp_quality`` runs it, with
a progress bar and optional TensorBoard logs (``--tensorboard``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import torch
from torch import nn

from graspd.train.features import (
    FEATURE_SPEC,
    GRID,
    GRID_SIZE,
    SCALARS,
    D,
    FeatureFile,
    feature_files,
    load_features,
)
from graspd.train.grasp_data import MANIFEST

__all__ = [
    "KIND",
    "GraspQualityNet",
    "LabelSet",
    "SceneInfo",
    "Split",
    "TrainConfig",
    "Trained",
    "auc",
    "count_macs",
    "evaluate",
    "export",
    "flip_features",
    "label_set",
    "load_label_set",
    "main",
    "manifest_text",
    "split_by_object",
    "top1",
    "train",
]

KIND = "grasp_quality"
# Scalar terms (offsets after the grid) that trade places under a half turn about the approach:
# the two contacts' |cos| against the closing axis.
_NORMAL_A, _NORMAL_B = SCALARS.index("abs_cos_normal_a_closing"), SCALARS.index(
    "abs_cos_normal_b_closing")


# -- labelled candidates ------------------------------------------------------------------------


@dataclass(frozen=True)
class SceneInfo:
    """A scene of the data: where it came from and what it holds."""

    folder: str
    index: int
    style: str
    object_names: tuple[str, ...]


@dataclass
class LabelSet:
    """Labelled candidates (rows) of several scenes."""

    features: npt.NDArray[np.float32]
    """n × :data:`~graspd.train.features.D`."""
    held: npt.NDArray[np.bool_]
    scene: npt.NDArray[np.int64]
    """Each row's scene, an index into :attr:`scenes`."""
    ranking: npt.NDArray[np.str_]
    rank_index: npt.NDArray[np.int64]
    scenes: list[SceneInfo]
    folders: list[dict[str, Any]] = field(default_factory=list)
    """Per data folder: its path, its manifest's seeds and counts."""

    @property
    def rows(self) -> int:
        return len(self.held)

    def styles(self) -> npt.NDArray[np.str_]:
        """Each row's scene style."""
        per_scene = np.array([s.style for s in self.scenes], dtype=np.str_)
        return per_scene[self.scene] if self.rows else np.zeros(0, dtype=np.str_)


def label_set(files: Sequence[tuple[str, FeatureFile]]) -> LabelSet:
    """The rows of ``(folder, feature file)`` pairs, one scene per file."""
    scenes = [SceneInfo(folder, f.index, f.style, tuple(f.object_names)) for folder, f in files]
    fs = [f for _, f in files]
    return LabelSet(
        features=(np.concatenate([f.features for f in fs]) if fs else
                  np.zeros((0, D), np.float32)).astype(np.float32, copy=False),
        held=np.concatenate([f.held for f in fs]).astype(np.bool_) if fs else np.zeros(0, bool),
        scene=np.concatenate([np.full(f.rows, i, dtype=np.int64) for i, f in enumerate(fs)])
        if fs else np.zeros(0, np.int64),
        ranking=np.concatenate([f.ranking for f in fs]).astype(np.str_) if fs else
        np.zeros(0, np.str_),
        rank_index=np.concatenate([f.rank_index for f in fs]).astype(np.int64) if fs else
        np.zeros(0, np.int64),
        scenes=scenes)


def load_label_set(folders: Sequence[Path]) -> LabelSet:
    """Every feature file of ``folders`` (refusing another layout than
    :data:`~graspd.train.features.FEATURE_SPEC`), with each folder's manifest seeds."""
    files: list[tuple[str, FeatureFile]] = []
    infos: list[dict[str, Any]] = []
    for folder in folders:
        paths = feature_files(folder)
        if not paths:
            raise FileNotFoundError(f"{folder}: no feature files (python -m graspd.train "
                                    "features --data DIR writes them)")
        loaded = [(str(folder), load_features(p)) for p in paths]
        files.extend(loaded)
        info: dict[str, Any] = {"folder": str(folder), "feature_files": len(paths),
                                "scenes": len(list(folder.glob("scene_*.npz"))),
                                "labels": sum(f.rows for _, f in loaded),
                                "dropped": sum(sum(f.dropped.values()) for _, f in loaded)}
        manifest = folder / MANIFEST
        if manifest.exists():
            m = json.loads(manifest.read_text())
            info["seed"] = m["config"]["seed"]
            info["hard_set"] = f"hard_set(seed={m['config']['seed']}, " \
                               f"count={m['config']['hard_count']})"
            if m["config"].get("cup_count"):
                info["cups"] = f"cups(seed={m['config']['seed']}, " \
                               f"count={m['config']['cup_count']})"
            info["config"] = m["config"]
            info["manifest_labels"] = m.get("labels")
        infos.append(info)
    labels = label_set(files)
    labels.folders = infos
    return labels


# -- the split ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Split:
    """Scenes for training and for validation, disjoint in objects."""

    validation_objects: tuple[str, ...]
    objects: int
    """Distinct object names over every scene."""
    train_scenes: npt.NDArray[np.int64]
    validation_scenes: npt.NDArray[np.int64]
    seed: int
    fraction: float


def split_by_object(scene_objects: Sequence[Sequence[str]], *, fraction: float = 0.12,
                    seed: int = 0) -> Split:
    """Draw ``round(fraction × objects)`` (at least one when there are two or more) object names
    from ``seed``; scenes holding any of them validate, the others train.

    >>> s = split_by_object([["a"], ["b"], ["a", "c"], ["d"]], fraction=0.25, seed=3)
    >>> held_out = set(s.validation_objects)
    >>> all(not held_out & set(o) for o in [[["a"], ["b"], ["a", "c"], ["d"]][i] for i in
    ...     s.train_scenes])
    True
    """
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction: expected 0 < fraction < 1, got {fraction}")
    names = sorted({n for objs in scene_objects for n in objs})
    count = max(1, round(fraction * len(names))) if len(names) >= 2 else 0
    rng = np.random.default_rng(seed)
    chosen = tuple(sorted(str(n) for n in rng.choice(np.array(names, dtype=np.str_), count,
                                                      replace=False))) if count else ()
    held_out = set(chosen)
    validation = np.array([i for i, objs in enumerate(scene_objects) if held_out & set(objs)],
                          dtype=np.int64)
    train = np.setdiff1d(np.arange(len(scene_objects), dtype=np.int64), validation)
    return Split(validation_objects=chosen, objects=len(names), train_scenes=train,
                 validation_scenes=validation, seed=seed, fraction=fraction)


# -- the network --------------------------------------------------------------------------------


class GraspQualityNet(nn.Module):
    """float32 [N, D] features → [N, 1] P(held).

    The grid (the first :data:`~graspd.train.features.GRID_SIZE` values, 0/1) goes through two
    3-D convolutions of stride 2 (3 → ``channels[0]`` → ``channels[1]``, kernel 3: 12 × 12 × 6
    → 6 × 6 × 3 → 3 × 3 × 2) and a dense layer to ``hidden``; the scalar terms are standardised
    with the training set's mean and deviation (buffers, so the exported module carries them),
    concatenated, and two dense layers give the logit.
    """

    if TYPE_CHECKING:  # buffers; TorchScript reads their types from the values
        scalar_mean: torch.Tensor
        scalar_inv_std: torch.Tensor

    def __init__(self, scalar_mean: npt.ArrayLike, scalar_std: npt.ArrayLike, *,
                 channels: tuple[int, int] = (16, 32), hidden: int = 64) -> None:
        super().__init__()
        mean = torch.as_tensor(np.asarray(scalar_mean, dtype=np.float32).reshape(len(SCALARS)))
        std = torch.as_tensor(np.asarray(scalar_std, dtype=np.float32).reshape(len(SCALARS)))
        self.register_buffer("scalar_mean", mean.clone())
        self.register_buffer("scalar_inv_std",
                             torch.where(std > 1e-6, 1.0 / std.clamp_min(1e-6),
                                         torch.ones_like(std)))
        c1, c2 = channels
        self.grid = nn.Sequential(
            nn.Conv3d(GRID[0], c1, kernel_size=3, stride=2, padding=1), nn.ReLU(),
            nn.Conv3d(c1, c2, kernel_size=3, stride=2, padding=1), nn.ReLU(),
            nn.Flatten(),
            nn.Linear(c2 * _after(GRID[1]) * _after(GRID[2]) * _after(GRID[3]), hidden),
            nn.ReLU(),
        )
        self.head = nn.Sequential(
            nn.Linear(hidden + len(SCALARS), hidden), nn.ReLU(), nn.Linear(hidden, 1))
        self.grid_shape = GRID
        self.channels = channels
        self.hidden = hidden

    def logit(self, x: torch.Tensor) -> torch.Tensor:
        """[N, D] → [N, 1] logits (training uses these)."""
        c, nx, ny, nz = self.grid_shape
        cells = c * nx * ny * nz
        grid = x[:, :cells].reshape(x.shape[0], c, nx, ny, nz)
        scalars = (x[:, cells:] - self.scalar_mean) * self.scalar_inv_std
        g: torch.Tensor = self.grid(grid)
        out: torch.Tensor = self.head(torch.cat([g, scalars], dim=1))
        return out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.logit(x.float()))

    def describe(self) -> str:
        c1, c2 = self.channels
        return (f"Conv3d(3→{c1}, k3, s2) ReLU, Conv3d({c1}→{c2}, k3, s2) ReLU "
                f"[12×12×6 → 6×6×3 → 3×3×2], Linear({c2 * 18}→{self.hidden}) ReLU; "
                f"concat {len(SCALARS)} standardised scalars; Linear({self.hidden + 16}→"
                f"{self.hidden}) ReLU, Linear({self.hidden}→1), sigmoid")


def _after(cells: int) -> int:
    """Cells along an axis after two convolutions of kernel 3, stride 2, padding 1."""
    for _ in range(2):
        cells = (cells - 1) // 2 + 1
    return cells


def count_macs(model: nn.Module) -> int:
    """Multiply-adds of one candidate through ``model``'s convolutions and dense layers."""
    total = 0

    def hook(module: nn.Module, _inputs: Any, output: torch.Tensor) -> None:
        nonlocal total
        if isinstance(module, nn.Conv3d):
            k = math.prod(module.kernel_size) * module.in_channels // module.groups
            total += int(output[0].numel()) * k
        elif isinstance(module, nn.Linear):
            total += module.in_features * module.out_features

    handles = [m.register_forward_hook(hook) for m in model.modules()
               if isinstance(m, nn.Conv3d | nn.Linear)]
    try:
        with torch.no_grad():
            model(torch.zeros(1, D))
    finally:
        for h in handles:
            h.remove()
    return total


def flip_features(x: torch.Tensor) -> torch.Tensor:
    """The features of the same grasp turned half a turn about its approach: the grid mirrored
    along y and z, the two contact terms swapped."""
    n = x.shape[0]
    grid = x[:, :GRID_SIZE].reshape(n, *GRID).flip(3, 4).reshape(n, GRID_SIZE)
    scalars = x[:, GRID_SIZE:].clone()
    scalars[:, [_NORMAL_A, _NORMAL_B]] = scalars[:, [_NORMAL_B, _NORMAL_A]]
    return torch.cat([grid, scalars], dim=1)


# -- metrics ------------------------------------------------------------------------------------


def auc(scores: npt.ArrayLike, labels: npt.ArrayLike) -> float:
    """Area under the ROC curve (ties count half); NaN without both classes.

    >>> auc([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1])
    0.75
    """
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    y = np.asarray(labels).astype(bool).reshape(-1)
    pos, neg = int(y.sum()), int((~y).sum())
    if pos == 0 or neg == 0:
        return float("nan")
    order = np.argsort(s, kind="mergesort")
    ranks = np.empty(len(s), dtype=np.float64)
    sorted_s = s[order]
    i = 0
    while i < len(s):  # average ranks over ties
        j = i
        while j + 1 < len(s) and sorted_s[j + 1] == sorted_s[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2.0 + 1.0
        i = j + 1
    return float((ranks[y].sum() - pos * (pos + 1) / 2.0) / (pos * neg))


def top1(scores: npt.ArrayLike, labels: LabelSet, rows: npt.NDArray[np.int64]) -> dict[str, Any]:
    """Held rate of the first choice per scene of ``rows`` (both calls' candidates together):
    ``learned`` (highest score), ``analytic`` (``rank_index`` 0 of the analytic call),
    ``random`` (the scene's mean held rate) and ``oracle`` (any held), over the scenes that have
    an analytic first candidate (``scenes``), and by style."""
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    held = labels.held[rows]
    scene = labels.scene[rows]
    first = (labels.ranking[rows] == "analytic") & (labels.rank_index[rows] == 0)
    per: dict[str, list[tuple[float, float, float, float]]] = {}
    skipped = 0
    order = np.argsort(scene, kind="stable")
    bounds = np.flatnonzero(np.diff(scene[order])) + 1
    for group in np.split(order, bounds) if len(order) else []:
        a = group[first[group]]
        if len(a) == 0:
            skipped += 1
            continue
        best = group[int(np.argmax(s[group]))]
        style = labels.scenes[int(scene[group[0]])].style
        per.setdefault(style, []).append((float(held[best]), float(held[a[0]]),
                                          float(held[group].mean()), float(held[group].any())))

    def means(xs: list[tuple[float, float, float, float]]) -> dict[str, Any]:
        m = np.mean(np.array(xs), axis=0) if xs else [float("nan")] * 4
        return {"scenes": len(xs), "learned": round(float(m[0]), 4),
                "analytic": round(float(m[1]), 4), "random": round(float(m[2]), 4),
                "oracle": round(float(m[3]), 4)}

    every = [x for xs in per.values() for x in xs]
    return {**means(every), "scenes_without_analytic_first": skipped,
            "by_style": {k: means(v) for k, v in sorted(per.items())}}


def _predict(model: GraspQualityNet, x: npt.NDArray[np.float32],
             batch: int = 4096) -> npt.NDArray[np.float64]:
    """Logits of ``x``, in batches."""
    out = []
    with torch.inference_mode():
        for i in range(0, len(x), batch):
            out.append(model.logit(torch.from_numpy(x[i:i + batch])).reshape(-1).double().numpy())
    return np.concatenate(out) if out else np.zeros(0)


def evaluate(model: GraspQualityNet, labels: LabelSet,
             rows: npt.NDArray[np.int64]) -> dict[str, Any]:
    """Loss, AUC (and the analytic pre-score's AUC) and :func:`top1` of ``rows``."""
    model.eval()
    logits = _predict(model, labels.features[rows])
    y = labels.held[rows].astype(np.float64)
    # BCE from logits, stably: log(1 + e^z) − y·z.
    loss = float(np.mean(np.logaddexp(0.0, logits) - y * logits)) if len(y) else float("nan")
    prescore = labels.features[rows, GRID_SIZE + SCALARS.index("analytic_prescore")]
    return {"rows": len(rows), "positives": int(y.sum()), "loss": round(loss, 5),
            "auc": round(auc(logits, y), 4), "auc_analytic_prescore": round(auc(prescore, y), 4),
            "top1": top1(logits, labels, rows)}


# -- training -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrainConfig:
    """How a model is trained (everything that decides its weights, with the data)."""

    epochs: int = 40
    batch_size: int = 128
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0
    """Initial weights, batch order and flips; the split draws from ``split_seed``."""
    threads: int = 1
    """Torch CPU threads (results are reproducible for a given count)."""
    flip: bool = True
    """See each sample turned half a turn about its approach with probability ½."""
    channels: tuple[int, int] = (16, 32)
    hidden: int = 64
    validation_fraction: float = 0.12
    """Of the object names, held out."""
    split_seed: int = 0


@dataclass
class Trained:
    """A trained model with its split, metrics and costs."""

    model: GraspQualityNet
    split: Split
    config: TrainConfig
    validation: dict[str, Any]
    """:func:`evaluate` of the validation rows after the last epoch."""
    history: list[dict[str, Any]]
    train_rows: int
    validation_rows: int
    wall_s: float
    """The whole loop, validation passes included."""
    step_s: float
    """Optimisation steps only."""

    @property
    def s_per_epoch_per_10k_labels(self) -> float:
        return self.step_s / max(1, self.config.epochs) / max(1, self.train_rows) * 10_000


def _rows_of(labels: LabelSet, scenes: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    return np.flatnonzero(np.isin(labels.scene, scenes)).astype(np.int64)


def train(labels: LabelSet, config: TrainConfig = TrainConfig(), *, progress: bool = True,
          tensorboard: Path | None = None,
          log: Callable[[str], None] | None = None) -> Trained:
    """Split ``labels`` by object, train on the training scenes, evaluate on the others."""
    split = split_by_object([s.object_names for s in labels.scenes],
                            fraction=config.validation_fraction, seed=config.split_seed)
    train_rows, val_rows = (_rows_of(labels, split.train_scenes),
                            _rows_of(labels, split.validation_scenes))
    if len(train_rows) == 0 or len(val_rows) == 0:
        raise ValueError(f"the split leaves {len(train_rows)} training and {len(val_rows)} "
                         "validation candidates: more scenes are needed")
    if log is not None:
        log(f"split: {len(split.validation_objects)} of {split.objects} objects held out; "
            f"{len(split.train_scenes)} training scenes ({len(train_rows)} candidates), "
            f"{len(split.validation_scenes)} validation scenes ({len(val_rows)} candidates)")
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    x_train = torch.from_numpy(np.ascontiguousarray(labels.features[train_rows]))
    y_train = torch.from_numpy(labels.held[train_rows].astype(np.float32)).reshape(-1, 1)
    scalars = labels.features[train_rows, GRID_SIZE:].astype(np.float64)
    model = GraspQualityNet(scalars.mean(axis=0), scalars.std(axis=0),
                            channels=config.channels, hidden=config.hidden)
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr,
                                  weight_decay=config.weight_decay)
    steps_per_epoch = math.ceil(len(train_rows) / config.batch_size)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(
        optimiser, T_max=max(1, config.epochs * steps_per_epoch))
    loss_fn = nn.BCEWithLogitsLoss()
    generator = torch.Generator().manual_seed(config.seed)
    writer = _writer(tensorboard)
    history: list[dict[str, Any]] = []
    validation: dict[str, Any] = {}
    step_s = 0.0
    started = time.perf_counter()
    from tqdm import tqdm

    bar = tqdm(range(config.epochs), desc="grasp-model", unit="epoch", disable=not progress,
               file=sys.stderr, dynamic_ncols=True)
    for epoch in bar:
        t = time.perf_counter()
        model.train()
        order = torch.randperm(len(train_rows), generator=generator)
        total = 0.0
        for i in range(0, len(order), config.batch_size):
            batch = order[i:i + config.batch_size]
            xb, yb = x_train[batch], y_train[batch]
            if config.flip:
                turn = torch.rand(len(batch), generator=generator) < 0.5
                if bool(turn.any()):
                    xb = xb.clone()
                    xb[turn] = flip_features(xb[turn])
            loss = loss_fn(model.logit(xb), yb)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            schedule.step()
            total += float(loss.detach()) * len(batch)
        step_s += time.perf_counter() - t
        validation = evaluate(model, labels, val_rows)
        row = {"epoch": epoch + 1, "train_loss": round(total / len(train_rows), 5),
               "val_loss": validation["loss"], "val_auc": validation["auc"],
               "val_top1_learned": validation["top1"]["learned"],
               "lr": float(f"{schedule.get_last_lr()[0]:.6g}")}
        history.append(row)
        bar.set_postfix(loss=row["train_loss"], val_loss=row["val_loss"], auc=row["val_auc"],
                        top1=row["val_top1_learned"])
        if writer is not None:
            for key, value in row.items():
                if key != "epoch":
                    writer.add_scalar(key.replace("_", "/", 1), value, epoch + 1)
    bar.close()
    if writer is not None:
        writer.add_scalar("val/top1_analytic", validation["top1"]["analytic"], config.epochs)
        writer.add_scalar("val/top1_random", validation["top1"]["random"], config.epochs)
        writer.close()
    model.eval()
    return Trained(model=model, split=split, config=config, validation=validation,
                   history=history, train_rows=len(train_rows), validation_rows=len(val_rows),
                   wall_s=time.perf_counter() - started, step_s=step_s)


def _writer(folder: Path | None) -> Any:
    if folder is None:
        return None
    from torch.utils.tensorboard import SummaryWriter

    return SummaryWriter(log_dir=str(folder))


# -- summary, manifest, export ------------------------------------------------------------------


def _counts(held: npt.NDArray[np.bool_]) -> dict[str, Any]:
    n, p = len(held), int(held.sum())
    return {"labels": n, "positives": p, "rate": round(p / n, 4) if n else None}


def summarise(labels: LabelSet, trained: Trained, *, name: str) -> dict[str, Any]:
    """What ``NAME.summary.json`` holds."""
    styles = labels.styles()
    by_class: dict[str, dict[str, Any]] = {}
    for style in sorted(set(styles.tolist())):
        by_class[style] = {r: _counts(labels.held[(styles == style) & (labels.ranking == r)])
                           for r in sorted(set(labels.ranking.tolist()))}
    split = trained.split
    model = trained.model

    def part(scenes: npt.NDArray[np.int64]) -> dict[str, Any]:
        rows = _rows_of(labels, scenes)
        return {"scenes": len(scenes), **_counts(labels.held[rows])}

    cfg = asdict(trained.config)
    cfg["channels"] = list(trained.config.channels)
    return {
        "name": name,
        "kind": KIND,
        "feature_spec": FEATURE_SPEC,
        "input_dim": D,
        "data": labels.folders,
        "labels": {
            **_counts(labels.held),
            "by_style": {s: _counts(labels.held[styles == s]) for s in sorted(set(styles))},
            "by_ranking": {r: _counts(labels.held[labels.ranking == r])
                           for r in sorted(set(labels.ranking.tolist()))},
        },
        "success_by_style_and_ranking": by_class,
        "split": {
            "rule": "object names drawn from the split seed are held out; every scene holding "
                    "one validates, the others train",
            "seed": split.seed, "object_fraction": split.fraction, "objects": split.objects,
            "validation_objects": list(split.validation_objects),
            "train": part(split.train_scenes), "validation": part(split.validation_scenes),
        },
        "validation": trained.validation,
        "training": {
            **cfg,
            "wall_s": round(trained.wall_s, 2),
            "step_s": round(trained.step_s, 2),
            "s_per_epoch_per_10k_labels": round(trained.s_per_epoch_per_10k_labels, 3),
            "torch": torch.__version__,
        },
        "network": {
            "architecture": model.describe(),
            "parameters": sum(p.numel() for p in model.parameters()),
            "macs_per_candidate": count_macs(model),
        },
        "history": trained.history,
    }


def description(summary: dict[str, Any]) -> str:
    """The manifest's one-paragraph description."""
    lab, split, val = summary["labels"], summary["split"], summary["validation"]
    t, net = summary["training"], summary["network"]
    folders = ", ".join(f"{d['folder']} (seed {d.get('seed', '?')})" for d in summary["data"])
    top = val["top1"]
    return (
        f"P(held) of a PlanGrasps candidate executed in physics (PROTOCOLS §2) from its "
        f"{FEATURE_SPEC} features (float32 [N, {D}]: a 3×12×12×6 occupancy grid in the grasp "
        f"frame and {len(SCALARS)} scalar terms, standardised inside the module); output "
        f"[N, 1] in [0, 1]. Data: {lab['labels']} labels ({lab['positives']} held) from "
        f"{split['train']['scenes'] + split['validation']['scenes']} training-object scenes in "
        f"{folders}. Split by object: {len(split['validation_objects'])} of {split['objects']} "
        f"objects held out (seed {split['seed']}); {split['train']['scenes']} scenes "
        f"({split['train']['labels']} labels) train, {split['validation']['scenes']} scenes "
        f"({split['validation']['labels']} labels) validate, no training scene holds a "
        f"validation object. Network: {net['architecture']}; {net['parameters']} parameters, "
        f"{net['macs_per_candidate']} multiply-adds per candidate; BCE, AdamW, "
        f"{t['epochs']} epochs, seed {t['seed']}, {t['wall_s']} s. Validation: loss "
        f"{val['loss']}, AUC {val['auc']} (analytic pre-score {val['auc_analytic_prescore']}); "
        f"held rate of the first choice per scene over {top['scenes']} scenes: learned "
        f"{top['learned']}, analytic order {top['analytic']}, random {top['random']} "
        f"(best possible {top['oracle']})."
    )


def manifest_text(name: str, summary: dict[str, Any]) -> str:
    """``NAME.toml``: what the server reads (unknown fields are ignored)."""

    def string(s: str) -> str:  # a TOML basic string (JSON's escapes are TOML's)
        return json.dumps(s, ensure_ascii=False)

    return (
        f"name = {string(name)}\n"
        f'kind = "{KIND}"\n'
        f"file = {string(name + '.pt')}\n"
        f"input_dim = {D}\n"
        "output_dim = 1\n"
        f"feature_spec = {string(FEATURE_SPEC)}\n"
        f"description = {string(description(summary))}\n"
    )


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _max_diff(module: Any, model: GraspQualityNet, batch: torch.Tensor) -> float:
    with torch.inference_mode():
        return float((module(batch) - model(batch)).abs().max())


def export(trained: Trained, labels: LabelSet, out: Path, *, name: str = "grasp_quality",
           tolerance: float = 1e-6) -> dict[str, Any]:
    """Write ``NAME.pt``, ``NAME.toml`` and ``NAME.summary.json`` into ``out``; returns the
    summary. The TorchScript module is checked against the eager model on a batch of the data
    and of random features (max abs difference <= ``tolerance``), before and after saving."""
    model = trained.model.eval()
    rng = np.random.default_rng(0)
    real = labels.features[rng.permutation(labels.rows)[:192]]
    noise = np.concatenate([(rng.random((64, GRID_SIZE)) < 0.5).astype(np.float32),
                            rng.normal(size=(64, len(SCALARS))).astype(np.float32)], axis=1)
    batch = torch.from_numpy(np.concatenate([real, noise]).astype(np.float32))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # torch flags jit as deprecated
        scripted: Any = torch.jit.script(model)
        diff = _max_diff(scripted, model, batch)
        if not diff <= tolerance:
            raise RuntimeError(f"TorchScript differs from the eager model by {diff:g}")
        out.mkdir(parents=True, exist_ok=True)
        pt = out / f"{name}.pt"
        tmp = pt.with_name(f"{pt.name}.{os.getpid()}.tmp")
        scripted.save(str(tmp))
        loaded: Any = torch.jit.load(str(tmp))
        reloaded = _max_diff(loaded, model, batch)
    if not reloaded <= tolerance:
        tmp.unlink()
        raise RuntimeError(f"the saved TorchScript differs from the eager model by {reloaded:g}")
    with torch.inference_mode():
        probabilities = loaded(batch)
    if tuple(probabilities.shape) != (len(batch), 1):
        tmp.unlink()
        raise RuntimeError(f"TorchScript output of shape {tuple(probabilities.shape)}")
    summary = summarise(labels, trained, name=name)
    summary["export"] = {"file": pt.name, "checked_rows": len(batch),
                         "max_abs_diff": diff, "max_abs_diff_saved": reloaded}
    os.replace(tmp, pt)
    _write_text(out / f"{name}.summary.json", json.dumps(summary, indent=2) + "\n")
    _write_text(out / f"{name}.toml", manifest_text(name, summary))
    return summary


# -- command line -------------------------------------------------------------------------------


def _progress(message: str) -> None:
    print(f"[graspd-grasp-model] {message}", file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m graspd.train grasp-model ...``."""
    defaults = TrainConfig()
    parser = argparse.ArgumentParser(
        prog="python -m graspd.train grasp-model",
        description="Train a grasp-quality model on feature files, split by object, and "
        "export it (TorchScript, manifest, summary).")
    parser.add_argument("--data", type=Path, nargs="+", required=True,
                        help="grasp-data folders with feature files")
    parser.add_argument("--out", type=Path, default=Path("models"))
    parser.add_argument("--name", default="grasp_quality")
    parser.add_argument("--epochs", type=int, default=defaults.epochs)
    parser.add_argument("--batch-size", type=int, default=defaults.batch_size)
    parser.add_argument("--lr", type=float, default=defaults.lr)
    parser.add_argument("--weight-decay", type=float, default=defaults.weight_decay)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    parser.add_argument("--split-seed", type=int, default=defaults.split_seed)
    parser.add_argument("--validation-fraction", type=float,
                        default=defaults.validation_fraction,
                        help="of the object names, held out (default %(default)s)")
    parser.add_argument("--threads", type=int, default=defaults.threads)
    parser.add_argument("--no-flip", action="store_true",
                        help="no half-turn augmentation")
    parser.add_argument("--tensorboard", type=Path, default=None,
                        help="TensorBoard log folder (e.g. runs/grasp_model/tb)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    try:
        config = TrainConfig(
            epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
            weight_decay=args.weight_decay, seed=args.seed, threads=args.threads,
            flip=not args.no_flip, validation_fraction=args.validation_fraction,
            split_seed=args.split_seed)
        labels = load_label_set(args.data)
        _progress(f"{labels.rows} labels ({int(labels.held.sum())} held) in "
                  f"{len(labels.scenes)} scenes")
        trained = train(labels, config, progress=not args.no_progress,
                        tensorboard=args.tensorboard, log=_progress)
        summary = export(trained, labels, args.out, name=args.name)
    except (FileNotFoundError, ValueError) as error:
        parser.error(str(error))
    val = summary["validation"]
    print(json.dumps({"model": str(args.out / f"{args.name}.pt"), "auc": val["auc"],
                      "loss": val["loss"], "top1": {k: val["top1"][k] for k in
                                                    ("scenes", "learned", "analytic",
                                                     "random", "oracle")},
                      "parameters": summary["network"]["parameters"],
                      "macs_per_candidate": summary["network"]["macs_per_candidate"],
                      "wall_s": summary["training"]["wall_s"]}))
    return 0
