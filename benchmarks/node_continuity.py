"""Continuity where horizons meet: the Synthesizer fed the real walk clip, with and without blending.

    .venv/bin/python benchmarks/node_continuity.py [--checkpoint PATH] [--out benchmarks/node_continuity.json]

Offline (no ROS, simulated clock): the walk clip streams in at 30 Hz for 20 s
(cycles continued), a horizon is generated every second from the latest real
second, and the played frames are compared: the largest joint step (mm per
frame) at the first frame of each horizon against the steps inside horizons,
and the real clip's own steps.
"""
import argparse
import json
from pathlib import Path

import numpy as np
import torch

from motion_synth_node.seed_publisher import ClipLoop, find_clip
from motion_synth_node.synthesizer import Synthesizer, load_synthesis_predictor

HERE = Path(__file__).resolve().parent


def run(predictor, blend_frames, max_blend_m, seconds=20, random_seed=0):
    clock = {'now': 0.0}
    synth = Synthesizer(predictor, blend_frames=blend_frames, max_blend_m=max_blend_m, default_label='walk',
                        clock=lambda: clock['now'], random_seed=random_seed)
    frames = ClipLoop(find_clip('', 'walk'))
    fps = predictor.fps
    played, boundaries, real = [], [], []
    synth.next_horizon(now=0.0)                                 # start-up horizon from the stored seed
    for second in range(seconds):
        for index in range(int(fps)):
            clock['now'] = second + index / fps
            frame = frames.next()
            real.append(frame)
            synth.push_seed(frame, stamp=clock['now'])
        horizon = synth.next_horizon(now=clock['now'])
        boundaries.append(len(played))
        played.extend(horizon.frames[0])
    played = np.stack(played)
    steps = np.linalg.norm(np.diff(played, axis=0), axis=-1).max(axis=-1) * 1e3       # (F-1,) mm
    joins = np.array(boundaries[1:]) - 1                       # step into the first frame of each horizon
    inside = np.setdiff1d(np.arange(len(steps)), joins)
    real_steps = np.linalg.norm(np.diff(np.stack(real), axis=0), axis=-1).max(axis=-1) * 1e3
    return {'blend_frames': blend_frames, 'max_blend_m': max_blend_m,
            'join_step_mm': {'mean': round(float(steps[joins].mean()), 1),
                             'max': round(float(steps[joins].max()), 1)},
            'inside_step_mm': {'mean': round(float(steps[inside].mean()), 1),
                               'p95': round(float(np.percentile(steps[inside], 95)), 1)},
            'real_clip_step_mm': {'mean': round(float(real_steps.mean()), 1),
                                  'max': round(float(real_steps.max()), 1)}}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--checkpoint', default='')
    parser.add_argument('--out', default=str(HERE / 'node_continuity.json'))
    args = parser.parse_args()
    torch.set_num_threads(1)
    predictor = load_synthesis_predictor(args.checkpoint, num_threads=1)
    results = {
        'command': '.venv/bin/python benchmarks/node_continuity.py'
                   + (f' --checkpoint {args.checkpoint}' if args.checkpoint else ''),
        'model': {'name': predictor.name, 'checkpoint': args.checkpoint or 'shipped default'},
        'runs': [run(predictor, blend, limit) for blend, limit in ((0, 0.5), (6, 0.5), (6, 2.0), (9, 2.0))],
    }
    Path(args.out).write_text(json.dumps(results, indent=2) + '\n')
    print(json.dumps(results, indent=2))


if __name__ == '__main__':
    main()
