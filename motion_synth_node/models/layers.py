"""Small building blocks shared by the convolutional networks."""
from __future__ import annotations

import torch
from torch import nn

from motion_synth_node.models.attention import SelfAttention


def motion_to_channels(motion: torch.Tensor) -> torch.Tensor:
    """Return (B, 3J, T) channels-first features of a (B, T, J, 3) motion."""
    return motion.flatten(2).transpose(1, 2)


def channels_to_motion(features: torch.Tensor, num_joints: int) -> torch.Tensor:
    """Return the (B, T, J, 3) motion of (B, 3J, T) features."""
    return features.transpose(1, 2).reshape(features.shape[0], features.shape[2], num_joints, 3)


def broadcast_condition(condition: torch.Tensor, length: int) -> torch.Tensor:
    """Repeat a (B, K) condition over time: (B, K, length)."""
    return condition[:, :, None].expand(-1, -1, length)


class ConvBlock(nn.Sequential):
    """Conv1d (same padding, optional stride) + LeakyReLU(0.2), optionally followed by SelfAttention."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1,
                 attention: bool = False):
        layers = [nn.Conv1d(in_channels, out_channels, kernel_size, stride=stride, padding=kernel_size // 2),
                  nn.LeakyReLU(0.2)]
        if attention:
            layers.append(SelfAttention(out_channels))
        super().__init__(*layers)
