"""Critic D(seed, future) -> Wasserstein score, on seed and future concatenated in time."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from motion_synth_node.models.layers import ConvBlock, motion_to_channels


@dataclass
class CriticConfig:
    """Critic hyper-parameters.

    Attributes:
        num_joints: J.
        num_labels: L.
        hidden: channels of every convolution.
        layers: strided convolutions after the first one.
        kernel_size: temporal kernel (odd).
        attention: self-attention after the first convolution.
        label_projection: add <embed(control), features> to the score (projection critic).

    """

    num_joints: int
    num_labels: int
    hidden: int = 64
    layers: int = 2
    kernel_size: int = 5
    attention: bool = True
    label_projection: bool = True


class Critic(nn.Module):
    """Conv critic without normalisation layers (the gradient penalty is per sample).

    Shapes: motion = cat([seed, future], dim=1) (B, T_s + T_f, J, 3), control (B, L) -> score (B,).
    """

    def __init__(self, config: CriticConfig):
        super().__init__()
        self.config = config
        c = config
        blocks = [ConvBlock(3 * c.num_joints, c.hidden, c.kernel_size, attention=c.attention)]
        blocks += [ConvBlock(c.hidden, c.hidden, c.kernel_size, stride=2) for _ in range(c.layers)]
        self.features = nn.Sequential(*blocks)
        self.score = nn.Linear(c.hidden, 1)
        self.embed = nn.Linear(c.num_labels, c.hidden, bias=False) if c.label_projection else None

    def forward(self, motion: torch.Tensor, control: torch.Tensor) -> torch.Tensor:
        """Score (B,) a motion (B, T_s + T_f, J, 3): the seed followed by the future, concatenated in time."""
        h = self.features(motion_to_channels(motion)).mean(dim=2)                   # (B, H)
        score = self.score(h)[:, 0]
        if self.embed is not None:
            score = score + (self.embed(control) * h).sum(dim=1)
        return score
