"""``motion-synth evaluate``, ``motion-synth report`` and ``motion-synth compare``."""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from motion_synth_node.cli import AT_LEAST_ONE, output_folder
from motion_synth_node.config_file import parse_override, read_yaml_mapping
from motion_synth_node.errors import CheckpointError, ConfigError

BASELINES = ('zero_velocity',)


def register(subparsers):
    """Add the evaluate, report and compare subcommands."""
    evaluate = subparsers.add_parser(
        'evaluate', help='measure checkpoints and baselines on held-out real motion',
        description='Roll every model out on the same held-out windows (1 s, 10 s, 30 s), compute all '
                    'metrics, aggregate checkpoints of one model kind (training seeds) as mean ± std, '
                    'and write results.json, results.csv, runs.csv and samples.safetensors to --out.')
    evaluate.add_argument('--checkpoint', action='append', default=[], metavar='[NAME=]PATH',
                          help='a checkpoint to evaluate (repeatable; PATH "default" is the shipped model). '
                               'Checkpoints with the same NAME are seeds of one model kind; without '
                               'NAME the kind recorded in the checkpoint is used.')
    evaluate.add_argument('--baseline', action='append', default=[], choices=BASELINES,
                          help='also evaluate a baseline (repeatable)')
    source = evaluate.add_mutually_exclusive_group()
    source.add_argument('--data', metavar='CONFIG', help='data config (e.g. config/data/pybullet.yaml); '
                        'prepared again with rollout_windows from the evaluation config')
    source.add_argument('--dataset', metavar='DIR', help='a prepared dataset directory instead')
    evaluate.add_argument('--config', metavar='YAML', help='evaluation config (default: built-in defaults, '
                          'as in config/eval/default.yaml)')
    evaluate.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                          help='override an evaluation config key (VALUE parsed as YAML)')
    evaluate.add_argument('--recognizer', metavar='PATH',
                          help='action recogniser to use; trained on the real training split and saved '
                               'there if the file does not exist (default: OUT/recognizer.safetensors)')
    evaluate.add_argument('--out', required=True, metavar='DIR', type=output_folder, help='results directory')
    evaluate.add_argument('--threads', type=AT_LEAST_ONE, default=1, help='torch threads (default 1)')
    evaluate.add_argument('--no-progress', action='store_true', help='no progress bars')
    evaluate.add_argument('--command-line', help=argparse.SUPPRESS)  # what regenerates the results
    evaluate.set_defaults(func=run_evaluate)

    report = subparsers.add_parser(
        'report', help='Markdown report with plots and animations from evaluation results',
        description='Write report.md, PNG plots (mean-angle curves, pose strips, motion energy) and one '
                    'animated GIF per model from a `motion-synth evaluate` results directory.')
    report.add_argument('results', metavar='RESULTS_DIR')
    report.add_argument('--out', required=True, metavar='DIR', type=output_folder)
    report.add_argument('--title', default='Motion synthesis evaluation')
    report.add_argument('--note', action='append', default=[],
                        help='a line to put at the top of the report (repeatable)')
    report.set_defaults(func=run_report)

    compare = subparsers.add_parser(
        'compare', help='train every model kind over several seeds, evaluate and report (one command)',
        description='Run the comparison described by CONFIG (see config/eval/compare.yaml): train each '
                    'model kind for each seed with `motion-synth train`, evaluate all checkpoints and '
                    'the baselines on the same data, and write the report.')
    compare.add_argument('config', metavar='CONFIG')
    compare.add_argument('--out', metavar='DIR', type=output_folder,
                         help="output directory (default: the config's out)")
    compare.add_argument('--skip-existing', action='store_true',
                         help='reuse a finished run trained with the same config (others are retrained)')
    compare.add_argument('--jobs', type=AT_LEAST_ONE, metavar='N',
                         help="trainings to run at once (default: the config's jobs, else 1)")
    compare.add_argument('--dry-run', action='store_true', help='print the commands only')
    compare.set_defaults(func=run_compare)


def parse_overrides(items) -> dict:
    """Parse ``KEY=VALUE`` strings (VALUE as YAML) into a dict; ConfigError on bad items."""
    return {'.'.join(keys): value
            for keys, value in (parse_override(item, example='horizons_ms=[80,160]') for item in items)}


def load_eval_config(path=None, overrides=None):
    """Return the EvalConfig from a YAML file (optional) plus overrides."""
    from motion_synth_node.evaluation.evaluate import EvalConfig
    data, source = {}, 'evaluation config'
    if path:
        source = str(path)
        data = read_yaml_mapping(path, 'evaluation options')
        data = data.get('evaluation', data)
    for key, value in (overrides or {}).items():    # 'realism.seconds' sets a key inside a block
        *blocks, last = key.split('.')
        holder = data
        for block in blocks:
            holder[block] = dict(holder.get(block) or {})
            holder = holder[block]
        holder[last] = value
    return EvalConfig.from_dict(data, source)


def parse_checkpoint_spec(spec: str) -> tuple[str | None, str]:
    """Split ``[NAME=]PATH`` into (NAME or None, PATH)."""
    name, sep, path = spec.partition('=')
    if sep and name and '/' not in name:
        return name, path
    return None, spec


def kind_of(predictor, fallback: str) -> str:
    """Return the paper variant of a loaded checkpoint (:func:`~motion_synth_node.predictor.model_variant`).

    A predictor without checkpoint metadata: its ``name``, else ``fallback``.
    """
    from motion_synth_node.predictor import model_variant

    meta = getattr(predictor, 'metadata', None)
    if not isinstance(meta, dict) or 'kind' not in meta:
        return getattr(predictor, 'name', None) or fallback
    return model_variant(meta['kind'], meta.get('network_config'), meta.get('train_config'),
                         meta.get('extra'))


def run_evaluate(args) -> int:
    """Handle ``motion-synth evaluate``."""
    import torch
    from tqdm import tqdm

    from motion_synth_node.evaluation.evaluate import (
        build_references,
        check_compatible,
        evaluate_predictor,
        load_eval_data,
        write_results,
    )
    from motion_synth_node.predictor import ZeroVelocityPredictor
    torch.set_num_threads(max(1, args.threads))
    if not args.checkpoint and not args.baseline:
        raise ConfigError('nothing to evaluate: give --checkpoint and/or --baseline')
    config = load_eval_config(args.config, parse_overrides(args.set))
    data_config = args.data
    if data_config is None and args.dataset is None:
        raise ConfigError('give the data: --data config/data/pybullet.yaml or --dataset DIR')
    for spec in args.checkpoint:              # every checkpoint readable before the data and recogniser work
        check_checkpoint(parse_checkpoint_spec(spec)[1])
    out = Path(args.out)
    data = load_eval_data(config, data_config=data_config, dataset_dir=args.dataset,
                          progress=not args.no_progress)
    recognizer_path = Path(args.recognizer) if args.recognizer else out / 'recognizer.safetensors'
    recognizer = obtain_recognizer(recognizer_path, data, config, progress=not args.no_progress)
    references = build_references(data, recognizer, config)
    print(f'held-out: {data.summary["windows"]} windows of {data.summary["window_frames"]} frames '
          f'({", ".join(data.summary["takes"]) or data.summary["split"]}); recogniser accuracy on them '
          f'{references.recognizer_real_accuracy:.2f}')
    if data.summary.get('labels_without_windows'):
        split, missing = data.summary['split'], ', '.join(data.summary['labels_without_windows'])
        print(f'warning: no held-out {split} windows of {missing} (shorter than one window of '
              f'{data.summary["window_frames"]} frames in the {split} split, or absent): the held-out '
              'metrics leave them out', file=sys.stderr)

    predictors = []  # (group, name, source, loader)
    for spec in args.checkpoint:
        name, path = parse_checkpoint_spec(spec)
        predictors.append((name, path))
    for baseline in args.baseline:
        predictors.append((baseline, f'baseline:{baseline}'))
    runs = []
    per_run_steps = 6 if config.realism_config().enabled else 5
    with tqdm(total=per_run_steps * len(predictors), desc='evaluate', unit='stage',
              disable=args.no_progress) as progress:
        for group, source in predictors:
            if source.startswith('baseline:'):
                seeds = {data.label_names[k]: data.reference_windows[i, :data.seed_frames]
                         for k, i in _first_reference(data).items()}
                predictor = ZeroVelocityPredictor(data.skeleton, data.label_names, data.fps, data.seed_frames,
                                                  data.step_frames, seeds)
                kind, run_name = 'zero_velocity', 'zero_velocity'
            else:
                predictor = _load_checkpoint(source)
                kind = kind_of(predictor, Path(source).stem)
                run_name = 'default' if source == 'default' else _run_label(Path(source))
            group = group or ('default' if source == 'default' else kind)  # the shipped model: its own group
            taken = {run['name'] for run in runs}
            base, count = run_name, 1
            while run_name in taken:
                count += 1
                run_name = f'{base}#{count}'
            check_compatible(predictor, data, source)
            progress.set_description(f'evaluate {run_name}')
            result = evaluate_predictor(predictor, data, recognizer, references, config, progress=progress)
            runs.append({'group': group, 'name': run_name, 'kind': kind, 'source': source,
                         'checkpoint': checkpoint_info(predictor, source), **result})
    command = args.command_line or 'motion-synth ' + ' '.join(shlex.quote(arg) for arg in sys.argv[1:])
    path = write_results(out, runs, data, references, config,
                         extra={'recognizer_file': str(recognizer_path), 'command': command})
    print(f'results: {path}')
    _print_summary(runs, f'{max(config.long_seconds):g}s')
    return 0


def checkpoint_info(predictor, source: str) -> dict:
    """Return what identifies an evaluated checkpoint: file digest, training steps and seed, code revision."""
    import hashlib
    meta = getattr(predictor, 'metadata', None)
    if not isinstance(meta, dict) or source.startswith('baseline:'):
        return {}
    training = (meta.get('train_config') or {}).get('training') or {}
    info = {'kind': meta.get('kind'), 'code_revision': meta.get('code_revision'),
            'steps': training.get('steps'), 'seed': training.get('seed')}
    if source == 'default':
        from motion_synth_node.checkpoint import default_checkpoint_path
        source = str(default_checkpoint_path())
    try:
        info['sha256'] = hashlib.sha256(Path(source).read_bytes()).hexdigest()[:16]
    except OSError:
        pass
    return info


def _run_label(path: Path) -> str:
    """Name a run by its file, or by its folder when the file has the trainer's generic name."""
    return path.parent.name if path.stem in ('model', 'checkpoint') and path.parent.name else path.stem


def _first_reference(data) -> dict:
    import numpy as np
    labels = data.reference_labels
    return {int(k): int(np.flatnonzero(labels == k)[0]) for k in np.unique(labels)}


def check_checkpoint(source: str):
    """Raise CheckpointError unless ``source`` is 'default' or a readable, intact checkpoint file."""
    from motion_synth_node.checkpoint import read_container
    if source != 'default':
        if not Path(source).is_file():
            raise CheckpointError(f'{source}: no such checkpoint')
        read_container(source)


def _load_checkpoint(source: str):
    from motion_synth_node.checkpoint import load_predictor
    check_checkpoint(source)
    return load_predictor(None if source == 'default' else source)


def obtain_recognizer(path: Path, data, config, progress: bool = True):
    """Load the recogniser at ``path``, or train it on the real training windows and save it there.

    The file is reused only if it was trained with ``config.recognizer``'s settings on as many training
    windows; a stale file is trained again and replaced, with a note on stderr.
    """
    from dataclasses import asdict

    from motion_synth_node.evaluation.recognizer import ActionRecognizer, RecognizerConfig, train_recognizer
    try:
        recognizer_config = RecognizerConfig.from_dict(config.recognizer)
    except (TypeError, ValueError) as error:
        raise ConfigError(f'evaluation config recognizer: {error}') from None
    if path.is_file():
        recognizer = ActionRecognizer.load(path)
        if recognizer.label_names != data.label_names or \
                recognizer.skeleton.joint_names != data.skeleton.joint_names:
            raise ConfigError(f'{path}: the recogniser was trained on other labels or joints; delete it '
                              'or pass another --recognizer path')
        stale = []
        if asdict(recognizer.config) != asdict(recognizer_config):
            stale.append('another recognizer config')
        if recognizer.info.get('train_windows', len(data.train_windows)) != len(data.train_windows):
            stale.append(f'{recognizer.info["train_windows"]} training windows, '
                         f'not {len(data.train_windows)}')
        if not stale:
            return recognizer
        print(f'{path}: trained with {" and ".join(stale)}; training it again', file=sys.stderr)
    recognizer = train_recognizer(data.train_windows, data.train_labels, data.skeleton, data.label_names,
                                  recognizer_config, progress=progress)
    recognizer.save(path)
    return recognizer


def _print_summary(runs, longest: str):
    keys = ('angle_deviation_paired_deg', 'mpjpe_mm@1000ms', f'bone_error_raw_pct@{longest}',
            f'energy_ratio@{longest}', 'control_accuracy')
    print('run'.ljust(28) + ''.join(k.rjust(22) for k in keys))
    for run in runs:
        values = ''.join(f'{run["metrics"].get(k, float("nan")):22.3f}' for k in keys)
        print(run['name'][:27].ljust(28) + values)


def run_report(args) -> int:
    """Handle ``motion-synth report``."""
    from motion_synth_node.evaluation.report import write_report
    path = write_report(args.results, args.out, title=args.title, notes=args.note)
    print(f'report: {path}')
    return 0


def run_compare(args) -> int:
    """Handle ``motion-synth compare``."""
    from motion_synth_node.evaluation.compare import run_comparison
    return run_comparison(args.config, out=args.out, skip_existing=args.skip_existing, dry_run=args.dry_run,
                          jobs=args.jobs)
