"""Where the served motion comes from: each label's served horizons by source, from its own stored seed.

    nice -n 10 .venv/bin/python benchmarks/served_sources.py OUT.json [--horizons 60] \
        [--variant NAME:KEY=VALUE ...]

Rolls the shipped default through the ``Synthesizer`` (one stream, the label's stored seed, noise seed 0)
for ``--horizons`` horizons per label and counts each horizon's source: ``feedback`` (the network
continuing its own output), ``matched`` (the network from the nearest real window, after a switch or a
drift), ``real_motion`` (real playback, the last resort) and ``stored_seed`` (the first horizon). Each
``--variant`` adds a count under other Synthesizer options (repeat a NAME to set several).
"""
from __future__ import annotations

import argparse
import json
from collections import Counter

import torch

from motion_synth_node.checkpoint import load_predictor
from motion_synth_node.config_file import parse_named_overrides
from motion_synth_node.synthesizer import Synthesizer


def count_sources(predictor, horizons: int, options: dict) -> dict:
    """Return {'total': source -> horizons, 'per_label': label -> source -> horizons}."""
    total, per_label = Counter(), {}
    for label in predictor.label_names:
        synth = Synthesizer(predictor, default_label=label, random_seed=0, clock=lambda: 0.0, **options)
        counts = Counter(synth.next_horizon(now=0.0).sources[0] for _ in range(horizons))
        per_label[label] = dict(counts)
        total.update(counts)
    return {'options': options, 'total': dict(total), 'per_label': per_label}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('out')
    parser.add_argument('--horizons', type=int, default=60)
    parser.add_argument('--variant', action='append', default=[], metavar='NAME:KEY=VALUE')
    args = parser.parse_args()
    torch.set_num_threads(1)
    variants = {'default': {}, **parse_named_overrides(args.variant, 'pose60:max_pose_distance_m=0.06')}
    predictor = load_predictor()
    result = {'command': 'benchmarks/served_sources.py ' + ' '.join(
        [args.out, '--horizons', str(args.horizons), *[f'--variant {v}' for v in args.variant]]),
        'horizons_per_label': args.horizons, 'variants': {}}
    for name, options in variants.items():
        result['variants'][name] = count_sources(predictor, args.horizons, options)
        print(name, result['variants'][name]['total'], flush=True)
    with open(args.out, 'w') as handle:
        json.dump(result, handle, indent=1)


if __name__ == '__main__':
    main()
