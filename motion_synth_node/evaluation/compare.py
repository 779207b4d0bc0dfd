"""``motion-synth compare CONFIG``: train every model kind over several seeds, evaluate, report.

The config (``config/eval/compare.yaml``) names, per model kind (the group
name the report uses), a training config and ``--set`` overrides; each is
trained once per seed with ``motion-synth train`` in a subprocess, then all
checkpoints and the baselines are evaluated together on the same data and the
report is written. ``jobs`` trainings run at once (one per core with
``training.num_threads: 1``). ``compare.json`` in the output records every
command with its wall time.
"""
from __future__ import annotations

import functools
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from motion_synth_node.config_file import read_yaml_mapping
from motion_synth_node.errors import ConfigError

KNOWN_KEYS = {'out', 'data', 'seeds', 'jobs', 'train_set', 'models', 'checkpoints', 'baselines', 'evaluation',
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
    return [f'{key}={json.dumps(value)}' for key, value in overrides.items()]


@dataclass
class TrainRun:
    """One ``motion-synth train`` run of a comparison: a model kind at one seed."""

    name: str
    seed: int
    config: str
    overrides: list[str]        # KEY=VALUE, as given to --set
    run_dir: Path

    @property
    def checkpoint(self) -> Path:
        """The model checkpoint the run writes."""
        return self.run_dir / CHECKPOINT_NAME

    @property
    def command(self) -> list[str]:
        """The ``motion-synth train`` command line (this Python, as a module)."""
        return [sys.executable, '-m', 'motion_synth_node.cli', 'train', self.config,
                *[arg for text in self.overrides for arg in ('--set', text)],
                '--out', str(self.run_dir), '--no-progress', '--overwrite']   # a stale run is replaced

    def stale_reason(self) -> str | None:
        """Why the run's existing result cannot be reused (None: it can).

        A result is reusable when training finished (``summary.json`` at the
        configured step) with exactly the config this run would train with.
        """
        from motion_synth_node.training.config import flatten_config, load_train_config
        if not self.checkpoint.is_file():
            return 'no checkpoint'
        try:
            used = json.loads((self.run_dir / 'config.json').read_text())
            summary = json.loads((self.run_dir / 'summary.json').read_text())
        except (OSError, ValueError) as error:
            return f'unfinished or unreadable run ({error.__class__.__name__}: {error})'
        wanted = flatten_config(load_train_config(self.config, self.overrides))
        # strict: an option the run did not know (added later) counts as a difference, since a new
        # default need not reproduce the old behaviour (loss.velocity did not)
        used = flatten_config(used) if isinstance(used, dict) else {}
        changed = sorted(key for key in set(wanted) | set(used) if wanted.get(key) != used.get(key))
        if changed:
            details = [f'{key} {used.get(key, "(unset)")!r} -> {wanted.get(key, "(unset)")!r}'
                       for key in changed[:6]]
            more = f' and {len(changed) - 6} more' if len(changed) > 6 else ''
            return 'trained with a different config: ' + ', '.join(details) + more
        if summary.get('step') != wanted['training.steps']:
            return f'stopped at step {summary.get("step")} of {wanted["training.steps"]}'
        trained_on = summary.get('data_sha256')                # runs trained before 2026-12-24 have none
        if trained_on is not None and trained_on != (now := data_fingerprint(wanted['data'])):
            return f'trained on other data under the same config (sha256 {trained_on[:12]} -> {now[:12]})'
        return None


@functools.cache
def data_fingerprint(data: str) -> str:
    """Return the sha256 of the training data a data config (or prepared dataset) gives now."""
    from motion_synth_node.training.trainer import load_dataset

    return load_dataset(data, progress=False).fingerprint()


def train_commands(config: dict, out: Path) -> list[TrainRun]:
    """Return every training run of the comparison, in config order (model, then seed)."""
    runs = []
    for name, model in (config.get('models') or {}).items():
        for seed in model.get('seeds', config['seeds']):
            overrides = {**(config.get('train_set') or {}), **(model.get('set') or {}), 'training.seed': seed}
            runs.append(TrainRun(name, seed, str(model['config']), _set_args(overrides),
                                 out / 'runs' / f'{name}_seed{seed}'))
    return runs


def _train_all(runs: list[TrainRun], jobs: int, log: dict, out: Path) -> int:
    """Run the trainings, ``jobs`` at a time; return the first failing exit code (0: all passed).

    With several jobs each training's output goes to ``RUN_DIR/train.log``
    (its tail is printed if it fails), so progress lines do not interleave.
    """
    pending, running, failed = list(runs), [], 0
    while pending or running:
        while pending and len(running) < jobs and not failed:
            run = pending.pop(0)
            print('[compare] ' + ' '.join(run.command[1:]), flush=True)
            stream = None
            if jobs > 1:
                run.run_dir.mkdir(parents=True, exist_ok=True)
                stream = open(run.run_dir / 'train.log', 'w')
            process = subprocess.Popen(run.command, stdout=stream,
                                       stderr=subprocess.STDOUT if stream else None)
            running.append((run, process, stream, time.perf_counter()))
        if not running:
            break
        time.sleep(0.5)
        for entry in list(running):
            run, process, stream, start = entry
            if process.poll() is None:
                continue
            running.remove(entry)
            seconds = time.perf_counter() - start
            if stream:
                stream.close()
            log['steps'].append({'what': f'train {run.name} seed {run.seed}', 'command': run.command[1:],
                                 'seconds': seconds, 'returncode': process.returncode})
            _write_log(out, log)
            print(f'[compare] trained {run.name} seed {run.seed} in {seconds:.0f} s '
                  f'(exit {process.returncode})', flush=True)
            if process.returncode != 0:
                if stream:
                    tail = (run.run_dir / 'train.log').read_text(errors='replace').splitlines()[-20:]
                    print('\n'.join(tail), file=sys.stderr)
                print(f'[compare] training {run.name} seed {run.seed} failed (exit {process.returncode})',
                      file=sys.stderr)
                failed = failed or process.returncode
    return failed


def run_comparison(config_path, out=None, skip_existing: bool = False, dry_run: bool = False,
                   jobs: int | None = None) -> int:
    """Train, evaluate and report as ``config_path`` says; return an exit code.

    ``skip_existing`` reuses a finished run trained with the same config
    (any other is retrained, saying why); ``jobs`` trainings run at once
    (default: the config's ``jobs``, else 1).
    """
    from motion_synth_node.cli import main as cli_main
    config = load_compare_config(config_path)
    out = Path(out or config['out'])
    jobs = int(jobs or config.get('jobs', 1))
    if jobs < 1:
        raise ConfigError(f'jobs must be >= 1, got {jobs}')
    began = time.perf_counter()
    log = {'config': str(config_path), 'started': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
           'jobs': jobs, 'steps': []}
    check_before_work(config, train_commands(config, out))
    previous_log = _read_log(out)
    previous = list(previous_log.get('steps') or [])
    checkpoints = list(config.get('checkpoints') or [])  # already trained: evaluated as they are
    to_train = []
    for run in train_commands(config, out):
        checkpoints.append(f'{run.name}={run.checkpoint}')
        reason = run.stale_reason() if skip_existing else 'retraining'
        if reason is None:
            print(f'[compare] {run.name} seed {run.seed}: {run.checkpoint} is up to date, not retrained')
            log['steps'].append(_reused_step(previous, f'train {run.name} seed {run.seed}', run.command,
                                             run.checkpoint))
        elif dry_run:
            print('[compare] ' + ' '.join(run.command[1:]))
        else:
            if skip_existing:
                print(f'[compare] {run.name} seed {run.seed}: {reason}; training')
            to_train.append(run)
    if to_train:
        start = time.perf_counter()
        code = _train_all(to_train, jobs, log, out)
        log['training_wall_seconds'] = time.perf_counter() - start
        _write_log(out, log)
        if code:
            return code
    elif previous_log.get('training_wall_seconds') is not None:  # every training reused: keep its wall time
        log['training_wall_seconds'] = previous_log['training_wall_seconds']
        log['training_wall_seconds_from'] = previous_log.get('started')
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
        log['total_seconds'] = sum(step['seconds'] or 0.0 for step in log['steps'])  # of every step
        log['wall_seconds'] = time.perf_counter() - began                               # of this call
        _write_log(out, log)
    return 0


def check_before_work(config: dict, runs: list[TrainRun]):
    """Raise ConfigError / CheckpointError / MotionDataError now for what would fail hours later.

    Every training run's config with its overrides, the data config, the evaluation config with its
    overrides and every checkpoint evaluated as it is (``checkpoints``) are read as the steps would
    read them (also for ``--dry-run``).
    """
    from motion_synth_node.data.config import load_data_config
    from motion_synth_node.evaluation.cli import check_checkpoint, load_eval_config, parse_checkpoint_spec
    from motion_synth_node.training.config import load_train_config

    for run in runs:
        try:
            load_train_config(run.config, run.overrides)
        except ConfigError as error:
            raise ConfigError(f'model {run.name!r} (seed {run.seed}): {error}') from None
    load_data_config(config['data'])
    evaluation = config.get('evaluation') or {}
    load_eval_config(evaluation.get('config'), dict(evaluation.get('set') or {}))
    for spec in config.get('checkpoints') or []:
        check_checkpoint(parse_checkpoint_spec(spec)[1])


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


def _read_log(out: Path) -> dict:
    """Return an earlier run's compare.json ({} if none): reused trainings keep their measured time."""
    try:
        log = json.loads((out / 'compare.json').read_text())
    except (OSError, ValueError):
        return {}
    return log if isinstance(log, dict) else {}


def _write_log(out: Path, log: dict):
    out.mkdir(parents=True, exist_ok=True)
    (out / 'compare.json').write_text(json.dumps(log, indent=1))
