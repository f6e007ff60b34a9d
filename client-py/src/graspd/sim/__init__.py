"""Simulation of grasping in PyBullet: scenes, a simulated RealSense D435, grasp trials.

- :mod:`graspd.sim.objects` — the protocol's object sets (``random_urdfs``, hard, named);
- :mod:`graspd.sim.scene` — a table and objects in a physics client of their own, arranged in
  our ``drop`` style or the field's ``pile`` and ``packed`` (:class:`SceneStyle`);
- :mod:`graspd.sim.camera` — the D435 depth model over TinyRenderer (with the field's optional
  per-frame depth-scale factor);
- :mod:`graspd.sim.frames` — frames to and from ``.npz`` (and a command line);
- :mod:`graspd.sim.hand` and :mod:`graspd.sim.trial` — a free-floating Franka Hand and the
  grasp-trial procedure of PROTOCOLS §2.

Needs ``pybullet`` (the ``sim`` extra).
"""

from graspd.sim.camera import (
    D435,
    D435Options,
    DepthFrame,
    Intrinsics,
    SimulatedD435,
    depth_scale_factor,
    look_at,
    sample_camera_pose,
)
from graspd.sim.objects import (
    ObjectSet,
    ObjectSpec,
    hard_set,
    named_set,
    object_specs,
    random_urdfs,
)
from graspd.sim.scene import (
    TABLE_TOP_Z,
    Physics,
    Scene,
    SceneObject,
    SceneStyle,
    make_scene,
    release_pile,
)

__all__ = [
    "D435",
    "TABLE_TOP_Z",
    "D435Options",
    "DepthFrame",
    "Intrinsics",
    "ObjectSet",
    "ObjectSpec",
    "Physics",
    "Scene",
    "SceneObject",
    "SceneStyle",
    "SimulatedD435",
    "depth_scale_factor",
    "hard_set",
    "look_at",
    "make_scene",
    "named_set",
    "object_specs",
    "random_urdfs",
    "release_pile",
    "sample_camera_pose",
]
