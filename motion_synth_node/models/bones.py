"""Bone geometry on torch tensors: bone vectors, lengths and re-projection onto reference lengths."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import torch

from motion_synth_node.skeleton import Skeleton


def _cpu_tensor(array: np.ndarray) -> torch.Tensor:
    """Return a CPU float32 tensor of ``array``, usable inside and outside inference mode.

    Built in numpy, so a first call inside a trace records a constant, not its construction.
    """
    with torch.inference_mode(False):
        return torch.from_numpy(np.ascontiguousarray(array, dtype=np.float32))


@lru_cache(maxsize=32)
def _chains(skeleton: Skeleton) -> np.ndarray:
    """Return (J, S): 1 where bone s lies on the path from the root to joint j, else 0 (cached).

    Needs a skeleton whose bones list their children in joint order.
    """
    chains = np.zeros((skeleton.num_joints, len(skeleton.bones)), np.float32)
    for bone, (parent, child) in enumerate(skeleton.bones):
        if child != bone + 1:
            raise ValueError('skeleton bones must list children in joint order')
        chains[child] = chains[parent]
        chains[child, bone] = 1.0
    return chains


@lru_cache(maxsize=32)
def _to_bones(skeleton: Skeleton) -> torch.Tensor:
    """Return (3J, 3S): positions (..., 3J) @ it = the child - parent vectors (..., 3S) (CPU, cached).

    One plain matrix product: the predictor runs it every horizon, where two index gathers cost more.
    """
    incidence = np.zeros((skeleton.num_joints, len(skeleton.bones)), np.float32)       # (J, S)
    for bone, (parent, child) in enumerate(skeleton.bones):
        incidence[child, bone] += 1.0
        incidence[parent, bone] -= 1.0
    return _cpu_tensor(np.kron(incidence, np.eye(3)))


@lru_cache(maxsize=32)
def _to_joints(skeleton: Skeleton) -> torch.Tensor:
    """Return (3S, 3J): bones (..., 3S) @ it = every joint's chain of bones summed (..., 3J) (CPU, cached)."""
    return _cpu_tensor(np.kron(_chains(skeleton).T, np.eye(3)))


def bone_vectors(positions: torch.Tensor, skeleton: Skeleton) -> torch.Tensor:
    """Return child - parent vectors (..., S, 3) of positions (..., J, 3), in ``skeleton.bones`` order."""
    to_bones = _to_bones(skeleton).to(positions.device, positions.dtype)
    return torch.matmul(positions.flatten(-2), to_bones).unflatten(-1, (-1, 3))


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
    to_joints = _to_joints(skeleton).to(positions.device, positions.dtype)
    if not isinstance(lengths, torch.Tensor):
        lengths = torch.as_tensor(lengths, dtype=positions.dtype, device=positions.device)
    offsets = bone_vectors(positions, skeleton)                                         # (..., S, 3)
    bones = offsets / offsets.norm(dim=-1, keepdim=True).clamp_min(eps) * lengths[..., None]
    chained = torch.matmul(bones.flatten(-2), to_joints).unflatten(-1, (-1, 3))        # (..., J, 3)
    return positions.narrow(-2, 0, 1) + chained                                         # root + its chain
