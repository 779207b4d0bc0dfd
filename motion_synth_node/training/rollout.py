"""Differentiable autoregressive rollouts: generated windows become the next seed.

Each generated window is predicted in the canonical frame of its own seed
(re-canonicalised on the seed's last frame with ``canonicalize``) and mapped
back to the frame of the data window, so the next seed is the last T_s frames
of everything so far, exactly as at inference.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import torch

from motion_synth_node.data.canonical import canonicalize, to_local, to_world


@dataclass
class Rollout:
    """k generated windows, stacked window-major along the batch (k B, ...), metres.

    Attributes:
        seed: (kB, T_s, J, 3) the seed of each window, canonical on its last frame.
        future: (kB, T_f, J, 3) generated, same frame as ``seed``.
        target: (kB, T_f, J, 3) the real future in that same frame.
        reference: (kB, 1, J, 3) the real first seed frame of the data window in that frame
            (the skeleton-loss reference, so bone lengths cannot drift over windows).
        real: (kB, T_s + T_f, J, 3) the real window k, canonical on its own last seed frame.
        control: (kB, L) control of each row.
        generated: (B, k T_f, J, 3) generated frames in the data window's frame (with their
            gradients, also where ``detach`` cut them between windows).
        start: (B, T_s, J, 3) the first seed as the rollout began (the data's plus any ``seed_offset``).

    """

    seed: torch.Tensor
    future: torch.Tensor
    target: torch.Tensor
    reference: torch.Tensor
    real: torch.Tensor
    control: torch.Tensor
    generated: torch.Tensor
    start: torch.Tensor


def rollout(network, windows: torch.Tensor, control: torch.Tensor, normalizer, skeleton, seed_frames: int,
            future_frames: int, num_windows: int, detach: bool = False,
            seed_offset: torch.Tensor | None = None) -> Rollout:
    """Generate ``num_windows`` futures autoregressively from the first seed of ``windows``.

    Args:
        network: seed (B, T_s, J, 3) normalised, control (B, L) -> future (B, T_f, J, 3) normalised.
        windows: (B, T_s + k T_f, J, 3) real data windows, metres, canonical on frame T_s - 1.
        control: (B, L) label weights.
        normalizer: the dataset Normalizer (normalises (..., J, 3)).
        skeleton: the joint topology (heading joints for re-canonicalisation).
        seed_frames: T_s.
        future_frames: T_f.
        num_windows: k.
        detach: stop gradients flowing from one window into the next.
        seed_offset: (B, 1, J, 3) metres added to every frame of the first seed (a perturbed pose
            the network has to bring back to the real future); targets, references and the real
            windows stay the data's.

    """
    history = windows[:, :seed_frames] if seed_offset is None else windows[:, :seed_frames] + seed_offset
    start_seed, generated_windows = history, []
    parts = {name: [] for name in ('seed', 'future', 'target', 'reference', 'real')}
    for k in range(num_windows):
        start = seed_frames + k * future_frames
        seed, origin, yaw = canonicalize(history[:, -seed_frames:], seed_frames - 1, skeleton)
        future = normalizer.denormalize(network(normalizer.normalize(seed), control))
        parts['seed'].append(seed)
        parts['future'].append(future)
        parts['target'].append(to_local(windows[:, start:start + future_frames], origin, yaw))
        parts['reference'].append(to_local(windows[:, :1], origin, yaw))
        real, _, _ = canonicalize(windows[:, start - seed_frames:start + future_frames], seed_frames - 1,
                                  skeleton)
        parts['real'].append(real)
        generated = to_world(future, origin, yaw)
        generated_windows.append(generated)                        # the critic of the whole rollout's
        history = torch.cat([history, generated.detach() if detach else generated], dim=1)
    return Rollout(**{name: torch.cat(values) for name, values in parts.items()},
                   control=control.repeat(num_windows, 1), generated=torch.cat(generated_windows, dim=1),
                   start=start_seed)


def best_of(roll: Rollout, samples: int, num_windows: int, row_weight: torch.Tensor | None = None) -> Rollout:
    """Keep, per data row, the one of ``samples`` rollouts nearest its real future (the variety loss).

    ``roll`` was generated from the data rows repeated ``samples`` times along the batch (sample-major:
    row b of sample s is s B + b), each with its own noise. The kept sample of a row is the one
    whose futures, over all k windows, have the least mean squared error to the real ones; rows
    whose ``row_weight`` (B,) is 0 (no ground truth) keep sample 0. Returns the k B rows of an
    ordinary rollout of B rows, with the gradients of the kept samples only (Gupta et al. 2018,
    Social GAN: the reconstruction of the best of k samples lets the noise pick among the possible
    futures instead of the network averaging them).
    """
    batch = roll.start.shape[0] // samples
    error = ((roll.future - roll.target) ** 2).mean(dim=(1, 2, 3)).view(num_windows, samples, batch).mean(0)
    if row_weight is not None:
        error = torch.where(row_weight[None] > 0, error, torch.zeros_like(error))
    kept = error.argmin(dim=0)                                                            # (B,)
    rows = torch.arange(batch, device=kept.device)

    def windowed(value):           # (k S B, ...) -> (k B, ...), the kept sample of each row
        picked = value.view(num_windows, samples, batch, *value.shape[1:])[:, kept, rows]      # (k, B, ...)
        return picked.reshape(num_windows * batch, *picked.shape[2:])

    def whole(value):              # (S B, ...) -> (B, ...)
        return value.view(samples, batch, *value.shape[1:])[kept, rows]

    def kept_rows(name):           # generated and start have one row per data row, the rest one per window
        return (whole if name in ('generated', 'start') else windowed)(getattr(roll, name))

    return Rollout(**{field.name: kept_rows(field.name) for field in fields(Rollout)})
