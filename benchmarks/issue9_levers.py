"""Issue 9 levers: realism of the served motion with the run-time guards off and on, and training ablations.

    # the shipped model, guards off (bare network) and on, 10 s and 60 s:
    nice -n 10 .venv/bin/python benchmarks/issue9_levers.py measure --seconds 10 60
    # reduced training ablations (each lever alone on the default recipe, REDUCED_STEPS steps), then measure:
    nice -n 10 .venv/bin/python benchmarks/issue9_levers.py train --runs /tmp/issue9_runs --jobs 6
    nice -n 10 .venv/bin/python benchmarks/issue9_levers.py measure --runs /tmp/issue9_runs --seconds 10 60 \
        --switch-from walk
    # (the runs' databases first made alike: scripts/add_motion_db.py RUN/model.safetensors
    #  --data config/data/pybullet.yaml, so the served rows differ only by the network)

Measured with the realism evaluation of ``motion-synth evaluate``
(``evaluation/realism.py``, definitions in docs/evaluation.md): the served
path (the ROS-free Synthesizer the node runs, simulated clock, no input), each
label from its own stored seed window and 2 s after a switch from walk, run,
punch and dance_a; the last half of each rollout against the real training
frames of the label (nearest-pose distance, speed, pelvis-height and seam step
ratios, independent recogniser). Variant ``served``: the guards as shipped;
``bare``: ``motion_matching=False``, the network alone.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch

from motion_synth_node.checkpoint import load_predictor

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DEFAULT_CONFIG = REPO / 'config' / 'train' / 'attention_wgan_gp.yaml'
REDUCED_STEPS = 300
REDUCED = [f'training.steps={REDUCED_STEPS}', 'training.warmup_steps=200',
           'loss.reconstruction_decay_steps=50',
           'training.sample_every=0', 'training.checkpoint_every=300', 'training.num_threads=1']
#: one row per lever: name -> --set overrides on top of the reduced default recipe
VARIANTS = {
    'baseline': [],
    'B_seam_velocity': ['loss.blend_form=velocity'],
    'C_control_swap': ['training.control_swap_fraction=0.25'],
    'C_transitions': ['training.transition_fraction=0.25'],
    'D_long_rollout': [f'data={REPO / "config" / "data" / "pybullet_long.yaml"}',
                       'training.rollout_windows=3',
                       'training.critic_long=true'],
    'E_augment': [f'data={REPO / "config" / "data" / "pybullet_augment.yaml"}', 'training.body_scale=0.15'],
}
SUMMARY_KEYS = ('pose_mm', 'speed_ratio', 'pelvis_ratio', 'seam_ratio', 'recognizer_ratio')


class Realism:
    """The evaluation's real data, recogniser and realism reference, built once."""

    def __init__(self, recognizer_path: Path):
        from motion_synth_node.evaluation.cli import load_eval_config, obtain_recognizer
        from motion_synth_node.evaluation.evaluate import build_references, load_eval_data

        self.config = load_eval_config(REPO / 'config' / 'eval' / 'default.yaml')
        self.data = load_eval_data(self.config, data_config=str(REPO / 'config' / 'data' / 'pybullet.yaml'))
        self.recognizer = obtain_recognizer(recognizer_path, self.data, self.config, progress=False)
        self.references = build_references(self.data, self.recognizer, self.config)

    def measure(self, predictor, seconds, switch_from=None) -> dict:
        """Return {variant: {summary, failing rows}} for the served (guards) and bare variants."""
        from motion_synth_node.evaluation.realism import OWN, SWITCH, RealismConfig, evaluate_realism

        chosen_sources = {'switch_from': list(switch_from)} if switch_from else {}
        config = RealismConfig.from_dict({**self.config.realism, **chosen_sources, 'seconds': list(seconds),
                                          'synthesizer_options': {},
                                          'variants': {'bare': {'motion_matching': False}}})
        results = evaluate_realism(predictor, self.references.realism, self.recognizer, config)
        out = {}
        for variant, rows in results.items():
            summary = {}
            for condition in (OWN, SWITCH):
                for length in config.lengths(condition):
                    chosen = [row for row in rows
                              if row['condition'] == condition and row['seconds'] == length]
                    tag = f'{condition}@{length:g}s'
                    for key in SUMMARY_KEYS:
                        values = np.array([row[key] for row in chosen], float)
                        values = values[np.isfinite(values)]
                        summary[f'{key}_{tag}'] = round(float(np.median(values)), 3) if values.size else None
                    summary[f'pass_{tag}'] = f'{sum(row["pass"] for row in chosen)}/{len(chosen)}'
            failing = [{key: (round(row[key], 3) if isinstance(row[key], float) else row[key])
                        for key in ('condition', 'source', 'label', 'seconds', *SUMMARY_KEYS)}
                       for row in rows if not row['pass']]
            out[variant] = {'summary': summary, 'failing': failing}
        out['horizon_sources'] = horizon_sources(predictor)
        out['horizon_cost'] = horizon_cost(predictor)
        extra = predictor.metadata.get('extra', {}).get('eval', {})
        out['training_eval'] = {key: round(extra[key], 1) for key in (
            'test_mm_first_frame', 'test_mm_mean', 'test_mm_last_frame') if key in extra}
        return out


def horizon_sources(predictor, horizons: int = 30) -> dict:
    """Where the served horizons came from (own seed, every label, after the first): share per source.

    ``feedback``: the network continuing its own output; ``matched``: the network from a
    matched real window (a guard re-anchored it); ``real_motion``: the database's real
    continuation (the last-resort guard); the bare network is all ``feedback``.
    """
    from collections import Counter

    from motion_synth_node.synthesizer import Synthesizer

    labels = predictor.label_names
    synth = Synthesizer(predictor, num_streams=len(labels), random_seed=0, clock=lambda: 0.0)
    for stream, label in enumerate(labels):
        synth.set_label(label, stream=stream)
        synth.reset(stream=stream)
    synth.next_horizon(now=0.0)
    total, per_label = Counter(), {label: Counter() for label in labels}
    for _ in range(horizons - 1):
        for label, source in zip(labels, synth.next_horizon(now=0.0).sources, strict=True):
            total[source] += 1
            per_label[label][source] += 1
    count = sum(total.values())
    return {'all': {source: round(value / count, 3) for source, value in sorted(total.items())},
            'per_label': {label: dict(sorted(values.items())) for label, values in per_label.items()}}


def horizon_cost(predictor, calls: int = 30) -> dict:
    """Wall time (ms) of one served horizon (one stream, one thread), guards off and on, per label."""
    from motion_synth_node.synthesizer import Synthesizer

    result = {}
    for guards in (False, True):
        for label in ('walk', 'kick', 'run'):
            synth = Synthesizer(predictor, default_label=label, random_seed=0, clock=lambda: 0.0,
                                motion_matching=guards)
            synth.next_horizon(now=0.0)
            times = []
            for _ in range(calls):
                start = time.perf_counter()
                synth.next_horizon(now=0.0)
                times.append(time.perf_counter() - start)
            result[f'guards_{"on" if guards else "off"}/{label}'] = {
                'median_ms': round(1000 * float(np.median(times)), 1), 'max_ms': round(1000 * max(times), 1)}
    return result


def train(runs: Path, jobs: int, names):
    """Train every variant (reduced) into ``runs/<name>``; skip finished ones."""
    def one(name):
        out = runs / name
        if (out / 'model.safetensors').is_file():
            return name, 'reused', 0.0
        sets = [part for item in [*REDUCED, *VARIANTS[name]] for part in ('--set', item)]
        start = time.time()
        log = (runs / f'{name}.log').open('w')
        subprocess.run(['nice', '-n', '10', sys.executable, '-m', 'motion_synth_node.cli', 'train',
                        str(DEFAULT_CONFIG), '--out', str(out), '--no-progress', '--overwrite', *sets],
                       check=True, stdout=log, stderr=subprocess.STDOUT)
        return name, 'trained', round(time.time() - start, 1)

    runs.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(jobs) as pool:
        for name, status, wall in pool.map(one, names):
            print(f'{name}: {status} {wall} s', flush=True)
            (runs / f'{name}.wall_s').write_text(str(wall))


def markdown(result: dict) -> str:
    """Return the ablation table (one row per model and variant) of a measure result."""
    lines = ['# Issue 9 levers: ablation rows', '', f'Command: `{result["command"]}`', '',
             f'Machine: {result["machine"]}.', '']
    reduced = result.get('reduced_training')
    if reduced:
        lines += [f'Reduced training: {reduced["steps"]} steps ({", ".join(reduced["overrides"])}), '
                  'each lever alone on the default recipe (config/train/attention_wgan_gp.yaml); wall time '
                  f'(s, 6 runs at once): {reduced["wall_s"]}. One seed each: differences of a few mm or '
                  'hundredths are noise.', '']
    columns = [key for key in next(iter(result['models'].values()))['served']['summary']]
    lines += ['| model | variant | test MPJPE first / mean / last frame (mm) | '
              + ' | '.join(columns) + ' |', '|' + '---|' * (3 + len(columns))]
    for name, model in result['models'].items():
        test = model.get('training_eval', {})
        mpjpe = ' / '.join(str(test.get(key, '-')) for key in ('test_mm_first_frame', 'test_mm_mean',
                                                               'test_mm_last_frame'))
        for variant in ('bare', 'served'):
            summary = model[variant]['summary']
            lines.append(f'| {name} | {variant} | {mpjpe} | '
                         + ' | '.join(str(summary[key]) for key in columns) + ' |')
    return '\n'.join(lines) + '\n'


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('command', choices=['train', 'measure'])
    parser.add_argument('--runs', type=Path, help='folder of the reduced training runs (default: measure the '
                                                  'shipped model only)')
    parser.add_argument('--variants', nargs='*', default=list(VARIANTS))
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--seconds', type=float, nargs='*', default=[10.0])
    parser.add_argument('--switch-from', nargs='*', help='switch sources (default: the eval config: walk, '
                                                         'run, punch, dance_a)')
    parser.add_argument('--out', type=Path)
    parser.add_argument('--recognizer', type=Path, default=Path('/tmp/issue9_recognizer.safetensors'),
                        help='cached independent recogniser (trained on the real train windows if absent)')
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if args.command == 'train':
        train(args.runs, args.jobs, args.variants)
        return 0
    models = {'shipped': None} if args.runs is None else {
        name: args.runs / name / 'model.safetensors' for name in args.variants}
    result = {'command': ' '.join(['benchmarks/issue9_levers.py', *(argv or sys.argv[1:])]),
              'machine': 'shared 2-core machine, other helpers training at the same time (loaded)',
              'reduced_training': None if args.runs is None else {
                  'steps': REDUCED_STEPS, 'overrides': REDUCED, 'variants': {name: VARIANTS[name]
                                                                             for name in args.variants},
                  'wall_s': {name: float((args.runs / f'{name}.wall_s').read_text())
                             for name in args.variants if (args.runs / f'{name}.wall_s').is_file()}},
              'models': {}}
    realism = Realism(args.recognizer)
    for name, path in models.items():
        start = time.time()
        result['models'][name] = realism.measure(load_predictor(path), args.seconds, args.switch_from)
        print(name, f'{time.time() - start:.0f} s', json.dumps({variant: value['summary'] for variant, value
                                                               in result['models'][name].items()
                                                               if 'summary' in value}), flush=True)
    out = args.out or HERE / ('issue9_guards.json' if args.runs is None else 'issue9_levers.json')
    out.write_text(json.dumps(result, indent=1) + '\n')
    out.with_suffix('.md').write_text(markdown(result))
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
