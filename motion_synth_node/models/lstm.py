"""Single-layer LSTM baseline (encoder, LSTM, decoder; Fragkiadaki et al. 2015), frame-by-frame rollout."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass
class LSTMConfig:
    """LSTM baseline hyper-parameters.

    Attributes:
        num_joints: J.
        num_labels: L (the control vector is an input at every frame).
        seed_frames: T_s frames in.
        future_frames: T_f frames out.
        hidden: encoder, LSTM and decoder width.
        residual: each step predicts the change from the previous frame.

    """

    num_joints: int
    num_labels: int
    seed_frames: int = 30
    future_frames: int = 30
    hidden: int = 256
    residual: bool = True


class LSTMForecaster(nn.Module):
    """Encoder MLP -> one LSTM layer -> decoder MLP; predictions are fed back frame by frame.

    Shapes: seed (B, T_s, J, 3) + control (B, L) -> future (B, T_f, J, 3).
    """

    def __init__(self, config: LSTMConfig):
        super().__init__()
        self.config = config
        c = config
        self.encoder = nn.Sequential(nn.Linear(3 * c.num_joints + c.num_labels, c.hidden), nn.ReLU())
        self.lstm = nn.LSTM(c.hidden, c.hidden, num_layers=1, batch_first=True)
        self.decoder = nn.Sequential(nn.Linear(c.hidden, c.hidden), nn.ReLU(),
                                     nn.Linear(c.hidden, 3 * c.num_joints))
        if c.residual:  # start as the zero-velocity baseline
            nn.init.zeros_(self.decoder[-1].weight)
            nn.init.zeros_(self.decoder[-1].bias)

    def _step(self, frames: torch.Tensor, control: torch.Tensor, state):
        """Run frames (B, T, 3J) through the LSTM; return the next-frame (B, 3J) prediction and the state."""
        inputs = torch.cat([frames, control[:, None].expand(-1, frames.shape[1], -1)], dim=2)
        out, state = self.lstm(self.encoder(inputs), state)
        delta = self.decoder(out[:, -1])
        return (frames[:, -1] + delta if self.config.residual else delta), state

    def forward(self, seed: torch.Tensor, control: torch.Tensor, noise=None,
                generator: torch.Generator | None = None) -> torch.Tensor:
        """Return the future (B, T_f, J, 3); ``noise``/``generator`` are accepted and ignored."""
        batch, _, joints, _ = seed.shape
        frame, state = self._step(seed.reshape(batch, seed.shape[1], 3 * joints), control, None)
        frames = [frame]
        for _ in range(self.config.future_frames - 1):
            frame, state = self._step(frame[:, None], control, state)
            frames.append(frame)
        return torch.stack(frames, dim=1).reshape(batch, self.config.future_frames, joints, 3)
