"""SAGAN self-attention for 1D temporal feature maps (paper eqs. 1-3)."""
from __future__ import annotations

import torch
from torch import nn


class SelfAttention(nn.Module):
    """y = gamma * o + x over the N time steps of a (B, C, N) feature map.

    f, g, h are 1x1 convolutions to C/8 channels (at least 1), v maps back to
    C; beta[j, i] = softmax_i(f(x_i)^T g(x_j)) is the share of position i in
    the output at position j (eq. 1), o_j = v(sum_i beta[j, i] h(x_i)) (eq. 2)
    and gamma starts at 0 (eq. 3), so the layer starts as the identity. No
    spectral normalisation: it does not mix with the gradient penalty.
    """

    def __init__(self, channels: int, reduction: int = 8):
        super().__init__()
        inner = max(1, channels // reduction)
        self.f = nn.Conv1d(channels, inner, 1, bias=False)
        self.g = nn.Conv1d(channels, inner, 1, bias=False)
        self.h = nn.Conv1d(channels, inner, 1, bias=False)
        self.v = nn.Conv1d(inner, channels, 1, bias=False)
        self.gamma = nn.Parameter(torch.zeros(()))
        self.last_attention = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return (B, C, N) features; keeps the (B, N, N) map beta[b, j, i] in ``last_attention``."""
        f, g, h = self.f(x), self.g(x), self.h(x)                  # (B, C/8, N)
        scores = torch.einsum('bci,bcj->bji', f, g)                # s[b, j, i] = f(x_i) . g(x_j)
        beta = torch.softmax(scores, dim=-1)                       # normalised over attended i
        self.last_attention = beta.detach()
        o = self.v(torch.einsum('bji,bci->bcj', beta, h))          # (B, C, N)
        return self.gamma * o + x

    def forward_time_major(self, x: torch.Tensor) -> torch.Tensor:
        """Apply the layer to time-major features (B, N, C) -> (B, N, C), for inference.

        Matrix products instead of 1x1 convolutions, gamma folded into v; the attention map is not kept.
        """
        inner = self.f.out_channels
        fgh = torch.matmul(x, torch.cat([self.f.weight, self.g.weight, self.h.weight]).flatten(1).t())
        f, g, h = fgh.split(inner, dim=-1)                                  # (B, N, C/8) each
        beta = torch.softmax(torch.matmul(g, f.transpose(1, 2)), dim=-1)   # beta[b, j, i]
        return torch.matmul(torch.matmul(beta, h), (self.gamma * self.v.weight.flatten(1)).t()) + x
