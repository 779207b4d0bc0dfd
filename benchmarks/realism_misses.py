"""Why the served default misses where it misses: loop lengths, near-still source frames, get-up windows.

    .venv/bin/python benchmarks/realism_misses.py [--out benchmarks/realism_misses.json]

Backs the explanations of docs/MODEL_CARD.md ("Missed, with the numbers") and docs/model_history.md
("Seam misses and loop lengths"):
- per label, the real-playback loop of the shipped model's motion database (frames, and whether it is
  a whole number of 1 s horizons, so that every seam falls on the same phases);
- per label, the smallest mean joint step between two neighbouring frames of its loop (mm): a
  near-still frame of the source clip (roll's first two frames);
- for the get-ups, the recogniser's label of every window (every 10 frames) over 5-10 s of the
  served rollout from the own seed (``out/realism_recognizer.safetensors``, as
  ``benchmarks/realism_shipped.py`` trains and keeps it).
"""
import argparse
import sys
from pathlib import Path

import bench_io
import numpy as np
import torch

from motion_synth_node.evaluation.recognizer import ActionRecognizer
from motion_synth_node.synthesizer import Synthesizer, load_synthesis_predictor

REPO = Path(__file__).resolve().parents[1]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--recognizer', default=str(REPO / 'out' / 'realism_recognizer.safetensors'))
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    torch.set_num_threads(1)
    predictor = load_synthesis_predictor('')
    db = predictor.motion_db
    horizon = predictor.future_frames
    loops = {}
    for row in db.segments:
        label, first, stop, cycle = db.label_names[row[0]], int(row[2]), int(row[3]), int(row[5])
        one_shot = stop - first < cycle
        frames = db.frames[first:first + cycle + 1]
        steps = np.linalg.norm(np.diff(frames, axis=0), axis=-1).mean(-1) * 1e3
        loops[label] = {'loop_frames': cycle, 'one_shot': bool(one_shot),
                        'whole_horizons': cycle % horizon == 0,
                        'smallest_step_mm': round(float(steps.min()), 1),
                        'mean_step_mm': round(float(steps.mean()), 1)}
    recognizer = ActionRecognizer.load(Path(args.recognizer))
    getups = {}
    for label in ('getup_facedown', 'getup_faceup'):
        synthesizer = Synthesizer(predictor, num_streams=1, random_seed=0)
        synthesizer.set_label(label)
        synthesizer.reset()
        frames = np.concatenate([synthesizer.next_horizon(now=0.0).frames[0] for _ in range(10)])
        part = frames[5 * horizon:10 * horizon]
        predicted = recognizer.predict_sequence(part[None], 10)[0]
        names = [[*recognizer.label_names, 'still'][i] for i in predicted]     # the last class: no action
        getups[label] = {'windows': names, 'right': int(sum(name == label for name in names)),
                         'read_as': {name: names.count(name) for name in sorted(set(names))}}
    results = {'command': bench_io.command('realism_misses.py'), 'machine': bench_io.machine(),
               'horizon_frames': horizon, 'loops': loops, 'getup_windows': getups}
    bench_io.emit(results, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
