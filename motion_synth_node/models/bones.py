"""Bone geometry on torch tensors: bone vectors, lengths and re-projection onto reference lengths."""
from __future__ import annotations

import torch

from motion_synth_node.skeleton import Skeleton


def _bone_index(skeleton: Skeleton, device) -> tuple[torch.Tensor, torch.Tensor]:
    bones = torch.tensor(skeleton.bones, dtype=torch.long, device=device).reshape(-1, 2)
    return bones[:, 0], bones[:, 1]


def bone_vectors(positions: torch.Tensor, skeleton: Skeleton) -> torch.Tensor:
    """Return child - parent vectors (..., S, 3) of positions (..., J, 3), in ``skeleton.bones`` order."""
    parents, children = _bone_index(skeleton, positions.device)
    return positions[..., children, :] - positions[..., parents, :]


def bone_lengths(positions: torch.Tensor, skeleton: Skeleton) -> torch.Tensor:
    """Return bone lengths (..., S) of positions (..., J, 3)."""
    return bone_vectors(positions, skeleton).norm(dim=-1)


def reproject_bone_lengths(positions: torch.Tensor, lengths: torch.Tensor, skeleton: Skeleton,
                           eps: float = 1e-8) -> torch.Tensor:
    """Rescale every bone, root outwards, to ``lengths`` keeping its direction.

    Args:
        positions: (..., J, 3) poses; the root stays where it is.
        lengths: (..., S) or (S,) target bone lengths in ``skeleton.bones`` order
            (broadcast over the leading dimensions of ``positions``).
        skeleton: the joint topology.
        eps: bones shorter than this keep a zero direction.

    Returns:
        (..., J, 3) poses whose bone lengths equal ``lengths``.

    """
    lengths = torch.as_tensor(lengths, dtype=positions.dtype, device=positions.device)
    lengths = lengths.expand(*positions.shape[:-2], lengths.shape[-1])
    joints = [positions[..., 0, :]]
    for bone, (parent, child) in enumerate(skeleton.bones):
        if child != len(joints):
            raise ValueError('skeleton bones must list children in joint order')
        offset = positions[..., child, :] - positions[..., parent, :]
        direction = offset / offset.norm(dim=-1, keepdim=True).clamp_min(eps)
        joints.append(joints[parent] + direction * lengths[..., bone, None])
    return torch.stack(joints, dim=-2)
