"""Batch-level training levers (issue 9): transition windows, body scaling, recovery windows, drift seeds.

All act on data windows (B, T_s + k T_f, J, 3) metres, canonical on frame
T_s - 1 (every window's last seed frame sits at the origin facing +x, so the
seed of one window and the future of another are already root- and
heading-aligned).
"""
from __future__ import annotations

import torch

from motion_synth_node.data.timeline import constant_velocity_next

#: frames over which a transition window eases the partner's future in from the seed's motion
TRANSITION_BLEND_FRAMES = 10


def transition_windows(windows: torch.Tensor, labels: torch.Tensor, fraction: float, seed_frames: int,
                       generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Give a random ``fraction`` of rows the real future of another label: label-switch training data.

    Each chosen row keeps its seed and takes the future of the row of another
    label (in the same batch) whose last seed pose is nearest to its own, eased
    in over TRANSITION_BLEND_FRAMES from the seed's constant-velocity
    continuation; its label becomes the partner's.

    Args:
        windows: (B, T_s + k T_f, J, 3) metres, canonical on frame T_s - 1.
        labels: (B,) int64 label indices.
        fraction: share of rows turned into transitions.
        seed_frames: T_s.
        generator: RNG for choosing the rows.

    Returns:
        (windows, labels), new tensors.

    """
    chosen = torch.rand(len(windows), generator=generator) < fraction
    if not chosen.any():
        return windows, labels
    windows, labels = windows.clone(), labels.clone()
    last = windows[:, seed_frames - 1]                                                # (B, J, 3)
    distance = (last[:, None] - last[None]).norm(dim=-1).mean(-1)                     # (B, B)
    distance = distance.masked_fill(labels[:, None] == labels[None], float('inf'))
    partner = distance.argmin(dim=1)
    rows = torch.nonzero(chosen & torch.isfinite(distance.min(dim=1).values)).flatten()
    if not len(rows):
        return windows, labels
    seed = windows[rows, :seed_frames]
    future = windows[partner[rows], seed_frames:].clone()
    offset = constant_velocity_next(seed) - future[:, 0]                               # (R, J, 3)
    ease = (1.0 - torch.arange(future.shape[1], dtype=future.dtype) / TRANSITION_BLEND_FRAMES).clamp_min(0)
    windows[rows, seed_frames:] = future + ease[None, :, None, None] * offset[:, None]
    labels[rows] = labels[partner[rows]]
    return windows, labels


def scale_bodies(windows: torch.Tensor, amount: float,
                 generator: torch.Generator | None = None) -> torch.Tensor:
    """Scale each window (B, T, J, 3) about the ground origin by a random factor in 1 +- ``amount``.

    Every bone length, the pelvis height and the stride scale together: bodies
    of other sizes walking at the same tempo.
    """
    if amount <= 0:
        return windows
    factor = 1.0 + amount * (2.0 * torch.rand(len(windows), generator=generator) - 1.0)
    return windows * factor.to(windows.dtype)[:, None, None, None]


def recovery_windows(windows: torch.Tensor, tilt_degrees: float, lift_m: float, fraction: float,
                     seed_frames: int, future_frames: int,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """Put the seed of a random ``fraction`` of rows off its upright pose on the floor; the future recovers.

    A chosen row is turned rigidly about a random horizontal axis through its last seed frame's root, by
    a random angle of up to ``tilt_degrees``, and lifted by a random height in +- ``lift_m``: the whole
    seed, and the future with both easing linearly to zero over its first ``future_frames`` frames, so
    the target motion is the real one again within a horizon. Recovery data for a forecaster whose long
    rollouts tip over and float off the floor (issue 9: the bare walk of the own capture folds up,
    benchmarks/issue9_travel_blind.md).

    Args:
        windows: (B, T_s + k T_f, J, 3) metres, z up.
        tilt_degrees: largest tilt.
        lift_m: largest lift or drop (metres).
        fraction: share of rows moved; 0 (or both sizes 0) = off.
        seed_frames: T_s.
        future_frames: T_f, the frames over which the offsets ease out.
        generator: RNG for the rows, angles, axes and lifts.

    Returns:
        (B, T_s + k T_f, J, 3), a new tensor (or ``windows`` itself when off).

    """
    if fraction <= 0 or (tilt_degrees <= 0 and lift_m <= 0):
        return windows
    batch, frames = windows.shape[:2]
    chosen = (torch.rand(batch, generator=generator) < fraction).to(windows.dtype)
    angle = torch.deg2rad(torch.tensor(float(tilt_degrees))) * torch.rand(batch, generator=generator) * chosen
    heading = 2 * torch.pi * torch.rand(batch, generator=generator)
    lift = lift_m * (2 * torch.rand(batch, generator=generator) - 1) * chosen
    after = torch.arange(frames) - (seed_frames - 1)                        # 0 at the last seed frame
    ease = (1.0 - after.clamp_min(0) / future_frames).clamp_min(0).to(windows.dtype)   # (T,) 1 in the seed
    theta = angle.to(windows.dtype)[:, None] * ease[None]                               # (B, T)
    axis = torch.stack([torch.cos(heading), torch.sin(heading), torch.zeros_like(heading)], -1)
    axis = axis.to(windows.dtype)[:, None, None]                                        # (B, 1, 1, 3)
    pivot = windows[:, seed_frames - 1, :1][:, None]                                   # (B, 1, 1, 3)
    arm = windows - pivot
    cos, sin = torch.cos(theta)[..., None, None], torch.sin(theta)[..., None, None]    # (B, T, 1, 1)
    along = (arm * axis).sum(-1, keepdim=True)
    moved = pivot + arm * cos + torch.cross(axis.expand_as(arm), arm, dim=-1) * sin + axis * along * (1 - cos)
    moved[..., 2] += (lift.to(windows.dtype)[:, None] * ease[None])[..., None]         # Rodrigues, then lift
    return moved


def matching_features(windows: torch.Tensor, seed_frames: int, fps: float,
                      velocity_weight: float = 1.0) -> torch.Tensor:
    """Return (B, 2 J 3) pose and velocity of the last seed frame of canonical windows (B, T, J, 3).

    The features of motion matching (:mod:`motion_synth_node.motion_matching`: the pose, and its
    velocity in m/s weighted by VELOCITY_WEIGHT_S times ``velocity_weight``; 0 matches on the pose
    alone), read straight off windows that are canonical on frame T_s - 1.
    """
    from motion_synth_node.motion_matching import VELOCITY_WEIGHT_S

    pose = windows[:, seed_frames - 1]
    velocity = (pose - windows[:, seed_frames - 2]) * (fps * VELOCITY_WEIGHT_S * velocity_weight)
    return torch.cat([pose.flatten(1), velocity.flatten(1)], 1)


class DriftSeeds:
    """Seeds from the forecaster's own rollouts, each given the real future nearest to it (lever K).

    A pool of rows rolls the forecaster on, one horizon per generator step, from real training seeds
    of their label (no gradients; bones re-projected as the predictor does). Each step a row starts
    over from a fresh real seed with probability 1 / ``mean_horizons`` (or at once when its pose has
    left the data: not finite, or a joint 5 m from the root), so the seeds cover rollouts of a few
    to tens of seconds. :meth:`replace` puts pool seeds into a share of a generator batch; their
    future is the real future of the training window of the same label whose last seed frame (pose
    and velocity, as motion matching; or the pose alone) is nearest, eased in over one horizon from the seed's
    constant-velocity continuation. The forecaster so sees the drifted poses its long rollouts reach
    and learns the way back to real motion: the run-time guard of the synthesizer, as training data
    (DAgger-style, with motion matching as the expert).

    Args:
        windows: (N, T_s + k T_f, J, 3) the training windows, metres, canonical on frame T_s - 1.
        labels: (N,) int64 label indices.
        seed_frames: T_s.
        future_frames: T_f.
        skeleton: the joint topology (heading joints, bones).
        fps: frame rate (velocity features).
        size: rows in the pool.
        mean_horizons: mean rollout length (horizons) before a row starts over.
        generator: RNG for the pool's starts, its restarts, the rows replaced and the forecaster's noise.
        velocity_weight: scale of the velocity features in the match (1: motion matching's; 0: the
            pose alone, so a drifted slow pose is still given a future at the real speed).

    """

    #: a pool row whose joints stray this far (m) from its root starts over
    LOST_M = 5.0

    def __init__(self, windows: torch.Tensor, labels: torch.Tensor, seed_frames: int, future_frames: int,
                 skeleton, fps: float, size: int, mean_horizons: float,
                 generator: torch.Generator | None = None, velocity_weight: float = 1.0):
        self.windows, self.labels = windows, labels
        self.seed_frames, self.future_frames = seed_frames, future_frames
        self.skeleton, self.fps = skeleton, fps
        self.restart_probability = 1.0 / max(1.0, mean_horizons)
        self.generator = generator
        self.velocity_weight = velocity_weight
        self.features = matching_features(windows, seed_frames, fps, velocity_weight)    # (N, D)
        index = torch.randint(len(windows), (size,), generator=generator)
        self.seeds = windows[index, :seed_frames].clone()                                # (P, T_s, J, 3)
        self.seed_labels = labels[index].clone()
        self.horizons = torch.zeros(size, dtype=torch.long)        # horizons rolled since the last start

    def state(self) -> dict:
        """Return the pool as tensors (for the resume state): seeds, labels, horizons, RNG."""
        state = {'seeds': self.seeds, 'labels': self.seed_labels, 'horizons': self.horizons}
        if self.generator is not None:
            state['rng'] = self.generator.get_state()
        return state

    def load_state(self, state: dict) -> None:
        """Restore :meth:`state` output."""
        self.seeds, self.seed_labels = state['seeds'].clone(), state['labels'].clone()
        self.horizons = state['horizons'].clone()
        if self.generator is not None and 'rng' in state:
            self.generator.set_state(state['rng'])

    @torch.no_grad()
    def advance(self, network, normalizer, num_labels: int) -> None:
        """Roll every pool row one horizon on with ``network``; restart some from real seeds."""
        from motion_synth_node.data.canonical import canonicalize
        from motion_synth_node.predictor import predict_canonical

        device = next(network.parameters()).device
        control = torch.nn.functional.one_hot(self.seed_labels, num_labels).to(device, self.seeds.dtype)
        noise = None            # drawn on the CPU from the pool's RNG, whatever the network's device
        if getattr(network.config, 'noise_dim', 0):
            noise = network.sample_noise(len(self.seeds), 'cpu', self.generator).to(device)
        future = predict_canonical(network, normalizer, self.skeleton, self.seeds.to(device), control,
                                   noise).cpu()                              # as the predictor does
        recent = torch.cat([self.seeds, future], 1)[:, -self.seed_frames:]
        self.seeds, _, _ = canonicalize(recent, self.seed_frames - 1, self.skeleton)
        self.horizons += 1
        reach = (self.seeds - self.seeds[:, :, :1]).norm(dim=-1).amax(dim=(1, 2))        # (P,)
        lost = ~torch.isfinite(reach) | (reach > self.LOST_M)
        restart = lost | (torch.rand(len(self.seeds), generator=self.generator) < self.restart_probability)
        rows = torch.nonzero(restart).flatten()
        if len(rows):
            index = torch.randint(len(self.windows), (len(rows),), generator=self.generator)
            self.seeds[rows] = self.windows[index, :self.seed_frames]
            self.seed_labels[rows] = self.labels[index]
            self.horizons[rows] = 0

    def matched(self, rows: torch.Tensor) -> torch.Tensor:
        """Return (R, T_s + k T_f, J, 3): pool seeds ``rows`` (R,) followed by their matched real futures."""
        seeds, labels = self.seeds[rows], self.seed_labels[rows]
        features = matching_features(seeds, self.seed_frames, self.fps, self.velocity_weight)     # (R, D)
        cost = torch.cdist(features, self.features)                                        # (R, N)
        cost = cost.masked_fill(labels[:, None] != self.labels[None], float('inf'))
        future = self.windows[cost.argmin(dim=1), self.seed_frames:].clone()               # (R, k T_f, J, 3)
        offset = constant_velocity_next(seeds) - future[:, 0]
        ease = (1.0 - torch.arange(future.shape[1], dtype=future.dtype) / self.future_frames).clamp_min(0)
        return torch.cat([seeds, future + ease[None, :, None, None] * offset[:, None]], 1)

    def replace(self, windows: torch.Tensor, labels: torch.Tensor,
                fraction: float) -> tuple[torch.Tensor, torch.Tensor]:
        """Give a random ``fraction`` of batch rows (B, T, J, 3) / (B,) pool seeds and matched futures.

        Returns (windows, labels), new tensors (the inputs themselves when no row is chosen).
        """
        chosen = torch.nonzero(torch.rand(len(windows), generator=self.generator) < fraction).flatten()
        if not len(chosen):
            return windows, labels
        pool = torch.randperm(len(self.seeds), generator=self.generator)[:len(chosen)]
        chosen = chosen[:len(pool)]
        windows, labels = windows.clone(), labels.clone()
        windows[chosen] = self.matched(pool)
        labels[chosen] = self.seed_labels[pool]
        return windows, labels
