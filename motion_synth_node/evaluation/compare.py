"""``motion-synth compare CONFIG``: train every model kind over several seeds, evaluate, report.

The config (``config/eval/compare.yaml``) names, per model kind (the group
name the report uses), a training config and ``--set`` overrides; each is
trained once per seed with ``motion-synth train`` in a subprocess, then all
checkpoints and the baselines are evaluated together on the same data and the
report is written. ``compare.json`` in the output records every command with
its wall time.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from motion_synth_node.config_file import read_yaml_mapping
from motion_synth_node.errors import ConfigError

KNOWN_KEYS = {'out', 'data', 'seeds', 'train_set', 'models', 'checkpoints', 'baselines', 'evaluation',
              'report'}
CHECKPOINT_NAME = 'model.safetensors'


def load_compare_config(path) -> dict:
    """Read and check a comparison config; ConfigError names the problem."""
    path = Path(path)
    config = read_yaml_mapping(path, 'comparison options')
    unknown = sorted(set(config) - KNOWN_KEYS)
    if unknown:
        raise ConfigError(f'{path}: unknown key(s) {unknown}; known: {sorted(KNOWN_KEYS)}')
    models = config.get('models') or {}
    if not isinstance(config.get('checkpoints', []), list):
        raise ConfigError(f'{path}: checkpoints must be a list of [NAME=]PATH '
                          '(PATH "default" is the shipped model)')
    if not models and not config.get('baselines') and not config.get('checkpoints'):
        raise ConfigError(f'{path}: no models and no baselines to compare')
    seeds = config.get('seeds', [0])
    if not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) for s in seeds):
        raise ConfigError(f'{path}: seeds must be a non-empty list of integers, got {seeds!r}')
    for name, model in models.items():
        if not isinstance(model, dict) or 'config' not in model:
            raise ConfigError(f'{path}: models.{name} needs a training config (models.{name}.config)')
        if not Path(model['config']).is_file():
            raise ConfigError(f'{path}: models.{name}.config {model["config"]} does not exist')
        if not isinstance(model.get('set', {}), dict):
            raise ConfigError(f'{path}: models.{name}.set must be a mapping of KEY: VALUE')
    config.setdefault('out', 'results/compare')
    config.setdefault('data', 'config/data/pybullet.yaml')
    config['seeds'] = seeds
    return config


def _set_args(overrides: dict) -> list[str]:
    args = []
    for key, value in overrides.items():
        args += ['--set', f'{key}={json.dumps(value)}']
    return args


def train_commands(config: dict, out: Path) -> list[tuple[str, int, Path, list[str]]]:
    """Return (model, seed, checkpoint path, command) for every training run."""
    commands = []
    for name, model in (config.get('models') or {}).items():
        for seed in model.get('seeds', config['seeds']):
            run_dir = out / 'runs' / f'{name}_seed{seed}'
            overrides = {**(config.get('train_set') or {}), **(model.get('set') or {}), 'training.seed': seed}
            command = [sys.executable, '-m', 'motion_synth_node.cli', 'train', str(model['config']),
                       *_set_args(overrides), '--out', str(run_dir), '--no-progress']
            commands.append((name, seed, run_dir / CHECKPOINT_NAME, command))
    return commands


def run_comparison(config_path, out=None, skip_existing: bool = False, dry_run: bool = False) -> int:
    """Train, evaluate and report as ``config_path`` says; return an exit code."""
    from motion_synth_node.cli import main as cli_main
    config = load_compare_config(config_path)
    out = Path(out or config['out'])
    log = {'config': str(config_path), 'started': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
           'steps': []}
    previous = _read_log(out)
    checkpoints = list(config.get('checkpoints') or [])  # already trained: evaluated as they are
    for name, seed, checkpoint, command in train_commands(config, out):
        checkpoints.append(f'{name}={checkpoint}')
        if skip_existing and checkpoint.is_file():
            print(f'[compare] {name} seed {seed}: {checkpoint} exists, not retrained')
            log['steps'].append(_reused_step(previous, f'train {name} seed {seed}', command, checkpoint))
            continue
        print('[compare] ' + ' '.join(command[1:]))
        if dry_run:
            continue
        start = time.perf_counter()
        finished = subprocess.run(command)
        seconds = time.perf_counter() - start
        log['steps'].append({'what': f'train {name} seed {seed}', 'command': command[1:], 'seconds': seconds,
                             'returncode': finished.returncode})
        _write_log(out, log)
        if finished.returncode != 0:
            print(f'[compare] training {name} seed {seed} failed (exit {finished.returncode})',
                  file=sys.stderr)
            _write_log(out, log)
            return finished.returncode
    evaluation = config.get('evaluation') or {}
    results = out / 'results'
    argv = ['evaluate', *[arg for spec in checkpoints for arg in ('--checkpoint', spec)],
            *[arg for baseline in config.get('baselines') or [] for arg in ('--baseline', baseline)],
            '--data', str(config['data']), '--out', str(results)]
    if evaluation.get('config'):
        argv += ['--config', str(evaluation['config'])]
    argv += ['--command-line', f'motion-synth compare {config_path}']
    for key, value in (evaluation.get('set') or {}).items():
        argv += ['--set', f'{key}={json.dumps(value)}']
    report = config.get('report') or {}
    report_argv = ['report', str(results), '--out', str(report.get('out', out / 'report'))]
    if report.get('title'):
        report_argv += ['--title', str(report['title'])]
    for note in report.get('notes') or []:
        report_argv += ['--note', str(note)]
    for what, arguments in (('evaluate', argv), ('report', report_argv)):
        print('[compare] motion-synth ' + ' '.join(arguments))
        if dry_run:
            continue
        start = time.perf_counter()
        code = cli_main(arguments)
        log['steps'].append({'what': what, 'command': ['motion-synth', *arguments],
                             'seconds': time.perf_counter() - start, 'returncode': code})
        _write_log(out, log)
        if code:
            _write_log(out, log)
            return code
    if not dry_run:
        log['total_seconds'] = sum(step['seconds'] or 0.0 for step in log['steps'])
        _write_log(out, log)
    return 0


def _reused_step(previous: list, what: str, command: list, checkpoint: Path) -> dict:
    """Return the log entry of a training that is reused: its earlier measured time if known."""
    for step in reversed(previous):
        if step.get('what') == what and step.get('returncode') == 0:
            return {**step, 'reused': True}
    step = {'what': what, 'command': command[1:], 'seconds': None, 'returncode': 0, 'reused': True}
    try:  # the trainer's own record of its wall time
        step['seconds'] = float(json.loads((checkpoint.parent / 'summary.json').read_text())['wall_s'])
        step['seconds_from'] = 'summary.json'
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return step


def _read_log(out: Path) -> list:
    """Return the steps of an earlier run's compare.json (reused trainings keep their time)."""
    try:
        return list(json.loads((out / 'compare.json').read_text()).get('steps', []))
    except (OSError, ValueError, AttributeError):
        return []


def _write_log(out: Path, log: dict):
    out.mkdir(parents=True, exist_ok=True)
    (out / 'compare.json').write_text(json.dumps(log, indent=1))
