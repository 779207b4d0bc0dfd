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

    def infer(self, seed: torch.Tensor, control: torch.Tensor, noise=None,
              generator: torch.Generator | None = None) -> torch.Tensor:
        """:meth:`forward` for inference: the same future (B, T_f, J, 3), to float rounding, sooner.

        The seed runs through ``nn.LSTM`` as one sequence; each fed-back frame then takes one LSTM
        cell step written out (two matrix products and the gates), with the control's share of the
        encoder computed once. ``nn.LSTM`` called on one frame at a time costs more than three times
        that cell step on one CPU thread at batch 1 (its oneDNN call per step), so this is the
        baseline at its best speed, the one the predictor and the speed comparisons run.
        """
        c = self.config
        joints = seed.shape[2]
        frame, (hidden, cell) = self._step(seed.flatten(2), control, None)           # the seed at once
        hidden, cell = hidden[0], cell[0]                                            # (B, H) each
        encoder = self.encoder[0]
        from_frame = encoder.weight[:, :3 * joints].t()                              # (3J, H)
        from_control = torch.addmm(encoder.bias, control, encoder.weight[:, 3 * joints:].t())  # (B, H)
        lstm = self.lstm
        gate_bias = lstm.bias_ih_l0 + lstm.bias_hh_l0                                # (4H,)
        from_input, from_hidden = lstm.weight_ih_l0.t(), lstm.weight_hh_l0.t()      # (H, 4H) each
        future = [frame]
        for _ in range(c.future_frames - 1):
            x = torch.relu(torch.addmm(from_control, frame, from_frame))
            gates = torch.addmm(torch.addmm(gate_bias, x, from_input), hidden, from_hidden)
            i, f, g, o = gates.chunk(4, dim=1)                                       # PyTorch's gate order
            cell = torch.sigmoid(f) * cell + torch.sigmoid(i) * torch.tanh(g)
            hidden = torch.sigmoid(o) * torch.tanh(cell)
            frame = self.decoder(hidden) + frame if c.residual else self.decoder(hidden)
            future.append(frame)
        return torch.stack(future, dim=1).unflatten(2, (joints, 3))
