"""Seconds per training step (warm-up / adversarial, GAN and LSTM) and predictor latency per 1 s horizon.

    .venv/bin/python benchmarks/train_step_cost.py [--threads 2] [--steps 20] [--out FILE.json]

The machine is shared: the JSON records the load average next to every timing.
"""
import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from motion_synth_node.training.config import load_train_config
from motion_synth_node.training.trainer import Trainer, load_dataset

REPO = Path(__file__).resolve().parents[1]


def time_steps(trainer, steps, warmup):
    trainer.config['training']['warmup_steps'] = 10**9 if warmup else 0
    trainer.train_step()                       # first step pays one-off initialisation
    start = time.perf_counter()
    for _ in range(steps):
        trainer.train_step()
    return (time.perf_counter() - start) / steps


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--steps', type=int, default=20)
    parser.add_argument('--out', default=str(REPO / 'benchmarks' / 'train_step_cost.json'))
    args = parser.parse_args()
    dataset = load_dataset(str(REPO / 'config/data/pybullet.yaml'), progress=False)
    results = {'threads': args.threads, 'steps': args.steps, 'cpu_count': os.cpu_count(), 'rows': []}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ('attention_wgan_gp', 'wgan_gp_no_attention', 'lstm'):
            config = load_train_config(REPO / 'config/train' / f'{name}.yaml',
                                       [f'training.num_threads={args.threads}'])
            trainer = Trainer(config, dataset, tmp, progress=False)
            row = {'config': name, 'load_before': os.getloadavg()[0]}
            row['s_per_warmup_step'] = time_steps(trainer, args.steps, warmup=True)
            if trainer.critic is not None:
                row['s_per_adversarial_step'] = time_steps(trainer, args.steps, warmup=False)
            torch.set_num_threads(1)
            predictor = trainer.predictor()
            label = predictor.label_names[0]
            seed, control = predictor.seed_windows[label][None], predictor.label_vector(label)[None]
            predictor.predict(seed, control)
            start = time.perf_counter()
            for _ in range(20):
                predictor.predict(seed, control)
            row['ms_per_1s_horizon_1_thread'] = (time.perf_counter() - start) / 20 * 1000
            row['load_after'] = os.getloadavg()[0]
            results['rows'].append(row)
            print(json.dumps(row))
    Path(args.out).write_text(json.dumps(results, indent=2) + '\n')
    print(f'wrote {args.out}', np.round(os.getloadavg(), 2))


if __name__ == '__main__':
    main()
