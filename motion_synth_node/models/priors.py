"""What a forecasting network's output is added to (its prior): the last seed pose held, or carried on.

``'last'``: the last seed frame held still (the paper's form; an untrained residual network is the
zero-velocity baseline). ``'turn'``: the last seed pose carried rigidly along the seed's mean walk
and heading rate (:func:`turn_continuation`; an untrained network walks on and keeps turning). The
networks work in normalised coordinates and the prior in metres, so a network with the ``'turn'``
prior keeps the data normaliser as buffers (``norm_mean``, ``norm_std``, saved with the weights).
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import torch
from torch import nn

from motion_synth_node.data.canonical import constant_like, cos_sin

PRIORS = ('last', 'turn')
NUMPY_DTYPES = {torch.float32: np.float32, torch.float64: np.float64, torch.float16: np.float16}


def turn_continuation(seed: torch.Tensor, frames: int, heading_joints=None,
                      travel_gain: float = 1.0) -> torch.Tensor:
    """Carry the last seed pose rigidly along the seed's mean walk: (B, T_s, J, 3) metres -> (B, F, J, 3).

    The root moves on with its mean velocity over the seed (times ``travel_gain``) expressed in the
    turning heading frame, and the pose turns about the root at the seed's mean heading rate (z up);
    heights are kept. A straight walk continues straight, a turn keeps turning. Without heading joints
    the rate is 0.

    With the seed turning by ``turned`` over its span of T_s - 1 frames (rate = turned / span per
    frame), its mean chord (moved / span) points along the mid-seed heading and a frame's chord is
    span sin(rate / 2) / sin(turned / 2) times as long; future frame f steps along the heading at
    rate (f - 1/2) and the pose turns by rate f. Written with few tensor operations: the predictor
    runs this every horizon, and in its traced graph each operation's overhead costs more than its
    arithmetic.
    """
    span = int(seed.shape[1]) - 1                                      # a constant, also in a trace
    joints = int(seed.shape[2])
    last = seed.select(1, -1)                                                           # (B, J, 3)
    if heading_joints is None or span < 1:
        turned = seed.new_zeros(seed.shape[0], 1)
    else:
        left, right = heading_joints
        ends = seed[:, ::span, ..., :2]                                   # frames 0 and span, (B, 2, J, 2)
        across = ends.select(2, left) - ends.select(2, right)                          # (B, 2, 2)
        products = (across.select(1, 0).unsqueeze(2) * across.select(1, 1).unsqueeze(1)).flatten(1)  # (B, 4)
        to_dot_cross = constant_like(seed, [[1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [1.0, 0.0]])
        dot_cross = torch.matmul(products, to_dot_cross)                                # (B, 2)
        turned = torch.atan2(dot_cross[..., 1:], dot_cross[..., :1])  # the signed turn of the heading
    # every angle at once: the pose's turn at frame f (rate f), then the heading of its step (rate (f - 1/2))
    turns = [f / max(span, 1) for f in range(1, frames + 1)]
    headings = [(f - 0.5) / span + 0.5 for f in range(1, frames + 1)] if span >= 1 else [0.0] * frames
    cs = cos_sin(turned * constant_like(seed, turns + headings))                       # (B, 2F, 2)
    if span >= 1:
        roots = seed[:, ::span, 0, :2]                                      # frames 0 and span, (B, 2, 2)
        moved = roots.select(1, 1) - roots.select(1, 0)                                 # (B, 2)
        sincs = torch.sinc(turned * constant_like(seed, [0.5 / (math.pi * span), 0.5 / math.pi]))
        arc = sincs[..., :1] / sincs[..., 1:]                # span sin(turned / 2 span) / sin(turned / 2)
        velocity = moved * (arc * constant_like(seed, travel_gain / span))              # (B, 2)
    else:
        velocity = seed.new_zeros(seed.shape[0], 2)
    # frame f, joint j: root + R(turn_f) (p_j - root) + sum_{g <= f} R(heading_g) velocity, with
    # R(a) q = cos a q + sin a perp(q): the frame's four coefficients (cos, sin of its turn; the summed
    # cos, sin of the headings) times four rows built from the last pose and the velocity in one product
    coefficients = torch.cat([cs.narrow(1, 0, frames), torch.cumsum(cs.narrow(1, frames, frames), 1)], 2)
    rows = _prior_rows(joints, seed.dtype, seed.device)                                 # (3J + 2, 15J)
    rows = torch.matmul(torch.cat([last.flatten(1), velocity], 1), rows)
    rows = rows.unflatten(1, (5, 3 * joints))                                          # (B, 5, 3J)
    return torch.baddbmm(rows.narrow(1, 4, 1), coefficients, rows.narrow(1, 0, 4)).unflatten(2, (joints, 3))


@lru_cache(maxsize=32)
def _prior_rows(joints: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Return the (3J + 2, 5 * 3J) map of [last pose (J, 3) flattened, velocity (2)] to the prior's rows.

    Five rows, each a (J, 3) pose flattened: every joint about the root (x, y; z 0), its perpendicular
    (-y, x), the velocity at every joint, its perpendicular, and the root's x, y with each joint's own
    height (the part that does not turn). Cached per joint count, dtype and device; built in numpy
    outside inference mode, so it serves inside and outside it, and a first call inside a trace
    records a constant, not its construction.
    """
    rows = np.zeros((3 * joints + 2, 5, joints, 3))
    x, y, vx, vy = 0, 1, 3 * joints, 3 * joints + 1          # inputs: the root's x, y; the velocity
    for j in range(joints):
        jx, jy = 3 * j, 3 * j + 1
        rows[jx, 0, j, 0] += 1.0
        rows[x, 0, j, 0] -= 1.0                             # x_j - x_root
        rows[jy, 0, j, 1] += 1.0
        rows[y, 0, j, 1] -= 1.0                             # y_j - y_root
        rows[jy, 1, j, 0] -= 1.0
        rows[y, 1, j, 0] += 1.0                             # perpendicular: (-(y_j - y_root), ...
        rows[jx, 1, j, 1] += 1.0
        rows[x, 1, j, 1] -= 1.0                             # ... x_j - x_root)
        rows[vx, 2, j, 0] = rows[vy, 2, j, 1] = 1.0         # the velocity
        rows[vy, 3, j, 0], rows[vx, 3, j, 1] = -1.0, 1.0    # its perpendicular (-v_y, v_x)
        rows[x, 4, j, 0] = rows[y, 4, j, 1] = 1.0           # the root's x, y
        rows[3 * j + 2, 4, j, 2] = 1.0                      # the joint's height
    rows = rows.reshape(3 * joints + 2, -1)
    with torch.inference_mode(False):
        if dtype in NUMPY_DTYPES:
            return torch.from_numpy(rows.astype(NUMPY_DTYPES[dtype])).to(device)
        return torch.from_numpy(rows).to(dtype=dtype, device=device)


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
        frame's root stands. In normalised coordinates that is joint j's x, y less the root's travel
        times std_root / std_j (the means cancel).
        """
        ratio = self.norm_std[:1] / self.norm_std * constant_like(seed, [1.0, 1.0, 0.0])      # (J, 3)
        roots = seed.narrow(2, 0, 1)                                                   # (B, T, 1, 3)
        return seed - (roots - roots.narrow(1, int(seed.shape[1]) - 1, 1)) * ratio     # a constant in a trace

    def _prior_base(self, seed: torch.Tensor, frames: int, prior: str, heading_joints,
                    travel_gain: float = 1.0) -> torch.Tensor:
        """Return the base the output is added to: (B, 1, J, 3) for 'last', (B, F, J, 3) for 'turn'."""
        if prior == 'last':
            return seed[:, -1:]
        base = turn_continuation(seed * self.norm_std + self.norm_mean, frames, heading_joints, travel_gain)
        return (base - self.norm_mean) / self.norm_std
