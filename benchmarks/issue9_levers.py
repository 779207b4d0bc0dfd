"""Issue 9 levers: realism of the served motion with the run-time guards off and on, and training ablations.

    # the shipped model, guards off (bare network) and on, 10 s and 60 s:
    nice -n 10 .venv/bin/python benchmarks/issue9_levers.py measure --seconds 10 60
    # reduced training ablations (each lever alone on the default recipe, REDUCED_STEPS steps), then measure:
    nice -n 10 .venv/bin/python benchmarks/issue9_levers.py train --runs /tmp/issue9_runs --jobs 6
    nice -n 10 .venv/bin/python benchmarks/issue9_levers.py measure --runs /tmp/issue9_runs --seconds 10 60 \
        --switch-from walk
    # full-length ablations on the shipped recipe (config/train/default.yaml as it is, each lever alone):
    nice -n 10 .venv/bin/python benchmarks/issue9_levers.py train --full --runs RUNS --jobs 2
    nice -n 10 .venv/bin/python benchmarks/issue9_levers.py measure --full --runs RUNS --seconds 10 60 \
        --out benchmarks/issue9_levers_full.json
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
import os
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch
from bench_io import machine

from motion_synth_node.checkpoint import load_predictor

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DEFAULT_CONFIG = REPO / 'config' / 'train' / 'attention_wgan_gp.yaml'
#: the shipped default's recipe, for the full-length ablations (``--full``)
SHIPPED_CONFIG = REPO / 'config' / 'train' / 'default.yaml'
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
#: the training seeds a lever is checked on besides the shipped one (2): variants NAME_seed0, NAME_seed1
OTHER_SEEDS = (0, 1)


def other_seeds(name: str, overrides: list[str]) -> dict:
    """Return {NAME_seedK: overrides + training.seed=K} for each of OTHER_SEEDS."""
    return {f'{name}_seed{seed}': [*overrides, f'training.seed={seed}'] for seed in OTHER_SEEDS}


def with_other_seeds(name: str, overrides: list[str]) -> dict:
    """Return the variant ``name`` (the shipped training seed) and its :func:`other_seeds`."""
    return {name: overrides, **other_seeds(name, overrides)}


#: levers measured at full length only (``--full``): the phase-free speed term (lever L), an
#: adversarial phase twice as long (6,000 steps after the 6,000 warm-up ones), fewer transition windows,
#: the best-of-3 variety loss (lever V), and V with transition windows (both move the bare network towards
#: real motion)
FULL_ONLY_VARIANTS = {
    'L_speed': ['loss.speed=1000'],
    'P_long_adversarial': ['training.steps=12000'],
    **with_other_seeds('C_transitions_10', ['training.transition_fraction=0.1']),
    **with_other_seeds('C_transitions_10_P', ['training.transition_fraction=0.1', 'training.steps=12000']),
    **with_other_seeds('V_variety_3', ['training.variety_samples=3']),   # best of 3 noise draws per row
    **with_other_seeds('VC_variety_transitions_10', ['training.variety_samples=3',
                                                      'training.transition_fraction=0.1']),
    **other_seeds('baseline', []),           # the shipped recipe's other training seeds
}
ALL_VARIANTS = {**VARIANTS, **FULL_ONLY_VARIANTS}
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
        from motion_synth_node.evaluation.evaluate import heldout_diversity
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
        out['heldout_mpjpe_mm'] = heldout_mpjpe(predictor, self.data, self.config)
        out['diversity_mm'] = round(heldout_diversity(predictor, self.data, self.config), 1)
        out['horizon_sources'] = horizon_sources(predictor)
        out['horizon_cost'] = horizon_cost(predictor)
        extra = predictor.metadata.get('extra', {}).get('eval', {})
        out['training_eval'] = {key: round(extra[key], 1) for key in (
            'test_mm_first_frame', 'test_mm_mean', 'test_mm_last_frame') if key in extra}
        return out


def heldout_mpjpe(predictor, data, config) -> dict:
    """Held-out (test split) MPJPE (mm) at the evaluation's horizons (ms), as ``motion-synth evaluate``."""
    from motion_synth_node.evaluation import metrics
    from motion_synth_node.evaluation.evaluate import heldout_rollout

    frames = metrics.frame_index(max(config.horizons_ms), data.fps) + 1
    generated = heldout_rollout(predictor, data, config, frames)
    errors = metrics.mpjpe(generated, data.windows[:, data.seed_frames:][:, :frames])
    at = metrics.at_horizons(errors, data.fps, config.horizons_ms)
    return {str(int(ms)): round(float(value), 1) for ms, value in at.items()}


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


def train(runs: Path, jobs: int, names, full: bool = False):
    """Train every variant into ``runs/<name>`` (reduced; ``full``: the shipped recipe); reuse done runs."""
    config, base = (SHIPPED_CONFIG, ['training.sample_every=0']) if full else (DEFAULT_CONFIG, REDUCED)

    def one(name):
        out = runs / name
        if (out / 'model.safetensors').is_file():
            return name, 'reused', 0.0
        sets = [part for item in [*base, *ALL_VARIANTS[name]] for part in ('--set', item)]
        start = time.time()
        log = (runs / f'{name}.log').open('w')
        subprocess.run(['nice', '-n', '10', sys.executable, '-m', 'motion_synth_node.cli', 'train',
                        str(config), '--out', str(out), '--no-progress', '--overwrite', *sets],
                       check=True, stdout=log, stderr=subprocess.STDOUT)
        return name, 'trained', round(time.time() - start, 1)

    runs.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(jobs) as pool:
        for name, status, wall in pool.map(one, names):
            print(f'{name}: {status} {wall} s', flush=True)
            (runs / f'{name}.wall_s').write_text(str(wall))


def compact_json(value) -> str:
    """Return ``value`` as indented JSON with every flat object (a realism row) on one line."""
    import re

    return re.sub(r'\{[^{}\[\]]*\}', lambda match: re.sub(r'\s*\n\s*', ' ', match.group(0)),
                  json.dumps(value, indent=1))


def compact_table(result: dict) -> list[str]:
    """Return markdown lines: per model, MPJPE, the bare network's medians and the served rows passing."""
    tags = ('own_seed@10s', 'own_seed@60s', 'switch@10s', 'switch@60s')
    lines = ['Bare: the network alone (guards off), medians over the rows of own seed 10 s / 60 s, switch '
             '10 s / 60 s; served: rows meeting every target (guards on, the same motion database).', '',
             '| model | held-out MPJPE 80 / 160 / 320 / 400 / 560 / 1000 ms (mm) | bare nearest pose (mm) '
             '| bare speed ratio | bare pelvis ratio | bare recogniser ratio | served rows passing '
             '| served horizons: real playback | held-out diversity (mm) |', '|---' * 9 + '|']

    def cells(summary, key, digits):
        values = [summary[f'{key}_{tag}'] for tag in tags]
        return ' / '.join('-' if value is None else f'{value:.{digits}f}' for value in values)

    for name, model in result['models'].items():
        bare, served = model['bare']['summary'], model['served']['summary']
        mpjpe = ' / '.join(str(value) for value in model['heldout_mpjpe_mm'].values())
        lines.append(f'| {name} | {mpjpe} | {cells(bare, "pose_mm", 0)} | {cells(bare, "speed_ratio", 2)} | '
                     f'{cells(bare, "pelvis_ratio", 2)} | {cells(bare, "recognizer_ratio", 2)} | '
                     + ', '.join(served[f'pass_{tag}'] for tag in tags)
                     + f' | {model["horizon_sources"]["all"].get("real_motion", 0):.3f} '
                     + f'| {model.get("diversity_mm", "-")} |')
    return lines


def machine_line(value) -> str:
    """Return the machine of a result as words: a note with the measured load, or an older file's text."""
    if not isinstance(value, dict):
        return str(value)
    loads = ' -> '.join(str(value[key][0]) for key in ('load_average_before', 'load_average_after')
                        if key in value)
    return f'{value["note"]}, {value["cpu_count"]} CPUs, 1-min load average {loads}'


def markdown(result: dict) -> str:
    """Return the ablation table (one row per model and variant) of a measure result."""
    lines = ['# Issue 9 levers: ablation rows', '', f'Command: `{result["command"]}`', '',
             f'Machine: {machine_line(result["machine"])}.', '']
    full = result.get('full_training')
    if full:
        lines += [f'Full-length training: the shipped recipe ({full["recipe"]}: 9,000 steps, seed 2, '
                  f'{", ".join(full["overrides"])}), the overrides of each variant on it (one lever alone '
                  'unless its name joins two; overrides per variant in the JSON); '
                  f"`baseline` is the shipped model (that recipe's run); wall time (s, "
                  f'{full.get("wall_note", "two runs at once")}): {full["wall_s"]}. Training seed 2 unless '
                  'a name says another: compare with the '
                  "recipe's own spread over its seeds (`baseline`, `baseline_seed0`, `baseline_seed1`).", '',
                  *compact_table(result), '', '## Every column', '']
    reduced = result.get('reduced_training')
    if reduced:
        lines += [f'Reduced training: {reduced["steps"]} steps ({", ".join(reduced["overrides"])}), '
                  'each lever alone on the default recipe (config/train/attention_wgan_gp.yaml); wall time '
                  f'(s, 6 runs at once): {reduced["wall_s"]}. One seed each: differences of a few mm or '
                  'hundredths are noise.', '']
    columns = [key for key in next(iter(result['models'].values()))['served']['summary']]
    horizons = next(iter(result['models'].values())).get('heldout_mpjpe_mm')
    heading = (f'held-out MPJPE at {" / ".join(horizons)} ms (mm)' if horizons
               else 'test MPJPE first / mean / last frame (mm)')
    lines += [f'| model | variant | {heading} | ' + ' | '.join(columns) + ' |',
              '|' + '---|' * (3 + len(columns))]
    for name, model in result['models'].items():
        test = model.get('heldout_mpjpe_mm') if horizons else model.get('training_eval', {})
        keys = list(test) if horizons else ['test_mm_first_frame', 'test_mm_mean', 'test_mm_last_frame']
        mpjpe = ' / '.join(str(test.get(key, '-')) for key in keys)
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
    parser.add_argument('--variants', nargs='*', help=f'default: {", ".join(VARIANTS)} '
                        f'(with --full also {", ".join(FULL_ONLY_VARIANTS)})')
    parser.add_argument('--full', action='store_true', help='full-length ablations on the shipped recipe '
                                                          '(config/train/default.yaml), not reduced ones')
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--seconds', type=float, nargs='*', default=[10.0])
    parser.add_argument('--switch-from', nargs='*', help='switch sources (default: the eval config: walk, '
                                                         'run, punch, dance_a)')
    parser.add_argument('--out', type=Path)
    parser.add_argument('--wall-note', default='two runs at once',
                        help='how the --full runs were trained, for their wall times (e.g. how many at once)')
    parser.add_argument('--machine-note', default='shared 2-core machine',
                        help='what else ran on the machine during the measurement (written beside its load)')
    parser.add_argument('--recognizer', type=Path, default=Path('/tmp/issue9_recognizer.safetensors'),
                        help='cached independent recogniser (trained on the real train windows if absent)')
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    args.variants = args.variants or list(ALL_VARIANTS if args.full else VARIANTS)
    if args.command == 'train':
        train(args.runs, args.jobs, args.variants, args.full)
        return 0
    models = {'shipped': None} if args.runs is None else {
        name: args.runs / name / 'model.safetensors' for name in args.variants}
    if args.full and 'baseline' in models and not models['baseline'].is_file():
        models['baseline'] = None      # the shipped file: this recipe's run (the slow test remakes it)
    load_before = os.getloadavg()
    result = {'command': shlex.join(['benchmarks/issue9_levers.py', *(argv or sys.argv[1:])]),
              'machine': None,
              'full_training': None if not args.full else {
                  'recipe': str(SHIPPED_CONFIG.relative_to(REPO)), 'overrides': ['training.sample_every=0'],
                  'variants': {name: ALL_VARIANTS[name] for name in args.variants},
                  'wall_note': args.wall_note},
              'reduced_training': None if args.runs is None or args.full else {
                  'steps': REDUCED_STEPS, 'overrides': REDUCED, 'variants': {name: VARIANTS[name]
                                                                             for name in args.variants}},
              'models': {}}
    realism = Realism(args.recognizer)
    for name, path in models.items():
        start = time.time()
        result['models'][name] = realism.measure(load_predictor(path), args.seconds, args.switch_from)
        summaries = {variant: value['summary'] for variant, value in result['models'][name].items()
                     if isinstance(value, dict) and 'summary' in value}
        print(name, f'{time.time() - start:.0f} s', json.dumps(summaries), flush=True)
    result['machine'] = machine(load_before, note=args.machine_note)
    training = result['full_training'] or result['reduced_training']
    if training is not None:     # the training wall times, read last: a run may end during the measurement
        walls = [] if args.runs is None else [args.runs / f'{name}.wall_s' for name in args.variants]
        training['wall_s'] = {path.stem: float(path.read_text()) for path in walls if path.is_file()}
    out = args.out or HERE / ('issue9_guards.json' if args.runs is None else 'issue9_levers.json')
    out.write_text(compact_json(result) + '\n')
    out.with_suffix('.md').write_text(markdown(result))
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
