"""Quick held-out numbers for trained checkpoints vs zero-velocity (the model card's table).

    .venv/bin/python benchmarks/train_heldout_quick.py NAME=CHECKPOINT ... [--out FILE.json]

MPJPE (mm) of the first predicted window at 67 / 333 / 1000 ms on the val and test windows of
config/data/pybullet.yaml (held-out takes), and the bone-length error and motion energy of a
10 s autoregressive rollout from every label's stored seed window. The full evaluation (joint
angles, recogniser, 30 s rollouts) is `motion-synth evaluate`.
"""
import argparse
import json
from pathlib import Path

import numpy as np
import torch

from motion_synth_node.checkpoint import load_predictor
from motion_synth_node.predictor import ZeroVelocityPredictor
from motion_synth_node.training.samples import rollout_predictor
from motion_synth_node.training.trainer import load_dataset

REPO = Path(__file__).resolve().parents[1]
HORIZONS_MS = (67, 333, 1000)


def evaluate(predictor, dataset):
    row = {}
    for split in ('val', 'test'):
        data = dataset.split(split)
        seeds = data.windows[:, :dataset.seed_frames]
        target = data.windows[:, dataset.seed_frames:dataset.seed_frames + dataset.future_frames]
        control = np.eye(len(dataset.label_names), dtype=np.float32)[data.labels]
        future = predictor.predict(seeds, control, generator=torch.Generator().manual_seed(0))
        error = np.linalg.norm(future - target, axis=-1).mean(axis=(0, 2)) * 1000
        for ms in HORIZONS_MS:
            row[f'{split}_mpjpe_mm_{ms}ms'] = round(float(error[round(ms * dataset.fps / 1000) - 1]), 1)
    labels = dataset.label_names
    seeds = np.stack([predictor.seed_windows[label] for label in labels])
    control = np.eye(len(labels), dtype=np.float32)
    windows = int(np.ceil(10 * dataset.fps / dataset.future_frames))
    motion = rollout_predictor(predictor, seeds, control, windows, generator=torch.Generator().manual_seed(0))
    bones = dataset.skeleton.bone_lengths(motion)
    reference = dataset.skeleton.bone_lengths(seeds).mean(axis=1, keepdims=True)
    row['bone_error_pct_10s'] = round(float(np.abs(bones - reference).mean() / reference.mean() * 100), 3)
    speed = np.linalg.norm(np.diff(motion[:, dataset.seed_frames:], axis=1), axis=-1).mean()
    real_speed = np.linalg.norm(np.diff(dataset.split('train').windows, axis=1), axis=-1).mean()
    row['speed_ratio_to_real_10s'] = round(float(speed / real_speed), 3)
    return row


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('models', nargs='+', metavar='NAME=CHECKPOINT')
    parser.add_argument('--out', default=str(REPO / 'benchmarks' / 'train_heldout_quick.json'))
    args = parser.parse_args()
    torch.set_num_threads(1)
    dataset = load_dataset(str(REPO / 'config/data/pybullet.yaml'), progress=False)
    rows = {}
    first = None
    for item in args.models:
        name, path = item.split('=', 1)
        predictor = load_predictor(path)
        first = first or predictor
        rows[name] = {'checkpoint': path, **evaluate(predictor, dataset)}
        print(name, json.dumps(rows[name]))
    zero = ZeroVelocityPredictor(dataset.skeleton, dataset.label_names, dataset.fps, dataset.seed_frames,
                                 dataset.future_frames, first.seed_windows)
    rows['zero_velocity'] = evaluate(zero, dataset)
    print('zero_velocity', json.dumps(rows['zero_velocity']))
    Path(args.out).write_text(json.dumps(rows, indent=2) + '\n')


if __name__ == '__main__':
    main()
