"""Held-out accuracy of the action recogniser by training settings and seed (docs/evaluation.md).

    .venv/bin/python benchmarks/recognizer_heldout.py [--set steps=600 --set ensemble=3] \
        [--seeds 0 1 2] [--out benchmarks/recognizer_heldout.json]

Trains the recogniser of ``config/eval/default.yaml`` (``--set`` overrides its keys) on the real
training windows of ``config/data/pybullet.yaml`` once per seed, as ``motion-synth evaluate`` does,
and reports its accuracy on the held-out windows (every ``recognizer_stride`` frames) per label.
With ``--out`` the result is added to that JSON under the settings' name.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from motion_synth_node.config_file import parse_override
from motion_synth_node.evaluation import evaluate as ev
from motion_synth_node.evaluation.cli import load_eval_config
from motion_synth_node.evaluation.recognizer import RecognizerConfig, train_recognizer

REPO = Path(__file__).resolve().parents[1]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = load_eval_config(str(REPO / 'config' / 'eval' / 'default.yaml'))
    settings = dict(config.recognizer)
    for item in args.set:
        key, value = parse_override(item)
        settings['.'.join(key)] = value
    data = ev.load_eval_data(config, data_config=str(REPO / 'config' / 'data' / 'pybullet.yaml'))
    runs = []
    for seed in args.seeds:
        start = time.perf_counter()
        recognizer = train_recognizer(data.train_windows, data.train_labels, data.skeleton, data.label_names,
                                      RecognizerConfig.from_dict({**settings, 'seed': seed}), progress=False)
        seconds = time.perf_counter() - start
        correct = recognizer.predict_sequence(data.windows, config.recognizer_stride) == data.labels[:, None]
        per_label = {data.label_names[k]: round(float(correct[data.labels == k].mean()), 3)
                     for k in np.unique(data.labels)}
        runs.append({'seed': seed, 'accuracy': round(float(correct.mean()), 3), 'per_label': per_label,
                     'train_s': round(seconds, 1)})
        print(json.dumps(runs[-1]))
    name = f'steps {settings["steps"]} x ensemble {settings["ensemble"]}'
    if args.out:
        path = Path(args.out)
        document = json.loads(path.read_text()) if path.is_file() else {
            'command': '.venv/bin/python benchmarks/recognizer_heldout.py [--set KEY=VALUE] --out FILE',
            'held_out': data.summary.get('takes'), 'results': {}}
        document['results'][name] = runs
        path.write_text(json.dumps(document, indent=1) + '\n')


if __name__ == '__main__':
    main()
