"""The staged training loop: n_critic critic updates, one classifier update, n_generator generator updates.

Everything the ablations and the LSTM baseline change is config; see
``config/train/*.yaml`` and :mod:`motion_synth_node.training.config`.
"""
from __future__ import annotations

import csv
import functools
import json
import random
import shutil
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from motion_synth_node import checkpoint as ckpt
from motion_synth_node.errors import CheckpointError, ConfigError
from motion_synth_node.models import (
    Classifier,
    ClassifierConfig,
    Critic,
    CriticConfig,
    GeneratorConfig,
    LSTMConfig,
    SiMLPeConfig,
)
from motion_synth_node.training.distributed import DistributedContext, replicas_identical, wrap
from motion_synth_node.training.levers import DriftSeeds, recovery_windows, scale_bodies, transition_windows
from motion_synth_node.training.objectives import (
    ClassifierObjective,
    CriticObjective,
    GeneratorObjective,
    long_motion,
)
from motion_synth_node.training.rollout import rollout

CSV_COLUMNS = ('step', 'wall_s', 'stage', 'generator_total', 'adversarial', 'skeleton', 'blend', 'class',
               'reconstruction', 'velocity', 'speed', 'floor', 'critic_total', 'critic_real', 'critic_fake',
               'wasserstein', 'gradient_penalty', 'classifier', 'classifier_accuracy', 'w_reconstruction',
               'lr_generator')
#: config keys that may differ when resuming (everything else must match the interrupted run)
RESUMABLE_CHANGES = ('training.steps', 'training.checkpoint_every', 'training.sample_every',
                     'training.log_every', 'training.num_threads', 'training.device')
MODEL_FILE = 'model.safetensors'
STATE_FILE = 'train_state.safetensors'
#: what a run writes into its folder: a folder holding any of them holds a started or finished run
RUN_FILES = (MODEL_FILE, STATE_FILE, 'summary.json', 'losses.csv', 'config.json', 'events', 'samples')


def check_out_dir(out_dir, resume: bool = False, overwrite: bool = False) -> list[Path]:
    """Refuse an output folder a run cannot write into; return the earlier run's files found there.

    ConfigError when ``out_dir`` or a folder above it is a file, and when ``out_dir`` already holds a
    started or finished run (any of :data:`RUN_FILES`) unless ``resume`` (continue it) or ``overwrite``
    (replace it) is given. Other files (a log the caller put there) do not count. Writes nothing.
    """
    out_dir = Path(out_dir)
    for path in (out_dir, *out_dir.parents):
        if path.exists() and not path.is_dir():
            raise ConfigError(f'--out {out_dir}: {path} is a file, not a folder')
    if out_dir.is_dir() and not resume:
        earlier = [out_dir / name for name in RUN_FILES if (out_dir / name).exists()]
        if earlier and not overwrite:
            raise ConfigError(f'--out {out_dir} already holds a training run '
                              f'({", ".join(path.name for path in earlier)}): pass --resume to continue it, '
                              '--overwrite to replace it, or another --out')
        return earlier
    return []


def remove_run(earlier: list[Path]) -> None:
    """Delete an earlier run's files and folders (:func:`check_out_dir`'s list), so one run remains."""
    for path in earlier:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)


def load_dataset(data: str, progress: bool = True):
    """Return the PreparedDataset of a data config YAML or a prepared dataset directory."""
    from motion_synth_node.data.prepared import PreparedDataset, prepare_dataset

    path = Path(data)
    if path.is_dir():
        return PreparedDataset.load(path)
    if not path.is_file():
        raise ConfigError(f'data: {path} is neither a data config file nor a prepared dataset directory')
    return prepare_dataset(path, progress=progress)


class Trainer:
    """Builds the networks and optimisers of a config and runs the staged loop on a PreparedDataset."""

    def __init__(self, config: dict, dataset, out_dir, context: DistributedContext | None = None,
                 progress: bool = True):
        self.config = config
        self.dataset = dataset
        self.out_dir = Path(out_dir)
        self.context = context or DistributedContext()
        self.progress = progress and self.context.is_main
        train, model, loss = config['training'], config['model'], config['loss']
        self.kind = model['kind']
        self.device = self.context.device
        torch.set_num_threads(train['num_threads'])
        seed = train['seed'] + 1000 * self.context.rank
        random.seed(seed)
        np.random.seed(seed)
        torch.manual_seed(seed)
        self.data_rng = torch.Generator().manual_seed(seed)

        ds = dataset
        self.skeleton, self.label_names = ds.skeleton, list(ds.label_names)
        self.seed_frames, self.future_frames = ds.seed_frames, ds.future_frames
        self.num_windows = train['rollout_windows']
        if self.num_windows > ds.rollout_windows:
            raise ConfigError(f'training.rollout_windows = {self.num_windows} but the dataset windows hold '
                              f'only {ds.rollout_windows} futures (data config rollout_windows)')
        frames = self.seed_frames + self.num_windows * self.future_frames
        split = ds.split('train')
        self.windows = torch.from_numpy(np.ascontiguousarray(split.windows[:, :frames])).float()
        self.labels = torch.from_numpy(split.labels).long()
        self.eye = torch.eye(len(self.label_names))
        self.normalizer = ds.normalizer
        joints, labels = self.skeleton.num_joints, len(self.label_names)

        config_class, section = {'gan': (GeneratorConfig, 'generator'), 'lstm': (LSTMConfig, 'lstm'),
                                 'simlpe': (SiMLPeConfig, 'simlpe')}[self.kind]
        options = dict(model[section])
        simlpe = dict(model['simlpe'], heading_joints=self.skeleton.heading_joints)   # the 'turn' prior's
        if self.kind == 'simlpe':
            options = simlpe
        elif self.kind == 'gan':
            options['heading_joints'] = self.skeleton.heading_joints
            if options['backbone'] == 'simlpe':
                options['simlpe'] = simlpe
        self.network_config = asdict(config_class(joints, labels, self.seed_frames, self.future_frames,
                                                  **options))
        try:          # the networks check their options against the data's shapes (seed, future frames)
            self.network = ckpt.build_network(self.kind, self.network_config)
        except ValueError as error:
            raise ConfigError(f'model.{section}: {error} (this data: {self.seed_frames} seed frames, '
                              f'{self.future_frames} future frames)') from None
        if hasattr(self.network, 'set_normalizer'):            # the 'turn' prior works in metres
            self.network.set_normalizer(self.normalizer.mean, self.normalizer.std)
        if self.kind == 'gan':
            self.critic = Critic(CriticConfig(joints, labels, **model['critic']))
            self.classifier = Classifier(ClassifierConfig(joints, labels, **model['classifier']))
        else:
            self.critic = self.classifier = None
        self.networks = {'network': self.network, 'critic': self.critic, 'classifier': self.classifier}
        for net in self.networks.values():
            if net is not None:
                net.to(self.device)
        betas = tuple(train['betas'])
        self.generator_objective = wrap(GeneratorObjective(
            self.network, self.critic, self.classifier, self.normalizer, self.skeleton, self.seed_frames,
            self.future_frames, loss['skeleton_form'], loss['distance'], loss['blend_form'],
            train['critic_long'], train['variety_samples']), self.context)
        self.optimizers = {'network': torch.optim.Adam(self.network.parameters(), train['lr_generator'],
                                                       betas=betas)}
        if self.critic is not None:
            self.critic_objective = wrap(CriticObjective(self.critic, loss['gp_weight']), self.context)
            self.classifier_objective = wrap(ClassifierObjective(self.classifier), self.context)
            self.optimizers['critic'] = torch.optim.Adam(self.critic.parameters(), train['lr_critic'],
                                                         betas=betas)
            self.optimizers['classifier'] = torch.optim.Adam(self.classifier.parameters(),
                                                             train['lr_classifier'], betas=betas)
        self.drift = None                  # lever K: the pool of the forecaster's own rollouts
        if train['drift_fraction'] > 0:
            self.drift = DriftSeeds(self.windows, self.labels, self.seed_frames, self.future_frames,
                                    self.skeleton, ds.fps, train['batch_size'], train['drift_horizons'],
                                    torch.Generator().manual_seed(seed + 17),
                                    velocity_weight=train['drift_velocity_weight'])
        self.step = 0
        self.elapsed = 0.0
        self.last_row = {}

    # ---- data -----------------------------------------------------------------------------------------

    def sample_batch(self, transitions: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Return windows (B, T_s + k T_f, J, 3) metres and one-hot control (B, L), drawn with replacement.

        See :meth:`sample_generator_batch`; this is its (windows, control) without the row mask.
        """
        windows, control, _ = self.sample_generator_batch(transitions)
        return windows, control

    def sample_generator_batch(self, transitions: bool = False):
        """Return windows (B, T_s + k T_f, J, 3) metres, one-hot control (B, L) and ``made_seed`` (B,) bool.

        Bodies are scaled by ``training.body_scale``; with ``transitions`` (the generator's batches), a
        ``training.transition_fraction`` of the rows become label-switch windows and a
        ``training.recovery_fraction`` get a tilted, lifted seed whose future recovers (recovery data),
        and a ``training.drift_fraction`` a seed from the forecaster's own rollouts with the nearest real
        future (the pool advances one horizon per such batch). ``made_seed`` marks the rows whose seed
        is no longer a real one (drift and recovery rows; a transition row keeps its real seed).
        """
        train = self.config['training']
        index = torch.randint(len(self.windows), (train['batch_size'],), generator=self.data_rng)
        windows, labels = self.windows[index], self.labels[index]
        if transitions and train['transition_fraction'] > 0:
            windows, labels = transition_windows(windows, labels, train['transition_fraction'],
                                                 self.seed_frames, self.data_rng)
        # after the transitions, so a row's seed and the future it was given are one body's
        windows = scale_bodies(windows, train['body_scale'], self.data_rng)
        real_seeds = windows[:, :self.seed_frames]
        if transitions and self.drift is not None:
            self.drift.advance(self.network, self.normalizer, len(self.label_names))
            windows, labels = self.drift.replace(windows, labels, train['drift_fraction'])
        if transitions and train['recovery_fraction'] > 0:
            windows = recovery_windows(windows, train['recovery_tilt_degrees'], train['recovery_lift_m'],
                                       train['recovery_fraction'], self.seed_frames, self.future_frames,
                                       self.data_rng)
        moved = (windows[:, :self.seed_frames] - real_seeds).abs().flatten(1).amax(1)     # (B,) metres
        made_seed = moved > 1e-5                       # the rotation of an unchosen row rounds, no more
        return windows.to(self.device), self.eye[labels].to(self.device), made_seed.to(self.device)

    def loss_weights(self, step: int) -> dict:
        """Return the generator loss weights at ``step`` (warm-up, then decaying reconstruction)."""
        loss, train = self.config['loss'], self.config['training']
        warm = step < train['warmup_steps'] or self.critic is None
        decay = min(1.0, max(0.0, step - train['warmup_steps']) / max(1, loss['reconstruction_decay_steps']))
        reconstruction = loss['reconstruction']
        if step >= train['warmup_steps']:
            reconstruction += (loss['reconstruction_final'] - loss['reconstruction']) * decay
        return {'adversarial': 0.0 if warm else loss['adversarial'], 'skeleton': loss['skeleton'],
                'blend': loss['blend'], 'class': 0.0 if warm else loss['class'],
                'reconstruction': reconstruction, 'velocity': loss['velocity'], 'speed': loss['speed'],
                'floor': loss['floor']}

    # ---- stages ---------------------------------------------------------------------------------------

    def critic_stage(self) -> dict:
        """n_critic critic updates on real vs generated motions; only the critic moves."""
        stats = {}
        for _ in range(self.config['training']['n_critic']):
            windows, control = self.sample_batch()
            with torch.no_grad():
                roll = rollout(self.network, windows, control, self.normalizer, self.skeleton,
                               self.seed_frames, self.future_frames, self.num_windows)
                if self.config['training']['critic_long']:
                    real, fake = windows, long_motion(roll)
                    scored_control = control
                else:
                    real, fake = roll.real, torch.cat([roll.seed, roll.future], 1)
                    scored_control = roll.control
                real, fake = self.normalizer.normalize(real), self.normalizer.normalize(fake)
            loss, stats = self.critic_objective(real, fake, scored_control)
            self.optimizers['critic'].zero_grad(set_to_none=True)
            loss.backward()
            self.optimizers['critic'].step()
            stats['critic_total'] = loss.item()
        return stats

    def classifier_stage(self) -> dict:
        """One classifier update on real future windows only; only the classifier moves."""
        windows, control = self.sample_batch()
        future = self.normalizer.normalize(windows[:, self.seed_frames:self.seed_frames + self.future_frames])
        loss, stats = self.classifier_objective(future, control)
        self.optimizers['classifier'].zero_grad(set_to_none=True)
        loss.backward()
        self.optimizers['classifier'].step()
        return stats

    def generator_lr(self, step: int) -> float:
        """Return the forecaster's learning rate at ``step``: linear, lr_generator to lr_generator_final."""
        train = self.config['training']
        fraction = min(1.0, step / max(1, train['steps'] - 1))
        return train['lr_generator'] + (train['lr_generator_final'] - train['lr_generator']) * fraction

    def generator_stage(self, step: int) -> dict:
        """n_generator updates of the forecaster over k-window rollouts; critic and classifier frozen."""
        weights = self.loss_weights(step)
        terms = {}
        for group in self.optimizers['network'].param_groups:
            group['lr'] = self.generator_lr(step)
        train = self.config['training']
        for _ in range(train['n_generator']):
            windows, control, made_seed = self.sample_generator_batch(transitions=True)
            skip = made_seed if train['adversarial_real_seeds_only'] else None
            loss, terms, _ = self.generator_objective(windows, control, weights, self.num_windows,
                                                      train['detach_rollout'], train['control_swap_fraction'],
                                                      train['seed_noise_m'], skip)
            self.optimizers['network'].zero_grad(set_to_none=True)
            loss.backward()
            self.optimizers['network'].step()
            terms['generator_total'] = loss.item()
        terms['w_reconstruction'] = weights['reconstruction']
        terms['lr_generator'] = self.generator_lr(step)
        return terms

    def train_step(self) -> dict:
        """Run one step of every stage; return the logged values."""
        row = {}
        adversarial = self.critic is not None and self.step >= self.config['training']['warmup_steps']
        if adversarial:
            row.update(self.critic_stage())
        if self.classifier is not None:
            row.update(self.classifier_stage())
        row.update(self.generator_stage(self.step))
        row['stage'] = 'adversarial' if adversarial else ('warmup' if self.critic is not None else 'mse')
        self.step += 1
        return row

    # ---- predictor, checkpoints, resume ------------------------------------------------------------

    def seed_windows(self) -> dict:
        """Return label -> (T_s, J, 3): each label's first non-mirrored train window (else val/test)."""
        windows = {}
        for name in ('train', 'val', 'test'):
            split = self.dataset.split(name)
            for i in np.flatnonzero(~split.mirrored):
                label = self.label_names[int(split.labels[i])]
                windows.setdefault(label, split.windows[i, :self.seed_frames])
        return windows

    def predictor(self):
        """Return a NetworkPredictor sharing this trainer's forecaster (leave it in train mode after use)."""
        from motion_synth_node.predictor import NetworkPredictor

        return NetworkPredictor(self.network, kind=self.kind, skeleton=self.skeleton,
                                normalizer=self.normalizer, label_names=self.label_names,
                                fps=self.dataset.fps,
                                seed_frames=self.seed_frames, future_frames=self.future_frames,
                                seed_windows=self.seed_windows(), device=str(self.device),
                                **self.config['predictor'])

    def save_model(self, path, extra: dict | None = None) -> Path:
        """Write the predictor checkpoint (forecaster + metadata + seed windows)."""
        ds = self.dataset
        summary = {'sources': [Path(s).name for s in ds.meta.get('sources', [])],
                   'takes': ds.meta.get('takes', []), 'split': ds.meta.get('split', {}),
                   'data_config': ds.meta.get('config', {}),
                   'windows': {name: len(ds.split(name)) for name in ('train', 'val', 'test')},
                   'data_sha256': self.data_sha256}
        return ckpt.save_checkpoint(
            path, kind=self.kind, network=self.network, network_config=self.network_config,
            skeleton=self.skeleton, normalizer=self.normalizer, label_names=self.label_names, fps=ds.fps,
            seed_frames=self.seed_frames, future_frames=self.future_frames, seed_windows=self.seed_windows(),
            predictor_options=self.config['predictor'], data_summary=summary, train_config=self.config,
            extra={'step': self.step, 'wall_s': round(self.elapsed, 1), **(extra or {})},
            motion_db=ds.motion_db)

    @functools.cached_property
    def data_sha256(self) -> str:
        """The dataset's fingerprint (``PreparedDataset.fingerprint``): a resume must train on the same."""
        return self.dataset.fingerprint()

    def save_state(self, path) -> Path:
        """Write everything ``--resume`` needs: networks, optimisers, step, RNG states."""
        tensors, optimizers = {}, {}
        for name, net in self.networks.items():
            if net is not None:
                tensors.update({f'{name}.{key}': value for key, value in net.state_dict().items()})
        for name, optimizer in self.optimizers.items():
            opt_tensors, optimizers[name] = ckpt.optimizer_state_to_tensors(f'optimizer.{name}',
                                                                            optimizer.state_dict())
            tensors.update(opt_tensors)
        rng_tensors, rng_meta = ckpt.rng_state()
        tensors.update(rng_tensors)
        tensors['rng.data'] = self.data_rng.get_state()
        if self.drift is not None:
            tensors.update({f'drift.{name}': value for name, value in self.drift.state().items()})
        meta = {'kind': 'train_state', 'step': self.step, 'elapsed': self.elapsed, 'config': self.config,
                'optimizers': optimizers, 'rng': rng_meta, 'data_sha256': self.data_sha256}
        return ckpt.write_container(path, tensors, meta)

    def load_state(self, path) -> None:
        """Restore :meth:`save_state` output; ConfigError if the run's config differs."""
        tensors, meta = ckpt.read_container(path)
        if meta.get('kind') != 'train_state':
            raise CheckpointError(f'{path}: not a training state file')
        from motion_synth_node.training.config import DEFAULTS, flatten_config

        # options added after the state was written count as their (behaviour-preserving) defaults
        ours = flatten_config(self.config)
        theirs = {**flatten_config(DEFAULTS), **flatten_config(meta['config'])}
        changed = sorted(key for key in set(ours) | set(theirs)
                         if ours.get(key) != theirs.get(key) and key not in RESUMABLE_CHANGES)
        if changed:
            details = ', '.join(f'{key} ({theirs.get(key)!r} -> {ours.get(key)!r})' for key in changed)
            raise ConfigError(f'{path}: cannot resume with a different config; changed: {details}')
        started_on = meta.get('data_sha256')             # states written before 2026-12-24 have none
        if started_on is not None and started_on != self.data_sha256:
            raise ConfigError(f'{path}: cannot resume: the training data changed since the run started '
                              f'(train windows, labels or normaliser; sha256 {started_on[:12]} -> '
                              f'{self.data_sha256[:12]}); --overwrite starts the run afresh on the new data')
        for name, net in self.networks.items():
            if net is not None:
                net.load_state_dict({key[len(name) + 1:]: value for key, value in tensors.items()
                                     if key.startswith(f'{name}.')})
        for name, optimizer in self.optimizers.items():
            optimizer.load_state_dict(ckpt.optimizer_state_from_tensors(f'optimizer.{name}', tensors,
                                                                        meta['optimizers'][name]))
        self.step, self.elapsed = int(meta['step']), float(meta['elapsed'])
        if self.context.rank == 0:
            ckpt.set_rng_state(tensors, meta['rng'])
            self.data_rng.set_state(tensors['rng.data'])
            if self.drift is not None:
                self.drift.load_state({key[len('drift.'):]: value for key, value in tensors.items()
                                       if key.startswith('drift.')})
        else:  # other ranks: fresh, rank- and step-specific streams (statistically, not bitwise, the same)
            seed = self.config['training']['seed'] + 1000 * self.context.rank + 7919 * self.step
            random.seed(seed)
            np.random.seed(seed)
            torch.manual_seed(seed)
            self.data_rng.manual_seed(seed)

    # ---- evaluation and samples -------------------------------------------------------------------

    def quick_eval(self, split: str = 'val', limit: int = 256) -> dict:
        """Return mean joint errors (mm) of the first window on ``split``, model and zero-velocity."""
        from motion_synth_node.training.samples import mean_joint_error

        data = self.dataset.split(split)
        if not len(data):
            return {}
        index = np.linspace(0, len(data) - 1, min(limit, len(data))).astype(int)
        windows = data.windows[index]
        seeds = windows[:, :self.seed_frames]
        target = windows[:, self.seed_frames:self.seed_frames + self.future_frames]
        control = self.eye.numpy()[data.labels[index]]
        noise = torch.Generator(self.device).manual_seed(0)
        future = self.predictor().predict(seeds, control, generator=noise)
        self.network.train()
        error = mean_joint_error(future, target)
        zero = mean_joint_error(np.repeat(seeds[:, -1:], self.future_frames, axis=1), target)
        return {f'{split}_mm_first_frame': float(error[0]), f'{split}_mm_last_frame': float(error[-1]),
                f'{split}_mm_mean': float(error.mean()), f'{split}_zero_velocity_mm_mean': float(zero.mean())}

    def write_sample(self, name: str) -> None:
        """Roll the model out from every label's seed window for ``sample_windows`` windows; NPZ + PNG."""
        from motion_synth_node.training.samples import rollout_predictor, write_sample

        predictor = self.predictor()
        labels = list(predictor.seed_windows)
        seeds = np.stack([predictor.seed_windows[label] for label in labels])
        control = np.stack([predictor.label_vector(label) for label in labels])
        motion = rollout_predictor(predictor, seeds, control, self.config['training']['sample_windows'],
                                   generator=torch.Generator(self.device).manual_seed(0))
        self.network.train()
        write_sample(self.out_dir / 'samples' / name, motion, labels, self.skeleton, self.seed_frames,
                     self.dataset.fps)

    # ---- the loop -------------------------------------------------------------------------------------

    def _open_logs(self, resume: bool):
        from torch.utils.tensorboard import SummaryWriter

        path = self.out_dir / 'losses.csv'
        rows = []
        if resume and path.is_file():  # drop rows written after the checkpoint we resume from
            with open(path, newline='') as stream:
                rows = [row for row in csv.DictReader(stream) if int(row['step']) <= self.step]
            if rows:                   # the losses a finished run reports again, if no step is left
                self.last_row = {key: int(value) if key == 'step' else float(value)
                                 for key, value in rows[-1].items()
                                 if key not in ('stage', 'wall_s') and value not in ('', None)}
        stream = open(path, 'w', newline='')
        writer = csv.DictWriter(stream, fieldnames=CSV_COLUMNS, extrasaction='ignore')
        writer.writeheader()
        writer.writerows(rows)
        # on resume, TensorBoard drops the earlier files' events from the first step logged again
        events = SummaryWriter(str(self.out_dir / 'events'), purge_step=self.step + 1 if resume else None)
        return stream, writer, events

    def checkpoint(self) -> None:
        """Write model + resume state (main process only)."""
        if self.context.is_main:
            self.save_model(self.out_dir / MODEL_FILE, extra={'losses': self.last_row})
            self.save_state(self.out_dir / STATE_FILE)

    def run(self, resume: bool = False, overwrite: bool = True) -> dict:
        """Train to ``training.steps``; return a summary (final losses, quick eval numbers, wall time).

        ``resume`` continues the run in ``out_dir``. Otherwise a run already there (:func:`check_out_dir`)
        is refused with ConfigError when ``overwrite`` is false; when true it is removed first, with a
        warning (model, resume state, logs, summary, ``events/`` and ``samples/``: TensorBoard then shows
        one run, not this one on top of the earlier ones). ``motion-synth train`` passes its
        ``--overwrite`` flag (off: such a folder is refused); ``compare`` retrains a stale run with it.
        """
        from tqdm import tqdm

        train = self.config['training']
        state_path = self.out_dir / STATE_FILE
        earlier = check_out_dir(self.out_dir, resume, overwrite)
        if self.context.enabled:      # every process has looked before the main one changes anything
            torch.distributed.barrier()
        if earlier and self.context.is_main:
            print(f'warning: --out {self.out_dir} held an earlier training run; replacing it (removed '
                  f'{", ".join(path.name for path in earlier)})', file=sys.stderr)
            remove_run(earlier)
        if resume:
            if not state_path.is_file():
                raise CheckpointError(f'--resume: no {state_path} to resume from')
            self.load_state(state_path)
        main = self.context.is_main
        if main:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            (self.out_dir / 'config.json').write_text(json.dumps(self.config, indent=2))
            stream, writer, events = self._open_logs(resume)
        bar = tqdm(total=train['steps'], initial=self.step, disable=not self.progress, unit='step',
                   desc=f'train {self.kind}')
        started = time.monotonic() - self.elapsed
        try:
            while self.step < train['steps']:
                row = self.train_step()
                self.elapsed = time.monotonic() - started
                row.update(step=self.step, wall_s=round(self.elapsed, 2))
                self.last_row = {k: v for k, v in row.items() if k not in ('stage', 'wall_s')}
                if main:
                    writer.writerow(row)
                    for key, value in row.items():
                        if isinstance(value, float) and key != 'wall_s':
                            events.add_scalar(f'loss/{key}', value, self.step)
                    if self.step % train['log_every'] == 0 or self.step == train['steps']:
                        stream.flush()
                        events.flush()
                        bar.set_postfix({k: f'{row[k]:.3g}' for k in ('reconstruction', 'wasserstein',
                                                                    'skeleton', 'blend') if k in row})
                    if train['sample_every'] and self.step % train['sample_every'] == 0:
                        self.write_sample(f'step_{self.step:07d}')
                    if self.step % train['checkpoint_every'] == 0 and self.step < train['steps']:
                        stream.flush()                # a resume keeps the rows up to here: on disk first
                        events.flush()
                        self.checkpoint()
                bar.update(1)
        finally:
            bar.close()
            if main:
                stream.close()
                events.close()
        summary = {'step': self.step, 'wall_s': round(self.elapsed, 1), 'losses': self.last_row,
                   'processes': self.context.world_size, 'data_sha256': self.data_sha256}
        if self.context.enabled:  # DDP keeps replicas in lock-step; verify it bit for bit
            summary['replicas_identical'] = replicas_identical(
                [net for net in self.networks.values() if net is not None], self.context)
            if not summary['replicas_identical']:
                raise RuntimeError('DDP replicas diverged: parameters differ between processes')
        if main:
            summary.update(self.quick_eval('val'))
            summary.update(self.quick_eval('test'))
            self.save_model(self.out_dir / MODEL_FILE, extra={'losses': self.last_row, 'eval': summary})
            self.save_state(state_path)
            if train['sample_every']:
                self.write_sample('final')
            (self.out_dir / 'summary.json').write_text(json.dumps(summary, indent=2))
        return summary
