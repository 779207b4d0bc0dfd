"""Where a bare network's long rollout goes wrong: the root's travel, the limbs, or the pose's height.

    .venv/bin/python benchmarks/rollout_root_speed.py CHECKPOINT [--seconds 30] [--out FILE.json]

CHECKPOINT "default" is the shipped model. From each stored seed window (one per
label) the predictor's own autoregressive rollout (evaluation.rollout, no
synthesizer, no guards) runs ``--seconds``; reported per label and second: the
root's ground speed (m/s), the limb speed (joints relative to the root, m/s), the
height of the lowest joint (m: the feet leave the floor when the pose folds up) and
the pelvis (root) height, against the seed window's own. The own-capture model of benchmarks/own_mocap.md
is OUT/gan/model.safetensors of ``bash benchmarks/own_mocap.sh OUT``.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from motion_synth_node.checkpoint import load_predictor
from motion_synth_node.evaluation.rollout import rollout


def speeds(frames: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(B, T - 1) root ground speed and limb speed (m/s) of frames (B, T, J, 3)."""
    root = np.linalg.norm(np.diff(frames[:, :, 0, :2], axis=1), axis=-1) * fps
    relative = frames - frames[:, :, :1]
    limbs = np.linalg.norm(np.diff(relative, axis=1), axis=-1).mean(-1) * fps
    return root, limbs


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('checkpoint')
    parser.add_argument('--seconds', type=int, default=30)
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    predictor = load_predictor(None if args.checkpoint == 'default' else args.checkpoint, num_threads=1)
    labels = sorted(predictor.seed_windows)
    seeds = np.stack([predictor.seed_windows[label] for label in labels])
    controls = np.stack([predictor.label_vector(label) for label in labels])
    fps = predictor.fps
    frames = rollout(predictor, seeds, controls, int(args.seconds * fps),
                     generator=torch.Generator().manual_seed(0))
    root, limbs = speeds(frames, fps)
    seed_root, seed_limbs = speeds(seeds, fps)
    lowest, seed_lowest = frames[..., 2].min(-1), seeds[..., 2].min(-1)                 # (B, T) metres
    second = int(round(fps))

    def per_second_of(values, row):
        return [round(float(values[row, s * second:(s + 1) * second].mean()), 2) for s in range(args.seconds)]

    per_second = {label: {'seed_root_m_s': round(float(seed_root[row].mean()), 2),
                          'seed_limbs_m_s': round(float(seed_limbs[row].mean()), 2),
                          'seed_lowest_joint_m': round(float(seed_lowest[row].mean()), 2),
                          'seed_pelvis_m': round(float(seeds[row, :, 0, 2].mean()), 2),
                          'root_m_s': per_second_of(root, row),
                          'limbs_m_s': per_second_of(limbs, row),
                          'lowest_joint_m': per_second_of(lowest, row),
                          'pelvis_m': per_second_of(frames[:, :, 0, 2], row)}
                  for row, label in enumerate(labels)}
    result = {'command': ' '.join(['.venv/bin/python', 'benchmarks/rollout_root_speed.py', *sys.argv[1:]]),
              'checkpoint': args.checkpoint, 'seconds': args.seconds, 'labels': per_second}
    text = json.dumps(result, indent=1) + '\n'
    if args.out:
        Path(args.out).write_text(text)
    for label, row in per_second.items():
        print(f'{label:16s} root {row["seed_root_m_s"]:5.2f} (seed) -> {row["root_m_s"][0]:5.2f} (1 s) -> '
              f'{row["root_m_s"][-1]:6.2f} m/s ({args.seconds} s); limbs {row["seed_limbs_m_s"]:.2f} -> '
              f'{row["limbs_m_s"][0]:.2f} -> {row["limbs_m_s"][-1]:.2f}; lowest joint '
              f'{row["seed_lowest_joint_m"]:.2f} -> {row["lowest_joint_m"][0]:.2f} -> '
              f'{row["lowest_joint_m"][-1]:.2f} m, pelvis {row["seed_pelvis_m"]:.2f} -> '
              f'{row["pelvis_m"][-1]:.2f} m')


if __name__ == '__main__':
    main()
