"""Held-out error split into where the body goes (root) and the pose about it, for checkpoints and priors.

    .venv/bin/python benchmarks/root_error_split.py [CHECKPOINT ...]   # 'default' = the shipped model

On the held-out windows of ``motion-synth evaluate`` (config/data/pybullet.yaml, test split), per
predicted frame: the root (pelvis) position error, the root-relative pose error (mean over joints of
the pose with its root subtracted) and the full MPJPE, in mm, at 3 / 6 / 12 / 18 / 30 frames (100 /
200 / 400 / 600 / 1000 ms). Besides the checkpoints: the last seed pose held (zero velocity), the
root moved on at the velocity of its last k frames (k = 1, 10, 29), and the ``turn`` prior alone
(:func:`motion_synth_node.models.priors.turn_continuation`). Prints a Markdown table.
"""
from __future__ import annotations

import sys

import numpy as np
import torch

from motion_synth_node.checkpoint import load_predictor
from motion_synth_node.evaluation.evaluate import EvalConfig, load_eval_data
from motion_synth_node.models.priors import turn_continuation

FRAMES = (3, 6, 12, 18, 30)


def split(predicted: np.ndarray, truth: np.ndarray) -> str:
    """Return 'root / relative / all' mm at FRAMES of (N, T, J, 3) predictions against the truth."""
    root = np.linalg.norm(predicted[..., 0, :] - truth[..., 0, :], axis=-1).mean(0)
    relative = np.linalg.norm((predicted - predicted[..., :1, :]) - (truth - truth[..., :1, :]),
                              axis=-1).mean((0, 2))
    full = np.linalg.norm(predicted - truth, axis=-1).mean((0, 2))
    return ' | '.join(f'{root[f - 1] * 1e3:.0f} / {relative[f - 1] * 1e3:.0f} / {full[f - 1] * 1e3:.0f}'
                      for f in FRAMES)


def main(checkpoints: list[str]) -> None:
    data = load_eval_data(EvalConfig(), data_config='config/data/pybullet.yaml')
    seeds, frames = data.seed_frames, data.step_frames
    seed = data.windows[:, :seeds].astype(np.float32)
    truth = data.windows[:, seeds:seeds + frames]
    rows = [('zero velocity', np.repeat(seed[:, -1:], frames, axis=1))]
    steps = np.arange(1, frames + 1)[None, :, None, None]
    for k in (1, 10, 29):
        velocity = (seed[:, -1, 0] - seed[:, -1 - k, 0]) / k * np.array([1, 1, 0])
        rows.append((f'root at its last-{k}-frame velocity', seed[:, -1:] + steps * velocity[:, None, None]))
    prior = turn_continuation(torch.from_numpy(seed).double(), frames, data.skeleton.heading_joints)
    rows.append(('turn prior alone', prior.numpy()))
    control = np.eye(len(data.label_names), dtype=np.float32)[data.labels]
    for path in checkpoints:
        predictor = load_predictor(None if path == 'default' else path)
        generator = torch.Generator().manual_seed(0)
        rows.append((path, predictor.predict(seed, control, generator=generator)))
    print(f'{len(seed)} held-out windows; each cell: root / root-relative pose / MPJPE (mm)\n')
    print('| prediction | ' + ' | '.join(f'{f * 1000 // 30} ms' for f in FRAMES) + ' |')
    print('|---|' + '---|' * len(FRAMES))
    for name, predicted in rows:
        print(f'| {name} | {split(predicted, truth)} |')


if __name__ == '__main__':
    main(sys.argv[1:])
