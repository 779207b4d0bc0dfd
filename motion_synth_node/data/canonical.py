"""Heading frames: remove (and restore) global displacement and rotation (the paper's III-B).

Every function takes numpy arrays or torch tensors and returns the same type,
with any leading batch dimensions; the torch path is differentiable. The
heading frame of a pose sits on the ground under the root (z = 0) with x along
the body's forward direction, z up; height above the ground is kept.
"""
from __future__ import annotations

import numpy as np

from motion_synth_node.skeleton import Skeleton


def _is_torch(value) -> bool:
    return type(value).__module__.startswith('torch')


def _lib(value):
    if _is_torch(value):
        import torch
        return torch
    return np


def heading_frame(pose, skeleton: Skeleton):
    """Return the heading frame of poses (..., J, 3): origin (..., 3) and yaw (...) radians.

    origin is the root's (x, y) with z = 0. yaw is the heading about z:
    forward = cross(left - right, up) of ``skeleton.heading_joints``
    projected on the ground; 0 when the skeleton has no heading joints.
    """
    lib = _lib(pose)
    root = pose[..., 0, :]
    zero = root[..., 2] * 0
    origin = lib.stack([root[..., 0], root[..., 1], zero], -1)
    if skeleton.heading_joints is None:
        return origin, zero
    left, right = skeleton.heading_joints
    across = pose[..., left, :] - pose[..., right, :]
    # forward = across x (0, 0, 1) = (across_y, -across_x, 0)
    yaw = lib.arctan2(-across[..., 0], across[..., 1]) if lib is np else \
        lib.atan2(-across[..., 0], across[..., 1])
    return origin, yaw


def _rotate_z(points, yaw):
    """Rotate points (..., 3) about z by yaw (broadcast to points[..., 0])."""
    lib = _lib(points)
    cos, sin = lib.cos(yaw), lib.sin(yaw)
    x, y = points[..., 0], points[..., 1]
    return lib.stack([cos * x - sin * y, sin * x + cos * y, points[..., 2]], -1)


def to_local(positions, origin, yaw):
    """World (..., T, J, 3) -> heading frame given origin (..., 3) and yaw (...)."""
    return _rotate_z(positions - origin[..., None, None, :], -yaw[..., None, None])


def to_world(local, origin, yaw):
    """Heading frame (..., T, J, 3) -> world; the exact inverse of :func:`to_local`."""
    return _rotate_z(local, yaw[..., None, None]) + origin[..., None, None, :]


def canonicalize(positions, ref_index: int, skeleton: Skeleton):
    """Express windows (..., T, J, 3) in the heading frame of frame ``ref_index``.

    Returns (local (..., T, J, 3), origin (..., 3), yaw (...));
    ``to_world(local, origin, yaw)`` restores ``positions``. Windows are
    canonicalised on their last seed frame.
    """
    origin, yaw = heading_frame(positions[..., ref_index, :, :], skeleton)
    return to_local(positions, origin, yaw), origin, yaw


def mirror(positions, skeleton: Skeleton):
    """Mirror poses (..., J, 3) left/right: swap the mirror pairs and reflect y.

    In a heading frame (x forward, y left) a mirrored pose keeps its heading;
    mirroring twice is the identity.
    """
    lib = _lib(positions)
    permutation = skeleton.mirror_permutation()
    if lib is np:
        flip = np.array([1.0, -1.0, 1.0], dtype=positions.dtype)
    else:
        flip = lib.tensor([1.0, -1.0, 1.0], dtype=positions.dtype, device=positions.device)
        permutation = lib.as_tensor(permutation, device=positions.device)
    return positions[..., permutation, :] * flip
