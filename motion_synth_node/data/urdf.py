"""A minimal URDF kinematic tree and vectorised forward kinematics (numpy, ROS-free).

Enough URDF for articulated mocap characters: links, and fixed / revolute /
continuous / spherical joints with ``origin xyz rpy`` and ``axis``. Link
frames follow URDF (and pybullet): a child's frame is its parent's frame,
times the joint origin, times the joint motion.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from motion_synth_node.errors import MotionDataError

#: number of values a joint of each type takes in a DeepMimic frame
JOINT_DOFS = {'fixed': 0, 'revolute': 1, 'continuous': 1, 'spherical': 4}


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint; ``origin_xyz`` (3,) and ``origin_rot`` (3, 3) already scaled/converted."""

    name: str
    type: str
    parent: str
    child: str
    origin_xyz: np.ndarray
    origin_rot: np.ndarray
    axis: np.ndarray


@dataclass(frozen=True)
class UrdfModel:
    """Links in file order (the first is the base) and joints in file order."""

    links: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]

    @classmethod
    def load(cls, path: str | Path, scale: float = 1.0) -> UrdfModel:
        """Parse ``path``; lengths are multiplied by ``scale`` (pybullet's globalScaling)."""
        path = Path(path)
        try:
            # pybullet_data's humanoid.urdf ends in a NUL byte, which XML parsers reject
            root = ET.fromstring(path.read_bytes().rstrip(b'\x00 \t\r\n'))
        except (OSError, ET.ParseError) as error:
            raise MotionDataError(f'{path}: cannot read URDF: {error}') from None
        links = tuple(link.get('name') for link in root.findall('link'))
        joints = []
        for element in root.findall('joint'):
            name, kind = element.get('name'), element.get('type')
            if kind not in JOINT_DOFS:
                raise MotionDataError(f'{path}: joint {name!r} has unsupported type {kind!r}')
            origin = element.find('origin')
            xyz = _floats(origin.get('xyz', '0 0 0') if origin is not None else '0 0 0', path, name)
            rpy = _floats(origin.get('rpy', '0 0 0') if origin is not None else '0 0 0', path, name)
            axis_element = element.find('axis')
            axis_text = axis_element.get('xyz', '1 0 0') if axis_element is not None else '1 0 0'
            axis = _floats(axis_text, path, name)
            joints.append(UrdfJoint(
                name=name, type=kind,
                parent=element.find('parent').get('link'), child=element.find('child').get('link'),
                origin_xyz=xyz * scale,
                # URDF rpy: fixed-axis roll about x, then pitch about y, then yaw about z
                origin_rot=Rotation.from_euler('xyz', rpy).as_matrix(),
                axis=axis / np.linalg.norm(axis)))
        model = cls(links=links, joints=tuple(joints))
        model._check(path)
        return model

    def _check(self, path):
        known = set(self.links[:1])
        for joint in self.joints:
            if joint.parent not in known:
                raise MotionDataError(f'{path}: joint {joint.name!r} comes before its parent link '
                                      f'{joint.parent!r}; joints must be listed root first')
            known.add(joint.child)
        if known != set(self.links):
            unreached = sorted(set(self.links) - known)
            raise MotionDataError(f'{path}: links not reached from the base: {unreached}')

    @property
    def base(self) -> str:
        """Name of the base link (the tree's root)."""
        return self.links[0]

    @property
    def moving_joints(self) -> tuple[UrdfJoint, ...]:
        """Joints that take values (not fixed), in file order."""
        return tuple(joint for joint in self.joints if JOINT_DOFS[joint.type] > 0)

    def forward_kinematics(self, base_position: np.ndarray, base_rotation: np.ndarray,
                           joint_rotations: dict[str, np.ndarray]) -> dict[str, tuple]:
        """Return link name -> (position (T, 3), rotation (T, 3, 3)) of every link frame.

        Args:
            base_position: (T, 3) base link origin in the world.
            base_rotation: (T, 3, 3) base link orientation.
            joint_rotations: moving joint name -> (T, 3, 3) joint motion (missing joints stay at zero).

        """
        frames = {self.base: (np.asarray(base_position, dtype=np.float64),
                              np.asarray(base_rotation, dtype=np.float64))}
        for joint in self.joints:
            parent_position, parent_rotation = frames[joint.parent]
            position = parent_position + parent_rotation @ joint.origin_xyz
            rotation = parent_rotation @ joint.origin_rot
            if joint.name in joint_rotations:
                rotation = rotation @ joint_rotations[joint.name]
            frames[joint.child] = (position, rotation)
        return frames


def _floats(text, path, name):
    try:
        values = np.array([float(v) for v in text.split()], dtype=np.float64)
    except ValueError:
        values = np.zeros(0)
    if values.shape != (3,):
        raise MotionDataError(f'{path}: joint {name!r}: expected 3 numbers, got {text!r}')
    return values
