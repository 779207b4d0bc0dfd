"""Batch-level training levers (issue 9): transition windows from pairs of real clips, body scaling.

Both act on data windows (B, T_s + k T_f, J, 3) metres, canonical on frame
T_s - 1 (every window's last seed frame sits at the origin facing +x, so the
seed of one window and the future of another are already root- and
heading-aligned).
"""
from __future__ import annotations

import torch

from motion_synth_node.data.timeline import constant_velocity_next

#: frames over which a transition window eases the partner's future in from the seed's motion
TRANSITION_BLEND_FRAMES = 10


def transition_windows(windows: torch.Tensor, labels: torch.Tensor, fraction: float, seed_frames: int,
                       generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Give a random ``fraction`` of rows the real future of another label: label-switch training data.

    Each chosen row keeps its seed and takes the future of the row of another
    label (in the same batch) whose last seed pose is nearest to its own, eased
    in over TRANSITION_BLEND_FRAMES from the seed's constant-velocity
    continuation; its label becomes the partner's.

    Args:
        windows: (B, T_s + k T_f, J, 3) metres, canonical on frame T_s - 1.
        labels: (B,) int64 label indices.
        fraction: share of rows turned into transitions.
        seed_frames: T_s.
        generator: RNG for choosing the rows.

    Returns:
        (windows, labels), new tensors.

    """
    chosen = torch.rand(len(windows), generator=generator) < fraction
    if not chosen.any():
        return windows, labels
    windows, labels = windows.clone(), labels.clone()
    last = windows[:, seed_frames - 1]                                                # (B, J, 3)
    distance = (last[:, None] - last[None]).norm(dim=-1).mean(-1)                     # (B, B)
    distance = distance.masked_fill(labels[:, None] == labels[None], float('inf'))
    partner = distance.argmin(dim=1)
    rows = torch.nonzero(chosen & torch.isfinite(distance.min(dim=1).values)).flatten()
    if not len(rows):
        return windows, labels
    seed = windows[rows, :seed_frames]
    future = windows[partner[rows], seed_frames:].clone()
    offset = constant_velocity_next(seed) - future[:, 0]                               # (R, J, 3)
    ease = (1.0 - torch.arange(future.shape[1], dtype=future.dtype) / TRANSITION_BLEND_FRAMES).clamp_min(0)
    windows[rows, seed_frames:] = future + ease[None, :, None, None] * offset[:, None]
    labels[rows] = labels[partner[rows]]
    return windows, labels


def scale_bodies(windows: torch.Tensor, amount: float,
                 generator: torch.Generator | None = None) -> torch.Tensor:
    """Scale each window (B, T, J, 3) about the ground origin by a random factor in 1 +- ``amount``.

    Every bone length, the pelvis height and the stride scale together: bodies
    of other sizes walking at the same tempo.
    """
    if amount <= 0:
        return windows
    factor = 1.0 + amount * (2.0 * torch.rand(len(windows), generator=generator) - 1.0)
    return windows * factor.to(windows.dtype)[:, None, None, None]
