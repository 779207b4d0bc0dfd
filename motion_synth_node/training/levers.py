"""Batch-level training levers (issue 9): transition windows, body scaling, recovery windows.

All act on data windows (B, T_s + k T_f, J, 3) metres, canonical on frame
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


def recovery_windows(windows: torch.Tensor, tilt_degrees: float, lift_m: float, fraction: float,
                     seed_frames: int, future_frames: int,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """Put the seed of a random ``fraction`` of rows off its upright pose on the floor; the future recovers.

    A chosen row is turned rigidly about a random horizontal axis through its last seed frame's root, by
    a random angle of up to ``tilt_degrees``, and lifted by a random height in +- ``lift_m``: the whole
    seed, and the future with both easing linearly to zero over its first ``future_frames`` frames, so
    the target motion is the real one again within a horizon. Recovery data for a forecaster whose long
    rollouts tip over and float off the floor (issue 9: the bare walk of the own capture folds up,
    benchmarks/issue9_travel_blind.md).

    Args:
        windows: (B, T_s + k T_f, J, 3) metres, z up.
        tilt_degrees: largest tilt.
        lift_m: largest lift or drop (metres).
        fraction: share of rows moved; 0 (or both sizes 0) = off.
        seed_frames: T_s.
        future_frames: T_f, the frames over which the offsets ease out.
        generator: RNG for the rows, angles, axes and lifts.

    Returns:
        (B, T_s + k T_f, J, 3), a new tensor (or ``windows`` itself when off).

    """
    if fraction <= 0 or (tilt_degrees <= 0 and lift_m <= 0):
        return windows
    batch, frames = windows.shape[:2]
    chosen = (torch.rand(batch, generator=generator) < fraction).to(windows.dtype)
    angle = torch.deg2rad(torch.tensor(float(tilt_degrees))) * torch.rand(batch, generator=generator) * chosen
    heading = 2 * torch.pi * torch.rand(batch, generator=generator)
    lift = lift_m * (2 * torch.rand(batch, generator=generator) - 1) * chosen
    after = torch.arange(frames) - (seed_frames - 1)                        # 0 at the last seed frame
    ease = (1.0 - after.clamp_min(0) / future_frames).clamp_min(0).to(windows.dtype)   # (T,) 1 in the seed
    theta = angle.to(windows.dtype)[:, None] * ease[None]                               # (B, T)
    axis = torch.stack([torch.cos(heading), torch.sin(heading), torch.zeros_like(heading)], -1)
    axis = axis.to(windows.dtype)[:, None, None]                                        # (B, 1, 1, 3)
    pivot = windows[:, seed_frames - 1, :1][:, None]                                   # (B, 1, 1, 3)
    arm = windows - pivot
    cos, sin = torch.cos(theta)[..., None, None], torch.sin(theta)[..., None, None]    # (B, T, 1, 1)
    along = (arm * axis).sum(-1, keepdim=True)
    moved = pivot + arm * cos + torch.cross(axis.expand_as(arm), arm, dim=-1) * sin + axis * along * (1 - cos)
    moved[..., 2] += (lift.to(windows.dtype)[:, None] * ease[None])[..., None]         # Rodrigues, then lift
    return moved
