"""siMLPe (Guo et al., WACV 2023, "Back to MLP: A Simple Baseline for Human Motion Prediction").

DCT over time of the seed window, a spatial fully-connected layer in, a stack
of blocks that each mix the temporal (DCT-coefficient) axis with one
fully-connected layer followed by a LayerNorm over the channel axis and a
residual connection, a spatial fully-connected layer out, the inverse DCT,
and the result added to the last seed frame (the network predicts the
displacement z - x_last). Every block's layer and the output layer start at
(almost) zero, so the untrained network is the identity inside and the
zero-velocity baseline outside, as in the paper's code.

This project's additions: the control vector (and, as a GAN generator
backbone, the noise vector) is concatenated to the DCT coefficients as extra
features, constant over the coefficient axis; seeds and futures of different
lengths share one DCT of length N = max(T_s, T_f) (a shorter seed is padded
in front with its first frame, the first T_f frames of the output are kept).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from motion_synth_node.models.priors import PriorMixin


def dct_matrix(length: int) -> np.ndarray:
    """Return the orthonormal DCT-II matrix D (N, N): ``D @ x`` transforms x (N, ...) along time.

    Its inverse is its transpose (``D.T @ D = I``).
    """
    from scipy.fft import dct

    return dct(np.eye(length), type=2, norm='ortho', axis=0)


@dataclass
class SiMLPeConfig:
    """siMLPe hyper-parameters.

    Attributes:
        num_joints: J.
        num_labels: L, size of the control vector (concatenated to the input features).
        seed_frames: T_s frames in.
        future_frames: T_f frames out.
        hidden: channels after the spatial input layer (the paper: 3J, no expansion).
        layers: temporal MLP blocks (the paper: 48).
        noise_dim: size of a per-window noise vector concatenated like the control (0: deterministic;
            set when siMLPe is the GAN generator's backbone).
        init_gain: xavier gain of every block's and the output layer's weights (the paper: 1e-8, so the
            network starts as the zero-velocity baseline).
        chunk_frames: frames the network predicts per pass (0: all T_f at once); a shorter chunk is
            rolled out autoregressively to T_f frames inside forward, the latest T_s frames as the next
            pass's seed (the paper predicts 10 frames and rolls out longer horizons this way).
        prior: what the predicted displacements are added to: 'last' (the paper: the last seed frame
            repeated, so the untrained network is zero-velocity) or 'turn' (the last seed frame carried
            rigidly along the seed's mean walk: its root velocity in the heading frame and its heading
            rate, both over the whole seed window, kept; the untrained network continues a walk or a
            turn). 'turn' works in metres: the trainer stores the normaliser in the network
            (``set_normalizer``, :mod:`motion_synth_node.models.priors`).
        heading_joints: the skeleton's (left, right) heading joints, for ``prior='turn'`` (None: no
            heading, the rate is 0).
        channel_mixing: every block also mixes the C channels, ``x + LayerNorm(W_c x + b)`` after the
            temporal step (MLP-Mixer style); the paper's blocks mix time only, so the channels (and the
            control features in them) meet only in the input and output layers.

    """

    num_joints: int
    num_labels: int
    seed_frames: int = 30
    future_frames: int = 30
    hidden: int = 64
    layers: int = 48
    noise_dim: int = 0
    init_gain: float = 1e-8
    chunk_frames: int = 0
    channel_mixing: bool = False
    prior: str = 'last'
    heading_joints: tuple | None = None


class TemporalBlock(nn.Module):
    """x + LayerNorm(W x + b): W (N, N) mixes the N DCT coefficients of every channel; (N, B, C) -> (N, B, C).

    The LayerNorm normalises over the C channels of each coefficient with a per-channel scale and
    shift (the paper's "spatial" LN). Coefficient-major features make the mixing one matrix product
    and the norm one fused op.
    """

    def __init__(self, channels: int, length: int, init_gain: float, channel_mixing: bool = False):
        super().__init__()
        self.fc = nn.Linear(length, length)
        self.norm = nn.LayerNorm(channels)
        nn.init.xavier_uniform_(self.fc.weight, gain=init_gain)
        nn.init.zeros_(self.fc.bias)
        if channel_mixing:
            self.channel_fc = nn.Linear(channels, channels)
            self.channel_norm = nn.LayerNorm(channels)
            nn.init.xavier_uniform_(self.channel_fc.weight, gain=init_gain)
            nn.init.zeros_(self.channel_fc.bias)
        else:
            self.channel_fc = self.channel_norm = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return the block's output (N, B, C)."""
        mixed = torch.addmm(self.fc.bias.unsqueeze(1), self.fc.weight, x.flatten(1))          # (N, B C)
        norm = self.norm                      # functional call: a quarter of the block's time at batch 1
        x = x + F.layer_norm(mixed.view_as(x), norm.normalized_shape, norm.weight, norm.bias, norm.eps)
        if self.channel_fc is None:
            return x
        norm = self.channel_norm
        return x + F.layer_norm(self.channel_fc(x), norm.normalized_shape, norm.weight, norm.bias, norm.eps)


class SiMLPe(PriorMixin, nn.Module):
    """DCT -> spatial FC -> temporal MLP blocks -> spatial FC -> IDCT, plus the last seed frame.

    Shapes: seed (B, T_s, J, 3) + control (B, L) [+ noise (B, Z)] -> future (B, T_f, J, 3).
    """

    def __init__(self, config: SiMLPeConfig):
        super().__init__()
        self.config = c = config
        if c.seed_frames < 1 or c.future_frames < 1:
            raise ValueError('siMLPe needs at least one seed and one future frame')
        if not 0 <= c.chunk_frames <= c.future_frames:
            raise ValueError(f'siMLPe chunk_frames must be in [0, future_frames], got {c.chunk_frames}')
        self.chunk = c.chunk_frames or c.future_frames
        self.length = max(c.seed_frames, self.chunk)
        dct = torch.from_numpy(dct_matrix(self.length)).float()
        self.register_buffer('dct', dct, persistent=False)                # (N, N), derived: not saved
        self.register_buffer('idct', dct.T.contiguous(), persistent=False)
        features = 3 * c.num_joints
        self.fc_in = nn.Linear(features + c.num_labels + c.noise_dim, c.hidden)
        self.blocks = nn.Sequential(*[TemporalBlock(c.hidden, self.length, c.init_gain, c.channel_mixing)
                                      for _ in range(c.layers)])
        self.fc_out = nn.Linear(c.hidden, features)
        nn.init.xavier_uniform_(self.fc_out.weight, gain=c.init_gain)
        nn.init.zeros_(self.fc_out.bias)
        self._init_prior(c.prior, c.num_joints, 'siMLPe')

    def sample_noise(self, batch: int, device, generator: torch.Generator | None = None) -> torch.Tensor:
        """Return (B, Z) standard normal noise."""
        return torch.randn(batch, self.config.noise_dim, device=device, generator=generator)

    def forward(self, seed: torch.Tensor, control: torch.Tensor, noise: torch.Tensor | None = None,
                generator: torch.Generator | None = None) -> torch.Tensor:
        """Return the future (B, T_f, J, 3) of seed (B, T_s, J, 3) under control (B, L)."""
        c = self.config
        if c.noise_dim and noise is None:
            noise = self.sample_noise(seed.shape[0], seed.device, generator)      # one per window
        if self.chunk == c.future_frames:
            return self._pass(seed, control, noise)
        chunks, window = [], seed
        for _ in range(-(-c.future_frames // self.chunk)):
            chunks.append(self._pass(window, control, noise))
            window = torch.cat([window, chunks[-1]], dim=1)[:, -c.seed_frames:]
        return torch.cat(chunks, dim=1)[:, :c.future_frames]

    def _pass(self, seed: torch.Tensor, control: torch.Tensor, noise: torch.Tensor | None) -> torch.Tensor:
        """One pass of the network: (B, T_s, J, 3) -> the next chunk (B, chunk, J, 3)."""
        c = self.config
        batch = seed.shape[0]
        frames = seed.flatten(2)                                                    # (B, T_s, 3J)
        if c.seed_frames < self.length:                                             # pad in front
            frames = torch.cat([frames[:, :1].expand(-1, self.length - c.seed_frames, -1), frames], 1)
        condition = control if noise is None else torch.cat([control, noise], dim=1)   # (B, L [+ Z])
        coefficients = self.dct @ frames                                            # (B, N, 3J)
        x = torch.cat([coefficients, condition[:, None].expand(-1, self.length, -1)], dim=2)
        x = self.fc_in(x).transpose(0, 1).contiguous()                              # (N, B, H)
        x = self.fc_out(self.blocks(x).transpose(0, 1))                             # (B, N, 3J)
        offsets = (self.idct @ x)[:, :self.chunk]                                   # (B, chunk, 3J)
        offsets = offsets.reshape(batch, self.chunk, c.num_joints, 3)
        return self._prior_base(seed, self.chunk, c.prior, c.heading_joints) + offsets
