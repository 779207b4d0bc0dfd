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
    origin = root * constant_like(root, [1.0, 1.0, 0.0])                         # one product, not a stack
    if skeleton.heading_joints is None:
        return origin, lib.zeros_like(origin[..., 2])
    left, right = skeleton.heading_joints
    across = pose[..., left, :] - pose[..., right, :]
    # forward = across x (0, 0, 1) = (across_y, -across_x, 0)
    yaw = lib.arctan2(-across[..., 0], across[..., 1]) if lib is np else \
        lib.atan2(-across[..., 0], across[..., 1])
    return origin, yaw


def constant_like(like, values):
    """Return ``values`` as an array or tensor of ``like``'s dtype (and device), at least 1-D.

    In a traced graph it is a constant; 0-dim tensor constants would cost a scalar conversion at
    every operation that uses them.
    """
    if _is_torch(like):
        import torch
        constant = torch.tensor(values, dtype=like.dtype, device=like.device)
        return constant.reshape(1) if constant.ndim == 0 else constant
    return np.atleast_1d(np.asarray(values, dtype=like.dtype))


def cos_sin(angle):
    """Return (..., 2): cos and sin of ``angle`` (...) torch tensor, in one cosine (sin a = cos(a - pi/2))."""
    import torch
    return torch.cos(angle[..., None] - constant_like(angle, [0.0, np.pi / 2]))


def _rotate_z(points, yaw):
    """Rotate points (..., T, J, 3) about z by yaw (...), whose dimensions are points' leading ones.

    Torch: one matrix product with the (..., 3, 3) rotation built from one cosine, since the
    predictor's traced graph runs this twice per horizon and pays per operation.
    """
    if not _is_torch(points):
        cos, sin = np.cos(yaw)[..., None, None], np.sin(yaw)[..., None, None]
        x, y = points[..., 0], points[..., 1]
        return np.stack([cos * x - sin * y, sin * x + cos * y, points[..., 2]], -1)
    return rotate_rows(points, z_rotation(yaw))


def z_rotation(yaw):
    """Return (..., 3, 3) rotations R of torch ``yaw`` (...): p @ R turns row vectors p by yaw about z.

    Built from one cosine and one matrix product; R's transpose turns by -yaw.
    """
    import torch
    cs = cos_sin(yaw)                                                                   # (..., 2)
    # row vectors: p @ [[c, s, 0], [-s, c, 0], [0, 0, 1]] = (c x - s y, s x + c y, z)
    basis = constant_like(yaw, [[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
                            [0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    return (torch.matmul(cs, basis) + constant_like(yaw, [0.0] * 8 + [1.0])).unflatten(-1, (3, 3))


def rotate_rows(points, rotation):
    """Return torch points (..., T, J, 3) times rotations (..., 3, 3) of their leading dimensions."""
    import torch
    return torch.matmul(points.flatten(-3, -2), rotation).view_as(points)


def to_local(positions, origin, yaw):
    """World (..., T, J, 3) -> heading frame given origin (..., 3) and yaw (...)."""
    return _rotate_z(positions - origin[..., None, None, :], -yaw)


def to_world(local, origin, yaw):
    """Heading frame (..., T, J, 3) -> world; the exact inverse of :func:`to_local`."""
    return _rotate_z(local, yaw) + origin[..., None, None, :]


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
