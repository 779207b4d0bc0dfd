"""Classifier C(motion) -> action logits: the separate ControlGAN network."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from motion_synth_node.models.layers import ConvBlock, motion_to_channels


@dataclass
class ClassifierConfig:
    """Classifier hyper-parameters.

    Attributes:
        num_joints: J.
        num_labels: L classes.
        hidden: channels of every convolution.
        layers: strided convolutions after the first one.
        kernel_size: temporal kernel (odd).

    """

    num_joints: int
    num_labels: int
    hidden: int = 64
    layers: int = 2
    kernel_size: int = 5


class Classifier(nn.Module):
    """Conv classifier over a (B, T, J, 3) motion window -> (B, L) logits."""

    def __init__(self, config: ClassifierConfig):
        super().__init__()
        self.config = config
        c = config
        blocks = [ConvBlock(3 * c.num_joints, c.hidden, c.kernel_size)]
        blocks += [ConvBlock(c.hidden, c.hidden, c.kernel_size, stride=2) for _ in range(c.layers)]
        self.features = nn.Sequential(*blocks)
        self.logits = nn.Linear(c.hidden, c.num_labels)

    def forward(self, motion: torch.Tensor) -> torch.Tensor:
        """Return (B, L) logits for motion (B, T, J, 3)."""
        return self.logits(self.features(motion_to_channels(motion)).mean(dim=2))
