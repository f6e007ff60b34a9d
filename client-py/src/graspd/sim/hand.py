"""A free-floating Franka Hand in PyBullet, built from ``franka_panda/panda.urdf``.

The hand-only URDF is generated at run time from panda.urdf's ``panda_hand``,
``panda_leftfinger`` and ``panda_rightfinger`` links and finger joints (meshes from
``pybullet_data``): the hand is the base, moved by a fixed constraint to a target pose; the fingers
are the real prismatic joints (0–4 cm each), driven with a force limit (the grip force) and coupled
by a gear constraint, since PyBullet ignores the URDF's ``mimic``.

Hand frame (``panda_hand``): z along the fingers, the fingers open along ±y, x = y × z. The finger
joints sit 58.4 mm along z; the finger pads span 35–54 mm beyond that, so their centre, the TCP,
is ~0.1034 m along z (Franka's own TCP offset, :data:`HAND_TCP_Z`).

The server returns each grasp's TCP pose (``tcp_in_world``: z = approach, y = closing axis,
x = y × z), the pose a robot cell sends and the hand the planner checked for collisions; the hand
frame has the same axes and sits :data:`HAND_TCP_Z` behind it (:func:`world_from_hand_of_tcp`).
graspd's grasp frame (origin between the fingertip contacts, x = approach, y = closing axis,
z = x × y) maps to the hand frame by :func:`grasp_from_hand` (hand z = grasp x, hand y = grasp y,
hand x = −grasp z) with the pads centred on the contacts; :func:`tcp_of_grasp` gives that TCP.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pybullet as p

from graspd.sim._geometry import matrix_from_position_quaternion, position_quaternion_from_matrix
from graspd.sim.objects import data_path

__all__ = [
    "FINGER_JOINTS",
    "HAND_TCP_Z",
    "MAX_WIDTH",
    "FrankaHand",
    "grasp_from_hand",
    "hand_urdf",
    "tcp_of_grasp",
    "world_from_hand_of_grasp",
    "world_from_hand_of_tcp",
]

FloatArray = npt.NDArray[np.float64]

HAND_TCP_Z = 0.1034
"""Distance (m) from the hand frame's origin to the centre of the finger pads, along z."""
MAX_WIDTH = 0.08
"""Largest opening between the fingers (m): two joints of 0–0.04 m."""
FINGER_JOINTS = (0, 1)
"""Joint indices of the left and right finger in the hand-only URDF."""

_HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
_FINGER_JOINT_NAMES = ("panda_finger_joint1", "panda_finger_joint2")


def grasp_from_hand() -> FloatArray:
    """4×4 pose of the hand frame (``panda_hand``) in graspd's grasp frame."""
    m = np.eye(4)
    m[:3, 0] = [0.0, 0.0, -1.0]  # hand x = −grasp z
    m[:3, 1] = [0.0, 1.0, 0.0]  # hand y = grasp y (closing axis)
    m[:3, 2] = [1.0, 0.0, 0.0]  # hand z = grasp x (approach)
    m[:3, 3] = [-HAND_TCP_Z, 0.0, 0.0]
    return m


def world_from_hand_of_grasp(world_from_grasp: npt.ArrayLike) -> FloatArray:
    """Where the hand frame goes for a grasp given in the world frame, pads on the contacts."""
    return np.asarray(world_from_grasp, dtype=np.float64) @ grasp_from_hand()


def world_from_hand_of_tcp(world_from_tcp: npt.ArrayLike) -> FloatArray:
    """Where the hand frame goes for a TCP pose (the server's ``tcp_in_world``)."""
    tcp_from_hand = np.eye(4)
    tcp_from_hand[2, 3] = -HAND_TCP_Z
    return np.asarray(world_from_tcp, dtype=np.float64) @ tcp_from_hand


def tcp_of_grasp(world_from_grasp: npt.ArrayLike) -> FloatArray:
    """The TCP pose that centres the finger pads on a grasp frame's contacts."""
    hand_from_tcp = np.eye(4)
    hand_from_tcp[2, 3] = HAND_TCP_Z
    return world_from_hand_of_grasp(world_from_grasp) @ hand_from_tcp


def hand_urdf(*, finger_friction: float = 0.5, directory: str | Path | None = None) -> Path:
    """Write (once) the hand-only URDF and return its path.

    The links and finger joints are copied from ``franka_panda/panda.urdf`` with absolute mesh
    paths, the ``mimic`` tag dropped and the fingers' lateral friction set to
    ``finger_friction``.
    """
    panda = data_path() / "franka_panda" / "panda.urdf"
    root = ET.parse(panda).getroot()
    robot = ET.Element("robot", name="franka_hand")
    for link in root.findall("link"):
        if link.get("name") in _HAND_LINKS:
            for mesh in link.iter("mesh"):
                name = mesh.get("filename", "").replace("package://", "")
                mesh.set("filename", str(panda.parent / name))
            for friction in link.iter("lateral_friction"):
                friction.set("value", repr(finger_friction))
            robot.append(link)
    for joint in root.findall("joint"):
        if joint.get("name") in _FINGER_JOINT_NAMES:
            for mimic in joint.findall("mimic"):
                joint.remove(mimic)
            robot.append(joint)
    text = ET.tostring(robot, encoding="unicode")
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    default = Path(tempfile.gettempdir()) / "graspd-sim"
    folder = Path(directory) if directory is not None else default
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"franka_hand-{digest}.urdf"
    if not path.exists():
        partial = folder / f".{path.name}.{os.getpid()}"
        partial.write_text(text)
        partial.replace(path)
    return path


class FrankaHand:
    """The hand in a physics client, following a target pose through a fixed constraint.

    ``max_force`` (N) bounds the constraint, so an obstacle can stop the hand.
    """

    def __init__(self, client_id: int, world_from_hand: npt.ArrayLike, *,
                 width: float = MAX_WIDTH, finger_friction: float = 0.5,
                 grip_force: float = 20.0, max_force: float = 100.0) -> None:
        self.client_id = client_id
        self.grip_force = grip_force
        self.max_force = max_force
        cid = client_id
        position, quaternion = position_quaternion_from_matrix(world_from_hand)
        self.body_id: int = p.loadURDF(str(hand_urdf(finger_friction=finger_friction)),
                                       position, quaternion, physicsClientId=cid)
        info = p.getDynamicsInfo(self.body_id, -1, physicsClientId=cid)
        self._com_from_hand = np.linalg.inv(matrix_from_position_quaternion(info[3], info[4]))
        com_position, com_quaternion = position_quaternion_from_matrix(self._com_from_hand)
        self._target = np.asarray(world_from_hand, dtype=np.float64)
        self.constraint_id: int = p.createConstraint(
            self.body_id, -1, -1, -1, p.JOINT_FIXED, [0.0, 0.0, 0.0],
            parentFramePosition=com_position, childFramePosition=position,
            parentFrameOrientation=com_quaternion, childFrameOrientation=quaternion,
            physicsClientId=cid)
        p.changeConstraint(self.constraint_id, maxForce=max_force, physicsClientId=cid)
        left, right = FINGER_JOINTS
        self.gear_id: int = p.createConstraint(
            self.body_id, left, self.body_id, right, p.JOINT_GEAR, [1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)
        p.changeConstraint(self.gear_id, gearRatio=-1, erp=0.1, maxForce=50,
                           physicsClientId=cid)
        self.set_width(width, teleport=True)

    @property
    def link_ids(self) -> tuple[int, int, int]:
        """Link indices of the palm (−1) and the two fingers."""
        return (-1, *FINGER_JOINTS)

    def world_from_hand(self) -> FloatArray:
        """Current 4×4 pose of the hand frame."""
        position, quaternion = p.getBasePositionAndOrientation(
            self.body_id, physicsClientId=self.client_id)
        return matrix_from_position_quaternion(position, quaternion) @ self._com_from_hand

    def teleport(self, world_from_hand: npt.ArrayLike) -> None:
        """Put the hand at a pose at once (and make it the target)."""
        world_from_com = np.asarray(world_from_hand, dtype=np.float64) @ np.linalg.inv(
            self._com_from_hand)
        position, quaternion = position_quaternion_from_matrix(world_from_com)
        p.resetBasePositionAndOrientation(self.body_id, position, quaternion,
                                          physicsClientId=self.client_id)
        p.resetBaseVelocity(self.body_id, [0.0] * 3, [0.0] * 3, physicsClientId=self.client_id)
        self.set_target(world_from_hand)

    def set_target(self, world_from_hand: npt.ArrayLike) -> None:
        """Where the constraint pulls the hand frame to."""
        self._target = np.asarray(world_from_hand, dtype=np.float64)
        position, quaternion = position_quaternion_from_matrix(self._target)
        p.changeConstraint(self.constraint_id, jointChildPivot=position,
                           jointChildFrameOrientation=quaternion, maxForce=self.max_force,
                           physicsClientId=self.client_id)

    @property
    def target(self) -> FloatArray:
        """The pose the hand is pulled to."""
        return self._target.copy()

    def width(self) -> float:
        """Opening between the fingers (m): the sum of the two joint positions."""
        return float(sum(p.getJointState(self.body_id, j, physicsClientId=self.client_id)[0]
                         for j in FINGER_JOINTS))

    def set_width(self, width: float, *, teleport: bool = False) -> None:
        """Drive the fingers to an opening (m, clipped to 0–8 cm)."""
        half = float(np.clip(width, 0.0, MAX_WIDTH)) / 2.0
        for joint in FINGER_JOINTS:
            if teleport:
                p.resetJointState(self.body_id, joint, half, 0.0, physicsClientId=self.client_id)
            p.setJointMotorControl2(self.body_id, joint, p.POSITION_CONTROL, targetPosition=half,
                                    force=4.0 * self.grip_force, maxVelocity=0.2,
                                    physicsClientId=self.client_id)

    def close(self, *, speed: float = 0.1) -> None:
        """Close both fingers at ``speed`` (m/s each) with at most the grip force."""
        for joint in FINGER_JOINTS:
            p.setJointMotorControl2(self.body_id, joint, p.VELOCITY_CONTROL,
                                    targetVelocity=-speed, force=self.grip_force,
                                    physicsClientId=self.client_id)

    def touches(self, body_id: int, *, links: tuple[int, ...] | None = None) -> bool:
        """Whether the hand (or the given links of it) is in contact with ``body_id``."""
        contacts = p.getContactPoints(self.body_id, body_id, physicsClientId=self.client_id)
        return any(links is None or c[3] in links for c in contacts)

    def remove(self) -> None:
        """Take the hand out of the physics client."""
        p.removeConstraint(self.gear_id, physicsClientId=self.client_id)
        p.removeConstraint(self.constraint_id, physicsClientId=self.client_id)
        p.removeBody(self.body_id, physicsClientId=self.client_id)
