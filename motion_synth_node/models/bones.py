"""Bone geometry on torch tensors: bone vectors, lengths and re-projection onto reference lengths."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import torch

from motion_synth_node.skeleton import Skeleton


@lru_cache(maxsize=32)
def _bone_index(skeleton: Skeleton) -> tuple[torch.Tensor, torch.Tensor]:
    """Return the (S,) parent and child joint indices of ``skeleton.bones`` (CPU, cached)."""
    with torch.inference_mode(False):             # cached: must stay usable where gradients are taken
        bones = torch.tensor(skeleton.bones, dtype=torch.long).reshape(-1, 2)
    return bones[:, 0], bones[:, 1]


@lru_cache(maxsize=32)
def _chains(skeleton: Skeleton) -> torch.Tensor:
    """Return (J, S): 1 where bone s lies on the path from the root to joint j, else 0 (CPU, cached).

    Needs a skeleton whose bones list their children in joint order.
    """
    chains = np.zeros((skeleton.num_joints, len(skeleton.bones)), np.float32)
    for bone, (parent, child) in enumerate(skeleton.bones):
        if child != bone + 1:
            raise ValueError('skeleton bones must list children in joint order')
        chains[child] = chains[parent]
        chains[child, bone] = 1.0
    with torch.inference_mode(False):             # built in numpy: a first call inside a trace is a constant
        return torch.from_numpy(chains)


def bone_vectors(positions: torch.Tensor, skeleton: Skeleton) -> torch.Tensor:
    """Return child - parent vectors (..., S, 3) of positions (..., J, 3), in ``skeleton.bones`` order."""
    parents, children = (index.to(positions.device) for index in _bone_index(skeleton))
    return positions[..., children, :] - positions[..., parents, :]


def bone_lengths(positions: torch.Tensor, skeleton: Skeleton) -> torch.Tensor:
    """Return bone lengths (..., S) of positions (..., J, 3)."""
    return bone_vectors(positions, skeleton).norm(dim=-1)


def reproject_bone_lengths(positions: torch.Tensor, lengths: torch.Tensor, skeleton: Skeleton,
                           eps: float = 1e-8) -> torch.Tensor:
    """Rescale every bone, root outwards, to ``lengths`` keeping its direction.

    Each joint is the root plus the rescaled bones of its chain (one matrix product, not a loop over
    the bones: the predictor runs this every horizon).

    Args:
        positions: (..., J, 3) poses; the root stays where it is.
        lengths: (..., S) or (S,) target bone lengths in ``skeleton.bones`` order
            (broadcast over the leading dimensions of ``positions``).
        skeleton: the joint topology.
        eps: bones shorter than this keep a zero direction.

    Returns:
        (..., J, 3) poses whose bone lengths equal ``lengths``.

    """
    chains = _chains(skeleton).to(positions.device, positions.dtype)
    lengths = torch.as_tensor(lengths, dtype=positions.dtype, device=positions.device)
    offsets = bone_vectors(positions, skeleton)                                         # (..., S, 3)
    bones = offsets / offsets.norm(dim=-1, keepdim=True).clamp_min(eps) * lengths[..., None]
    return positions[..., :1, :] + torch.matmul(chains, bones)                          # root + its chain
