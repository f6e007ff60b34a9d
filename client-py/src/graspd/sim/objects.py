"""The object sets of the grasp-success protocol: ``random_urdfs``, the hard set, the named set.

An :class:`ObjectSpec` says what to build; :mod:`graspd.sim.scene` builds it in a physics client.
Three sets (PROTOCOLS §2):

- ``random_urdfs``: ``pybullet_data/random_urdfs/NNN/NNN.urdf``, chosen by an index range such
  as ``"700-999"`` (tune on 000–699, validate on 700–999);
- the *hard set*: primitives generated from a seed — boxes 1–7.5 cm across, standing and lying
  cylinders, spheres, thin plates 3–10 mm thick and rings (tori built from capsules), with sizes
  near the Franka Hand's 8 cm opening;
- the *named set*: ``pybullet_data``'s duck, teddy, mug, soccer ball (scaled to 7 cm), lego brick
  and jenga block.

Beside the protocol's sets, :func:`cups` generates open thin-walled containers (cups, and mugs
with a handle) from a seed: shapes for training, which the protocol's hard set has none of.
"""

from __future__ import annotations

import enum
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "HARD_KINDS",
    "ObjectSet",
    "ObjectSpec",
    "Placement",
    "Primitive",
    "PrimitiveKind",
    "cups",
    "data_path",
    "hard_set",
    "named_set",
    "object_specs",
    "parse_index_range",
    "random_urdfs",
]


def data_path() -> Path:
    """Folder of ``pybullet_data`` (URDFs and meshes shipped with PyBullet)."""
    import pybullet_data

    return Path(pybullet_data.getDataPath())


class ObjectSet(enum.StrEnum):
    """Which of the protocol's object sets an object comes from."""

    RANDOM_URDFS = "random_urdfs"
    HARD = "hard"
    NAMED = "named"
    CUPS = "cups"


class PrimitiveKind(enum.StrEnum):
    """Generated shapes: the hard set's (:data:`HARD_KINDS`) and :func:`cups`'."""

    BOX = "box"
    CYLINDER = "cylinder"
    SPHERE = "sphere"
    PLATE = "plate"
    RING = "ring"
    CUP = "cup"


HARD_KINDS = (PrimitiveKind.BOX, PrimitiveKind.CYLINDER, PrimitiveKind.SPHERE,
              PrimitiveKind.PLATE, PrimitiveKind.RING)
"""The hard set's kinds, in the order :func:`hard_set` takes them in turn."""


class Placement(enum.StrEnum):
    """How an object is oriented when dropped.

    ``RANDOM``: uniformly random rotation. ``UPRIGHT``: the spec's rest orientation, then a
    random turn about the vertical.
    """

    RANDOM = "random"
    UPRIGHT = "upright"


@dataclass(frozen=True)
class Primitive:
    """A generated shape, centred at its own origin.

    ``size`` is the box's full extents (x, y, z) for boxes and plates; (radius, length, 0) for
    cylinders (axis along z); (radius, 0, 0) for spheres; (ring radius to the tube's centre line,
    tube radius, 0) for rings (in the x-y plane); (outer radius, height, wall thickness) for cups
    (axis along z, open at the top, the bottom as thick as the wall). ``handle``: a cup's handle,
    a half ring on its +x side.
    """

    kind: PrimitiveKind
    size: tuple[float, float, float]
    handle: bool = False


@dataclass(frozen=True)
class ObjectSpec:
    """What to drop into a scene: a URDF or a primitive, and how to orient it.

    ``rest_rpy`` (roll, pitch, yaw in radians) is the orientation used with
    :attr:`Placement.UPRIGHT` before the random turn about the vertical.
    """

    name: str
    object_set: ObjectSet
    urdf: Path | None = None
    primitive: Primitive | None = None
    global_scaling: float = 1.0
    placement: Placement = Placement.RANDOM
    rest_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


_RANGE = re.compile(r"^\s*(\d+)\s*(?:-\s*(\d+))?\s*$")


def parse_index_range(text: str) -> list[int]:
    """Indices of a range such as ``"700-999"`` (inclusive), ``"5"`` or ``"0-9,20-29"``."""
    indices: list[int] = []
    for part in text.split(","):
        match = _RANGE.match(part)
        if match is None:
            raise ValueError(f"objects: cannot read index range {part!r} (expected e.g. '700-999')")
        first = int(match.group(1))
        last = int(match.group(2)) if match.group(2) is not None else first
        if last < first:
            raise ValueError(f"objects: empty index range {part!r}")
        indices.extend(range(first, last + 1))
    return indices


def random_urdfs(indices: str | Sequence[int]) -> list[ObjectSpec]:
    """Specs of ``pybullet_data/random_urdfs`` objects, e.g. ``random_urdfs("700-999")``."""
    chosen = parse_index_range(indices) if isinstance(indices, str) else list(indices)
    root = data_path() / "random_urdfs"
    specs = []
    for i in chosen:
        if not 0 <= i <= 999:
            raise ValueError(f"objects: random_urdfs index {i} is outside 0-999")
        specs.append(
            ObjectSpec(
                name=f"random_urdfs/{i:03d}",
                object_set=ObjectSet.RANDOM_URDFS,
                urdf=root / f"{i:03d}" / f"{i:03d}.urdf",
            )
        )
    return specs


def named_set() -> list[ObjectSpec]:
    """The named ``pybullet_data`` meshes: duck, teddy, mug, soccer ball (7 cm), lego, jenga."""
    root = data_path()
    upright = Placement.UPRIGHT
    return [
        ObjectSpec("duck", ObjectSet.NAMED, urdf=root / "duck_vhacd.urdf", placement=upright,
                   rest_rpy=(np.pi / 2, 0.0, 0.0)),
        ObjectSpec("teddy", ObjectSet.NAMED, urdf=root / "teddy_vhacd.urdf", placement=upright),
        ObjectSpec("mug", ObjectSet.NAMED, urdf=root / "objects" / "mug.urdf", placement=upright),
        ObjectSpec("soccerball", ObjectSet.NAMED, urdf=root / "soccerball.urdf",
                   global_scaling=0.07),
        ObjectSpec("lego", ObjectSet.NAMED, urdf=root / "lego" / "lego.urdf"),
        ObjectSpec("jenga", ObjectSet.NAMED, urdf=root / "jenga" / "jenga.urdf",
                   placement=upright),
    ]


def _hard_object(rng: np.random.Generator, index: int) -> ObjectSpec:
    kind = HARD_KINDS[index % len(HARD_KINDS)]
    upright = Placement.UPRIGHT
    name = f"hard/{index:03d}-{kind.value}"
    if kind is PrimitiveKind.BOX:
        size = tuple(float(s) for s in rng.uniform(0.01, 0.075, size=3))
        prim = Primitive(kind, (size[0], size[1], size[2]))
        return ObjectSpec(name, ObjectSet.HARD, primitive=prim)
    if kind is PrimitiveKind.CYLINDER:
        radius = float(rng.uniform(0.01, 0.0375))
        length = float(rng.uniform(0.03, 0.12))
        lying = bool(rng.integers(2))
        rpy = (np.pi / 2, 0.0, 0.0) if lying else (0.0, 0.0, 0.0)
        name += "-lying" if lying else "-standing"
        prim = Primitive(kind, (radius, length, 0.0))
        return ObjectSpec(name, ObjectSet.HARD, primitive=prim, placement=upright, rest_rpy=rpy)
    if kind is PrimitiveKind.SPHERE:
        prim = Primitive(kind, (float(rng.uniform(0.015, 0.0375)), 0.0, 0.0))
        return ObjectSpec(name, ObjectSet.HARD, primitive=prim)
    if kind is PrimitiveKind.PLATE:
        side = rng.uniform(0.04, 0.1, size=2)
        thickness = float(rng.uniform(0.003, 0.010))
        prim = Primitive(kind, (float(side[0]), float(side[1]), thickness))
        return ObjectSpec(name, ObjectSet.HARD, primitive=prim, placement=upright)
    ring_radius = float(rng.uniform(0.02, 0.035))
    tube_radius = float(rng.uniform(0.004, min(0.012, 0.5 * ring_radius)))
    prim = Primitive(kind, (ring_radius, tube_radius, 0.0))
    return ObjectSpec(name, ObjectSet.HARD, primitive=prim, placement=upright)


def hard_set(*, seed: int = 0, count: int = 100) -> list[ObjectSpec]:
    """``count`` generated primitives (kinds in turn: box, cylinder, sphere, plate, ring)."""
    rng = np.random.default_rng(seed)
    return [_hard_object(rng, i) for i in range(count)]


def _cup(rng: np.random.Generator, index: int) -> ObjectSpec:
    radius = float(rng.uniform(0.025, 0.05))
    height = float(rng.uniform(0.05, 0.12))
    wall = float(rng.uniform(0.003, 0.008))
    handle = bool(rng.integers(2))
    lying = rng.random() < 0.25
    name = f"cups/{index:03d}-{'mug' if handle else 'cup'}" + ("-lying" if lying else "")
    rpy = (np.pi / 2, 0.0, 0.0) if lying else (0.0, 0.0, 0.0)
    return ObjectSpec(name, ObjectSet.CUPS, primitive=Primitive(PrimitiveKind.CUP,
                                                                (radius, height, wall), handle),
                      placement=Placement.UPRIGHT, rest_rpy=rpy)


def cups(*, seed: int = 0, count: int = 100) -> list[ObjectSpec]:
    """``count`` open containers: outer radius 2.5–5 cm, 5–12 cm tall, walls 3–8 mm, half of
    them mugs with a handle, a quarter lying on their side, the others upright."""
    rng = np.random.default_rng(seed)
    return [_cup(rng, i) for i in range(count)]


def object_specs(objects: str, *, seed: int = 0, hard_count: int = 100) -> list[ObjectSpec]:
    """Specs named on a command line: an index range of ``random_urdfs`` (``"700-999"``),
    ``"hard"``, ``"named"``, ``"cups"`` (``hard_count`` of them), or several joined by ``+``
    (``"700-999+hard"``)."""
    specs: list[ObjectSpec] = []
    for part in objects.split("+"):
        part = part.strip()
        if part == ObjectSet.HARD:
            specs.extend(hard_set(seed=seed, count=hard_count))
        elif part == ObjectSet.CUPS:
            specs.extend(cups(seed=seed, count=hard_count))
        elif part == ObjectSet.NAMED:
            specs.extend(named_set())
        else:
            specs.extend(random_urdfs(part))
    return specs
