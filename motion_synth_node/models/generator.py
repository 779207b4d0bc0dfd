"""Generator G(seed, control, noise) -> future window (canonical, normalised frame)."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from motion_synth_node.models.layers import (
    ConvBlock,
    broadcast_condition,
    channels_to_motion,
    conv1d_time_major,
    motion_to_channels,
    motion_to_tokens,
    tokens_to_motion,
)
from motion_synth_node.models.priors import PriorMixin
from motion_synth_node.models.simlpe import SiMLPe, SiMLPeConfig

BACKBONES = ('conv', 'simlpe')


@dataclass
class GeneratorConfig:
    """Generator hyper-parameters.

    Attributes:
        num_joints: J.
        num_labels: L, size of the control vector.
        seed_frames: T_s frames in.
        future_frames: T_f frames out.
        hidden: channels of every convolution.
        layers: convolutions before and after the temporal map (each).
        kernel_size: temporal kernel of the convolutions (odd).
        attention: self-attention after the last encoder and decoder convolution.
        noise_dim: size of the per-window noise vector (0 = deterministic).
        residual: predict the change from the last seed frame (else the poses).
        velocity: with ``residual``, the network outputs per-frame velocities that are
            integrated (cumulative sum) from the last seed frame.
        extrapolate: with ``velocity``, the velocities are corrections to the seed's last
            velocity (the network starts as constant-velocity extrapolation, not zero velocity).
        backbone: 'conv' (the paper's convolutional generator, every option above) or 'simlpe' (the
            siMLPe network of :mod:`motion_synth_node.models.simlpe`, conditioned on control and noise;
            hidden, layers, kernel_size, attention, residual, velocity and extrapolate are then unused).
        simlpe: with backbone 'simlpe', the SiMLPeConfig options (hidden, layers, init_gain).
        prior: with ``residual`` (conv backbone), what the output is added to: 'last' (the last seed
            frame: the untrained network is zero-velocity) or 'turn' (the last seed pose carried along the
            seed's mean walk and heading rate, :func:`~motion_synth_node.models.priors.turn_continuation`;
            needs the normaliser, stored by the trainer with :meth:`Generator.set_normalizer`).
        heading_joints: the skeleton's (left, right) heading joints, for ``prior='turn'``.
        travel_input: whether the network sees the seed's travel (conv backbone). False: every seed
            frame is first moved on the ground so that its root stands where the last frame's root
            stands, so the network sees the poses and their turning but not how far the body went;
            the future's travel then comes from the poses alone and cannot feed on the travel of
            earlier output in a long rollout (issue 9's root runaway). With ``prior='turn'`` the prior
            still carries the seed's mean walk on (from the seed as given, times ``travel_gain``), and
            the network adds to it without seeing it. Needs ``residual`` and the normaliser.
        travel_gain: with ``prior='turn'``, the share of the seed's mean walk the prior carries on (1:
            all of it). Below 1 the network has to add the rest, so in a long rollout the carried
            travel decays unless the network renews it (lever I against the runaway).
        frames_per_token: P consecutive frames per time step of the conv backbone's features (1: one
            frame each, the paper's form). The seed is read and the future written in tokens of P
            frames, so every convolution and the attention run over T / P steps: the hidden layers do
            about P times fewer operations at the same width, the first convolution and the head (P
            times the channels) as many (issue 9's speed condition). Divides both frame counts.
        kernel_sizes: the temporal kernel of each convolution in order (the ``layers`` encoder ones,
            the ``layers`` decoder ones, the head: 2 * layers + 1 odd sizes), overriding
            ``kernel_size``; empty: every one ``kernel_size``. A kernel of 1 is a per-step layer, which
            at batch 1 costs about half a kernel-3 one (issue 9's speed condition).

    """

    num_joints: int
    num_labels: int
    seed_frames: int = 30
    future_frames: int = 30
    hidden: int = 128
    layers: int = 2
    kernel_size: int = 5
    attention: bool = True
    noise_dim: int = 8
    residual: bool = True
    velocity: bool = True
    extrapolate: bool = False
    backbone: str = 'conv'
    simlpe: dict | None = None
    prior: str = 'last'
    heading_joints: tuple | None = None
    travel_input: bool = True
    travel_gain: float = 1.0
    frames_per_token: int = 1
    kernel_sizes: tuple = ()

    def kernels(self) -> list[int]:
        """Return the temporal kernel of every convolution: encoder, decoder, head (2 * layers + 1)."""
        if not self.kernel_sizes:
            if self.kernel_size < 1 or self.kernel_size % 2 == 0:
                raise ValueError(f'generator kernel_size must be odd and >= 1, got {self.kernel_size}')
            return [self.kernel_size] * (2 * self.layers + 1)
        kernels = list(self.kernel_sizes)
        if len(kernels) != 2 * self.layers + 1 or \
                not all(isinstance(k, int) and not isinstance(k, bool) and k >= 1 and k % 2 for k in kernels):
            raise ValueError(f'generator kernel_sizes must list {2 * self.layers + 1} odd integers >= 1 '
                             f'(encoder, decoder, head; layers {self.layers}), got {kernels}')
        return kernels


class Generator(PriorMixin, nn.Module):
    """Conv encoder over the seed, a learnt T_s -> T_f temporal map, conv decoder; conditioned on control.

    With ``backbone='simlpe'`` the whole network is a :class:`SiMLPe` (``self.core``) instead.

    Shapes: seed (B, T_s, J, 3) + control (B, L) [+ noise (B, Z)] -> future (B, T_f, J, 3).
    """

    def __init__(self, config: GeneratorConfig):
        super().__init__()
        self.config = config
        c = config
        if c.backbone not in BACKBONES:
            raise ValueError(f'generator backbone must be one of {BACKBONES}, got {c.backbone!r}')
        if c.backbone == 'simlpe':
            conv_only = (('frames_per_token', c.frames_per_token != 1), ('kernel_sizes', len(c.kernel_sizes)))
            for option, given in conv_only:
                if given:
                    raise ValueError(f'generator {option} is an option of the conv backbone, not simlpe')
            self.core = SiMLPe(SiMLPeConfig(c.num_joints, c.num_labels, c.seed_frames, c.future_frames,
                                            noise_dim=c.noise_dim, **(c.simlpe or {})))
            return
        if c.extrapolate and c.seed_frames < 2:
            raise ValueError('extrapolate needs at least 2 seed frames')
        self._init_prior(c.prior, c.num_joints, 'generator', normalizer=not c.travel_input)
        if c.prior == 'turn' and (c.extrapolate or not c.residual):
            raise ValueError("generator prior 'turn' needs residual and excludes extrapolate")
        if not c.travel_input and not c.residual:
            raise ValueError('generator travel_input false needs residual')
        if not 0.0 <= c.travel_gain <= 1.0 or (c.travel_gain != 1.0 and c.prior != 'turn'):
            raise ValueError(f"generator travel_gain must be in [0, 1], other than 1 only with prior 'turn'; "
                             f'got {c.travel_gain} with {c.prior!r}')
        p = c.frames_per_token
        if p < 1 or c.seed_frames % p or c.future_frames % p:
            raise ValueError(f'generator frames_per_token must be >= 1 and divide the seed and future frame '
                             f'counts ({c.seed_frames}, {c.future_frames}), got {p}')
        kernels = c.kernels()
        condition = c.num_labels + c.noise_dim
        encoder = []
        for i in range(c.layers):
            encoder.append(ConvBlock(3 * p * c.num_joints + condition if i == 0 else c.hidden, c.hidden,
                                     kernels[i], attention=c.attention and i == c.layers - 1))
        self.encoder = nn.Sequential(*encoder)
        self.time_map = nn.Linear(c.seed_frames // p, c.future_frames // p)  # all seed steps, per channel
        decoder = []
        for i in range(c.layers):
            decoder.append(ConvBlock(c.hidden + condition if i == 0 else c.hidden, c.hidden,
                                     kernels[c.layers + i], attention=c.attention and i == c.layers - 1))
        self.decoder = nn.Sequential(*decoder)
        self.head = nn.Conv1d(c.hidden, 3 * p * c.num_joints, kernels[-1], padding=kernels[-1] // 2)
        if c.residual:  # start as the zero-velocity baseline
            nn.init.zeros_(self.head.weight)
            nn.init.zeros_(self.head.bias)

    def sample_noise(self, batch: int, device, generator: torch.Generator | None = None) -> torch.Tensor:
        """Return (B, Z) standard normal noise."""
        return torch.randn(batch, self.config.noise_dim, device=device, generator=generator)

    def set_normalizer(self, mean, std):
        """Store the data normaliser's mean and std (J, 3) metres (the 'turn' prior, or the core's)."""
        if self.config.backbone == 'simlpe':
            self.core.set_normalizer(mean, std)
        else:
            super().set_normalizer(mean, std)

    def forward(self, seed: torch.Tensor, control: torch.Tensor, noise: torch.Tensor | None = None,
                generator: torch.Generator | None = None) -> torch.Tensor:
        """Return the future (B, T_f, J, 3) of seed (B, T_s, J, 3) under control (B, L)."""
        c = self.config
        if c.backbone == 'simlpe':
            return self.core(seed, control, noise, generator)
        if noise is None:
            noise = self.sample_noise(seed.shape[0], seed.device, generator)
        p = c.frames_per_token
        condition = torch.cat([control, noise], dim=1)                               # (B, L + Z)
        seen = seed if c.travel_input else self._without_travel(seed)
        x = torch.cat([motion_to_channels(seen, p), broadcast_condition(condition, c.seed_frames // p)], 1)
        x = self.encoder(x)                                                          # (B, H, T_s / P)
        x = self.time_map(x)                                                         # (B, H, T_f / P)
        x = self.decoder(torch.cat([x, broadcast_condition(condition, c.future_frames // p)], 1))
        return self._add_base(seed, channels_to_motion(self.head(x), c.num_joints, p))

    def infer(self, seed: torch.Tensor, control: torch.Tensor, noise: torch.Tensor | None = None,
              generator: torch.Generator | None = None) -> torch.Tensor:
        """:meth:`forward` for inference: the same future (B, T_f, J, 3), to float rounding, sooner.

        The features stay time-major (B, T, C) and every convolution is one matrix product
        (:func:`~motion_synth_node.models.layers.conv1d_time_major`), which skips PyTorch's slow
        per-sample convolution path at batch 1 (the shipped model's whole predict: 2.38 against 2.77 ms
        through ``forward`` on one CPU thread, benchmarks/predictor_timing_fast_path.json). For the
        predictor; training keeps ``forward``.
        """
        c = self.config
        if c.backbone == 'simlpe':
            return self.core(seed, control, noise, generator)
        if noise is None:
            noise = self.sample_noise(seed.shape[0], seed.device, generator)
        p = c.frames_per_token
        condition = torch.cat([control, noise], dim=1).unsqueeze(1)                  # (B, 1, L + Z)
        seen = seed if c.travel_input else self._without_travel(seed)
        x = torch.cat([motion_to_tokens(seen, p), condition.expand(-1, c.seed_frames // p, -1)], 2)
        for block in self.encoder:                                         # (B, T_s / P, P 3J + L + Z) in
            x = block.forward_time_major(x)                                          # (B, T_s / P, H)
        x = torch.matmul(self.time_map.weight, x) + self.time_map.bias[:, None]     # (B, T_f / P, H)
        x = torch.cat([x, condition.expand(-1, c.future_frames // p, -1)], 2)
        for block in self.decoder:
            x = block.forward_time_major(x)
        return self._add_base(seed, tokens_to_motion(conv1d_time_major(x, self.head), c.num_joints, p))

    def _add_base(self, seed: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
        """Turn the head's output (B, T_f, J, 3) into the future: poses, or changes added to the prior."""
        c = self.config
        if not c.residual:
            return out
        if c.velocity and c.extrapolate:
            out = out + (seed[:, -1:] - seed[:, -2:-1])               # + the seed's last velocity
        change = out.cumsum(dim=1) if c.velocity else out
        return self._prior_base(seed, c.future_frames, c.prior, c.heading_joints, c.travel_gain) + change
