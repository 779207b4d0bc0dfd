"""Small building blocks shared by the convolutional networks."""
from __future__ import annotations

import torch
from torch import nn

from motion_synth_node.models.attention import SelfAttention


def motion_to_channels(motion: torch.Tensor, frames_per_token: int = 1) -> torch.Tensor:
    """Return (B, P * 3J, T / P) channels-first features of a (B, T, J, 3) motion, P = ``frames_per_token``.

    With P > 1 each time step of the features holds P consecutive frames (frame-major), as
    :func:`motion_to_tokens` lays them out time-major.
    """
    return motion_to_tokens(motion, frames_per_token).transpose(1, 2)


def motion_to_tokens(motion: torch.Tensor, frames_per_token: int = 1) -> torch.Tensor:
    """Return (B, T / P, P * 3J) time-major tokens of P consecutive frames of a (B, T, J, 3) motion."""
    x = motion.flatten(2)                                                               # (B, T, 3J)
    return x if frames_per_token == 1 else x.unflatten(1, (-1, frames_per_token)).flatten(2)


def channels_to_motion(features: torch.Tensor, num_joints: int, frames_per_token: int = 1) -> torch.Tensor:
    """Return the (B, T, J, 3) motion of (B, P * 3J, T / P) features (the inverse of motion_to_channels)."""
    return tokens_to_motion(features.transpose(1, 2), num_joints, frames_per_token)


def tokens_to_motion(tokens: torch.Tensor, num_joints: int, frames_per_token: int = 1) -> torch.Tensor:
    """Return the (B, T, J, 3) motion of (B, T / P, P * 3J) time-major tokens."""
    return tokens.unflatten(2, (frames_per_token, num_joints, 3)).flatten(1, 2)


def broadcast_condition(condition: torch.Tensor, length: int) -> torch.Tensor:
    """Repeat a (B, K) condition over time: (B, K, length)."""
    return condition[:, :, None].expand(-1, -1, length)


def conv1d_time_major(x: torch.Tensor, conv: nn.Conv1d) -> torch.Tensor:
    """Apply a stride-1, same-padding ``conv`` to time-major features: (B, T, C_in) -> (B, T, C_out).

    The same numbers as ``conv`` on (B, C_in, T), as one matrix product over all frames (im2col): at
    batch 1 PyTorch takes its slow per-sample convolution path, which this skips. Inside a trace the
    frames are laid side by side (k-major rows, copied in whole frames) against the weight reordered
    once, as a constant of the frozen graph; run eagerly, reordering the weight on every call would
    cost more than the strided copy of the (C, K)-ordered rows it saves.
    """
    kernel, = conv.kernel_size
    weight = conv.weight.flatten(1)                                                     # (C_out, C * K)
    if kernel > 1:
        frames = x.shape[1]
        x = nn.functional.pad(x, (0, 0, conv.padding[0], conv.padding[0]))              # (B, T + K - 1, C)
        if torch.jit.is_tracing():
            x = torch.cat([x.narrow(1, k, frames) for k in range(kernel)], 2)      # (B, T, K * C)
            weight = conv.weight.transpose(1, 2).flatten(1)                             # (C_out, K * C)
        else:
            x = x.unfold(1, kernel, 1).flatten(2)                                       # (B, T, C * K)
    return nn.functional.linear(x, weight, conv.bias)                                   # (B, T, C_out)


class ConvBlock(nn.Sequential):
    """Conv1d (same padding, optional stride) + LeakyReLU(0.2), optionally followed by SelfAttention."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1,
                 attention: bool = False):
        layers = [nn.Conv1d(in_channels, out_channels, kernel_size, stride=stride, padding=kernel_size // 2),
                  nn.LeakyReLU(0.2)]
        if attention:
            layers.append(SelfAttention(out_channels))
        super().__init__(*layers)

    def forward_time_major(self, x: torch.Tensor) -> torch.Tensor:
        """Apply the block to time-major features (B, T, C_in) -> (B, T, C_out), for inference (stride 1)."""
        if self[0].stride[0] != 1:
            raise ValueError('forward_time_major needs stride 1')
        x = nn.functional.leaky_relu(conv1d_time_major(x, self[0]), self[1].negative_slope, inplace=True)
        return self[2].forward_time_major(x) if len(self) > 2 else x
