"""What a forecasting network's output is added to (its prior): the last seed pose held, or carried on.

``'last'``: the last seed frame held still (the paper's form; an untrained residual network is the
zero-velocity baseline). ``'turn'``: the last seed pose carried rigidly along the seed's mean walk
and heading rate (:func:`turn_continuation`; an untrained network walks on and keeps turning). The
networks work in normalised coordinates and the prior in metres, so a network with the ``'turn'``
prior keeps the data normaliser as buffers (``norm_mean``, ``norm_std``, saved with the weights).
"""
from __future__ import annotations

import torch
from torch import nn

PRIORS = ('last', 'turn')


def turn_continuation(seed: torch.Tensor, frames: int, heading_joints=None,
                      travel_gain: float = 1.0) -> torch.Tensor:
    """Carry the last seed pose rigidly along the seed's mean walk: (B, T_s, J, 3) metres -> (B, F, J, 3).

    The root moves on with its mean velocity over the seed (times ``travel_gain``) expressed in the
    turning heading frame, and the pose turns about the root at the seed's mean heading rate (z up);
    heights are kept. A straight walk continues straight, a turn keeps turning. Without heading joints
    the rate is 0.
    """
    span = seed.shape[1] - 1
    last = seed[:, -1]                                                                  # (B, J, 3)
    steps = torch.arange(1, frames + 1, dtype=seed.dtype, device=seed.device)         # (F,)
    if heading_joints is None or span < 1:
        rate = seed.new_zeros(seed.shape[0])
    else:
        left, right = heading_joints
        across = seed[:, :, left] - seed[:, :, right]                                   # (B, T_s, 3)
        yaw = torch.atan2(-across[..., 0], across[..., 1])                             # (B, T_s)
        turned = yaw[:, -1] - yaw[:, 0]
        rate = torch.atan2(torch.sin(turned), torch.cos(turned)) / span               # (B,) rad/frame
    if span < 1:
        velocity = seed.new_zeros(seed.shape[0], 2)
    else:
        moved = (seed[:, -1, 0, :2] - seed[:, 0, 0, :2]) / span                       # (B, 2) per frame
        half = rate * span / 2             # the chord points along the mid-seed heading: turn it to the last
        turning = half.abs() > 1e-6    # a frame's chord / the mean chord = span sin(rate/2) / sin(half)
        safe = torch.where(turning, half, torch.ones_like(half))           # no 0 / 0, not even unused
        arc = torch.where(turning, span * torch.sin(safe / span) / torch.sin(safe), torch.ones_like(half))
        cos, sin = torch.cos(half), torch.sin(half)
        velocity = travel_gain * arc[:, None] * torch.stack([cos * moved[:, 0] - sin * moved[:, 1],
                                               sin * moved[:, 0] + cos * moved[:, 1]], -1)
    angle = rate[:, None] * (steps[None] - 0.5)                                         # (B, F)
    cos, sin = torch.cos(angle), torch.sin(angle)
    travel = torch.cumsum(torch.stack([cos * velocity[:, None, 0] - sin * velocity[:, None, 1],
                                       sin * velocity[:, None, 0] + cos * velocity[:, None, 1]], -1), 1)
    turn = rate[:, None] * steps[None]                                                   # (B, F)
    cos, sin = torch.cos(turn)[..., None], torch.sin(turn)[..., None]                  # (B, F, 1)
    relative = (last - last[:, :1])[:, None]                                            # (B, 1, J, 3)
    x, y = relative[..., 0], relative[..., 1]
    root = last[:, None, 0, :2] + travel                                                 # (B, F, 2)
    return torch.stack([root[..., None, 0] + cos * x - sin * y, root[..., None, 1] + sin * x + cos * y,
                        last[:, None, :, 2].expand(-1, frames, -1)], -1)


class PriorMixin:
    """The prior of an ``nn.Module`` network: buffers, normaliser, base motion (normalised coordinates)."""

    def _init_prior(self: nn.Module, prior: str, num_joints: int, what: str, normalizer: bool = False):
        """Check ``prior``; with 'turn' (or ``normalizer``), register the normaliser buffers (J, 3).

        The trainer sets them (:meth:`set_normalizer`); they are saved with the weights.
        """
        if prior not in PRIORS:
            raise ValueError(f'{what} prior must be one of {PRIORS}, got {prior!r}')
        if prior == 'turn' or normalizer:
            self.register_buffer('norm_mean', torch.zeros(num_joints, 3))
            self.register_buffer('norm_std', torch.ones(num_joints, 3))

    def set_normalizer(self, mean, std):
        """Store the data normaliser's mean and std (J, 3) metres (used by the 'turn' prior)."""
        if hasattr(self, 'norm_mean'):
            self.norm_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
            self.norm_std.copy_(torch.as_tensor(std, dtype=torch.float32))

    def _without_travel(self, seed: torch.Tensor) -> torch.Tensor:
        """Return the poses of seed (B, T, J, 3), normalised, without its travel.

        Every frame is moved on the ground (x, y) so that its root (joint 0) stands where the last
        frame's root stands.
        """
        metres = seed * self.norm_std + self.norm_mean
        travel = metres[:, :, :1, :2] - metres[:, -1:, :1, :2]                          # (B, T, 1, 2)
        metres = torch.cat([metres[..., :2] - travel, metres[..., 2:]], dim=-1)
        return (metres - self.norm_mean) / self.norm_std

    def _prior_base(self, seed: torch.Tensor, frames: int, prior: str, heading_joints,
                    travel_gain: float = 1.0) -> torch.Tensor:
        """Return the base the output is added to: (B, 1, J, 3) for 'last', (B, F, J, 3) for 'turn'."""
        if prior == 'last':
            return seed[:, -1:]
        base = turn_continuation(seed * self.norm_std + self.norm_mean, frames, heading_joints, travel_gain)
        return (base - self.norm_mean) / self.norm_std
