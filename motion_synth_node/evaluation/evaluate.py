"""Evaluate predictors on held-out real motion: every metric, several training seeds, mean ± std.

One :class:`EvalData` (test windows, real references per label, the
recogniser) is shared by every predictor so all of them are measured on the
same windows. :func:`evaluate_predictor` returns one run's scalar metrics,
curves and a stored sample; :func:`aggregate` groups runs of one model kind
(different training seeds) into mean ± std; :func:`write_results` writes
``results.json``, ``results.csv``, ``runs.csv`` and ``samples.safetensors``.
"""
from __future__ import annotations

import copy
import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import torch

from motion_synth_node.errors import ConfigError, MotionDataError
from motion_synth_node.evaluation import metrics
from motion_synth_node.evaluation.recognizer import ActionRecognizer
from motion_synth_node.evaluation.rollout import rollout
from motion_synth_node.predictor import MotionPredictor
from motion_synth_node.skeleton import Skeleton

RESULTS_FORMAT = 'motion_synth_node.evaluation/1'


@dataclass
class EvalConfig:
    """What to measure and on how much data (``config/eval/default.yaml`` documents each key)."""

    split: str = 'test'
    reference_splits: list = field(default_factory=lambda: ['test', 'val', 'train'])
    reference_windows_per_label: int = 64
    rollout_windows: int = 3
    include_mirrored: bool = False
    max_windows: int = 512
    angle_curve_frames: int = 70
    horizons_ms: list = field(default_factory=lambda: list(metrics.HORIZONS_MS))
    long_seconds: list = field(default_factory=lambda: [1, 10, 30])
    long_seeds_per_label: int = 2
    npss_frames: int = 30
    recognizer_stride: int = 10
    switch_before_s: float = 2.0
    switch_after_s: float = 4.0
    switch_targets_per_label: int = 2
    diversity_samples: int = 4
    diversity_windows: int = 32
    sample_label: str | None = None
    timing_calls: int = 20
    batch_size: int = 256
    seed: int = 0
    recognizer: dict = field(default_factory=dict)
    realism: dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, data: dict | None, source: str = 'evaluation config') -> EvalConfig:
        """Build from a dict; ConfigError names unknown keys and bad values."""
        data = dict(data or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f'{source}: unknown key(s) {unknown}; known keys: {sorted(known)}')
        config = cls(**data)
        for name in ('rollout_windows', 'max_windows', 'angle_curve_frames', 'long_seeds_per_label',
                     'reference_windows_per_label',
                     'npss_frames', 'recognizer_stride', 'diversity_samples', 'diversity_windows',
                     'batch_size'):
            value = getattr(config, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f'{source}: {name} must be a positive integer, got {value!r}')
        if config.diversity_samples < 2:
            raise ConfigError(f'{source}: diversity_samples must be at least 2')
        if not config.long_seconds or any(float(s) <= 0 for s in config.long_seconds):
            raise ConfigError(f'{source}: long_seconds must be positive seconds, got {config.long_seconds}')
        config.realism_config()  # validates the block
        return config

    def realism_config(self):
        """Return the parsed ``realism`` block (a RealismConfig)."""
        from motion_synth_node.evaluation.realism import RealismConfig
        return RealismConfig.from_dict(self.realism)


@dataclass
class EvalData:
    """Held-out windows and the real references every predictor is compared with.

    Attributes:
        skeleton, label_names, fps, seed_frames: of the data.
        step_frames: future frames of one prediction in the data (``future_frames``).
        windows: (N, T, J, 3) held-out real windows in metres, canonicalised on
            the last seed frame; frames seed_frames.. are the ground-truth future.
        labels: (N,) label index of each window into label_names.
        reference_windows, reference_labels: (M, T, J, 3), (M,) real windows of
            every label, from the first of ``reference_splits`` holding that
            label: seeds of the long rollouts and the real motion they are
            compared with (labels without a held-out take come from train).
        reference_split: label name -> split its reference windows came from.
        train_windows, train_labels: the real training windows (for the recogniser).
        train_mirrored: (N_train,) bool, True for the mirror-augmented training windows.
        summary: where the data came from (JSON-able).
        as_trained: (windows, labels, mirrored) of the training split at the data config's own
            window length, the motion the model trained on (``pad_short`` holds a one-shot
            clip to that length, not to the evaluation's K horizons); the realism
            reference's real motion. None: the same as ``train_windows``.

    """

    skeleton: Skeleton
    label_names: list
    fps: float
    seed_frames: int
    step_frames: int
    windows: np.ndarray
    labels: np.ndarray
    reference_windows: np.ndarray
    reference_labels: np.ndarray
    reference_split: dict
    train_windows: np.ndarray
    train_labels: np.ndarray
    summary: dict
    train_mirrored: np.ndarray | None = None
    as_trained: tuple | None = None

    @property
    def future_frames(self) -> int:
        """Ground-truth future frames per window."""
        return self.windows.shape[1] - self.seed_frames

    def reference_indices(self, label: int) -> np.ndarray:
        """Return the reference window indices of one label."""
        return np.flatnonzero(self.reference_labels == label)


def load_eval_data(config: EvalConfig, data_config=None, dataset_dir=None, progress: bool = True) -> EvalData:
    """Prepare (or load) the dataset and pick the held-out windows.

    Args:
        config: evaluation config (split, rollout_windows K: ground truth of
            K horizons, mirrored windows or not, window cap).
        data_config: data config path or dict, prepared with ``rollout_windows``
            set to ``config.rollout_windows`` so the ground truth is long enough.
        dataset_dir: a saved PreparedDataset instead (its own K is used).
        progress: show the data preparation's progress bar.

    """
    from motion_synth_node.data.prepared import PreparedDataset, prepare_dataset
    if dataset_dir is not None:
        dataset = PreparedDataset.load(dataset_dir)
        source = str(dataset_dir)
    elif data_config is not None:
        dataset = prepare_dataset(_with_rollout_windows(data_config, config.rollout_windows),
                                  progress=progress)
        source = str(data_config) if not isinstance(data_config, dict) else 'data config (dict)'
    else:
        raise ConfigError('evaluation needs a data config (--data) or a prepared dataset (--dataset)')
    data = eval_data_from_dataset(dataset, config, source)
    if data_config is not None and dataset_dir is None:
        from motion_synth_node.data.config import load_data_config
        own = load_data_config(data_config)
        if int(own['rollout_windows']) != int(config.rollout_windows):
            train = prepare_dataset(own, progress=progress).split('train')
            data.as_trained = (np.asarray(train.windows, dtype=np.float32),
                               np.asarray(train.labels, dtype=np.int64),
                               np.asarray(train.mirrored, dtype=bool))
    return data


def _with_rollout_windows(data_config, rollout_windows: int) -> dict:
    """Return the full data config with ``rollout_windows`` overridden."""
    from motion_synth_node.data.config import load_data_config
    config = load_data_config(data_config)
    config['rollout_windows'] = int(rollout_windows)
    return config


def eval_data_from_dataset(dataset, config: EvalConfig, source: str = '') -> EvalData:
    """Pick held-out windows of ``config.split`` and reference windows per label from a PreparedDataset."""
    rng = np.random.default_rng(config.seed)
    held_out = dataset.split(config.split)
    index = _unmirrored(held_out, config)
    if index.size == 0:
        raise MotionDataError(f'{source}: the {config.split} split has no windows to evaluate on')
    if index.size > config.max_windows:
        index = _cover_labels(np.sort(rng.choice(index, config.max_windows, replace=False)), index,
                              held_out.labels, rng)
    label_names = list(dataset.label_names)
    reference, reference_labels, reference_split = [], [], {}
    for label in range(len(label_names)):
        for split_name in config.reference_splits:
            windows = dataset.split(split_name)
            rows = _unmirrored(windows, config)
            rows = rows[windows.labels[rows] == label]
            if rows.size:
                if rows.size > config.reference_windows_per_label:
                    rows = np.sort(rng.choice(rows, config.reference_windows_per_label, replace=False))
                reference.append(np.asarray(windows.windows[rows], dtype=np.float32))
                reference_labels.append(np.full(rows.size, label, dtype=np.int64))
                reference_split[label_names[label]] = split_name
                break
    if not reference:
        raise MotionDataError(f'{source}: no reference windows in splits {config.reference_splits}')
    windows = np.asarray(held_out.windows[index], dtype=np.float32)
    labels = np.asarray(held_out.labels[index], dtype=np.int64)
    takes = dataset.meta.get('takes')
    summary = {
        'source': source, 'split': config.split, 'windows': int(len(index)),
        'window_frames': int(windows.shape[1]), 'seed_frames': int(dataset.seed_frames),
        'fps': float(dataset.fps), 'mirrored_included': bool(config.include_mirrored),
        'windows_per_label': _counts(labels, label_names),
        'labels_without_windows': [name for k, name in enumerate(label_names) if not np.any(labels == k)],
        'takes': sorted({str(takes[t]) for t in held_out.takes[index]}) if takes else [],
        'reference_split': reference_split,
        'reference_windows_per_label': _counts(np.concatenate(reference_labels), label_names),
    }
    train = dataset.split('train')
    return EvalData(skeleton=dataset.skeleton, label_names=label_names, fps=float(dataset.fps),
                    seed_frames=int(dataset.seed_frames), step_frames=int(dataset.future_frames),
                    windows=windows, labels=labels,
                    reference_windows=np.concatenate(reference),
                    reference_labels=np.concatenate(reference_labels), reference_split=reference_split,
                    train_windows=np.asarray(train.windows, dtype=np.float32),
                    train_labels=np.asarray(train.labels, dtype=np.int64), summary=summary,
                    train_mirrored=np.asarray(train.mirrored, dtype=bool))


def _unmirrored(windows, config: EvalConfig) -> np.ndarray:
    keep = np.ones(len(windows.labels), dtype=bool) if config.include_mirrored else ~windows.mirrored
    return np.flatnonzero(keep)


def _cover_labels(chosen: np.ndarray, pool: np.ndarray, labels: np.ndarray, rng) -> np.ndarray:
    """Return ``chosen`` (indices drawn from ``pool``) with every label of ``pool`` in it.

    Each label it missed gets one window in place of one of its most frequent label's, so a rare
    label is not left out of a subsample.
    """
    chosen = chosen.copy()
    for label in np.setdiff1d(np.unique(labels[pool]), labels[chosen]):
        names, counts = np.unique(labels[chosen], return_counts=True)
        if counts.max() < 2:                  # fewer windows than labels: one each as far as they go
            break
        drop = rng.choice(np.flatnonzero(labels[chosen] == names[np.argmax(counts)]))
        chosen[drop] = rng.choice(pool[labels[pool] == label])
    return np.sort(chosen)


def _counts(labels: np.ndarray, label_names) -> dict:
    return {label_names[k]: int(n) for k, n in zip(*np.unique(labels, return_counts=True), strict=True)}


def check_compatible(predictor: MotionPredictor, data: EvalData, name: str):
    """Raise ConfigError when the predictor cannot be evaluated on ``data``."""
    problems = []
    if list(predictor.skeleton.joint_names) != list(data.skeleton.joint_names):
        problems.append(f'joints {list(predictor.skeleton.joint_names)} != '
                        f'data {list(data.skeleton.joint_names)}')
    missing = sorted(set(data.label_names) - set(predictor.label_names))
    if missing:
        problems.append(f'labels {missing} of the data are unknown to the model')
    if abs(predictor.fps - data.fps) > 1e-6:
        problems.append(f'fps {predictor.fps} != data {data.fps}')
    if predictor.seed_frames > data.seed_frames:
        problems.append(f'needs {predictor.seed_frames} seed frames, the data has {data.seed_frames}')
    if problems:
        raise ConfigError(f'{name} does not fit the evaluation data: ' + '; '.join(problems))


@dataclass
class References:
    """Real motion statistics per label, computed once for every predictor."""

    energy: dict          # label index -> mean joint speed (m/s) of its real windows
    npss_features: dict   # label index -> (M, npss_frames, A) joint angles of real crops
    mean_step: float      # mean frame-to-frame joint displacement (m) of all held-out windows
    recognizer_real_accuracy: float
    recognizer_real_per_label: dict
    realism: object = None  # realism.RealismReference, or None when the realism evaluation is off


def build_references(data: EvalData, recognizer: ActionRecognizer, config: EvalConfig) -> References:
    """Compute real-motion energy, NPSS crops and the recogniser's accuracy on real held-out windows."""
    energy, features = {}, {}
    width = config.npss_frames
    for label in np.unique(data.reference_labels):
        windows = data.reference_windows[data.reference_indices(label)]
        energy[int(label)] = metrics.motion_energy(windows, data.fps)
        if windows.shape[1] < width:
            raise ConfigError(f'npss_frames {width} is longer than the held-out windows ({windows.shape[1]})')
        crops = [windows[:, s:s + width] for s in range(0, windows.shape[1] - width + 1, max(1, width // 2))]
        features[int(label)] = metrics.joint_angles(np.concatenate(crops), data.skeleton)
    held_out = recognizer.predict_sequence(data.windows, config.recognizer_stride) == data.labels[:, None]

    def real_per_label(stride: int) -> dict:                     # label -> accuracy on its reference windows
        hits = recognizer.predict_sequence(data.reference_windows, stride) == data.reference_labels[:, None]
        return {data.label_names[k]: float(hits[data.reference_labels == k].mean())
                for k in np.unique(data.reference_labels)}

    per_label = real_per_label(config.recognizer_stride)
    realism_reference = None
    realism_config = config.realism_config()
    if realism_config.enabled:
        from motion_synth_node.evaluation.realism import build_reference
        stride = realism_config.recognizer_stride                      # as the generated frames are read
        realism_reference = build_reference(
            data, per_label if stride == config.recognizer_stride else real_per_label(stride))
    return References(energy=energy, npss_features=features, mean_step=metrics.mean_step(data.windows),
                      recognizer_real_accuracy=float(held_out.mean()), recognizer_real_per_label=per_label,
                      realism=realism_reference)


def label_controls(predictor: MotionPredictor, data: EvalData, labels: np.ndarray) -> np.ndarray:
    """One-hot controls (B, L_predictor) for data label indices (B,)."""
    return np.stack([predictor.label_vector(data.label_names[k]) for k in labels])


def heldout_rollout(predictor: MotionPredictor, data: EvalData, config: EvalConfig,
                    frames: int) -> np.ndarray:
    """Roll out ``frames`` frames (N, frames, J, 3) from every held-out window's seed, under its own label.

    Noise from ``config.seed``: the rollout behind the held-out MPJPE and angle curves.
    """
    controls = label_controls(predictor, data, data.labels)
    return rollout(predictor, data.windows[:, :data.seed_frames], controls, frames,
                   generator=_generator(config.seed), batch_size=config.batch_size)


def heldout_diversity(predictor: MotionPredictor, data: EvalData, config: EvalConfig) -> float:
    """Return the diversity (mm) of ``config.diversity_samples`` 1 s futures of held-out seeds.

    ``config.diversity_windows`` windows drawn with ``config.seed``, each under its own label, one noise
    stream per sample (:func:`~motion_synth_node.evaluation.metrics.diversity`).
    """
    rng = np.random.default_rng(config.seed + 3)
    diverse = rng.choice(len(data.windows), min(len(data.windows), config.diversity_windows), replace=False)
    controls = label_controls(predictor, data, data.labels[diverse])
    seed = data.windows[diverse, :data.seed_frames]
    samples = np.stack([rollout(predictor, seed, controls, predictor.future_frames,
                                generator=_generator(config.seed + 100 + s), batch_size=config.batch_size)
                        for s in range(config.diversity_samples)])
    return metrics.diversity(samples)


def _long_seed_indices(data: EvalData, config: EvalConfig) -> np.ndarray:
    rng = np.random.default_rng(config.seed + 1)
    chosen = []
    for label in np.unique(data.reference_labels):
        indices = data.reference_indices(label)
        chosen.extend(rng.choice(indices, min(len(indices), config.long_seeds_per_label), replace=False))
    return np.array(sorted(chosen), dtype=np.int64)


def _sample_label(data: EvalData, config: EvalConfig) -> int:
    present = [data.label_names[k] for k in np.unique(data.reference_labels)]
    if config.sample_label is not None:
        if config.sample_label not in present:
            raise ConfigError(f'sample_label {config.sample_label!r} has no reference windows; '
                              f'labels there: {present}')
        return data.label_names.index(config.sample_label)
    return data.label_names.index('walk' if 'walk' in present else present[0])


def _generator(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(int(seed))


def evaluate_predictor(predictor: MotionPredictor, data: EvalData, recognizer: ActionRecognizer,
                       references: References, config: EvalConfig, progress=None) -> dict:
    """Measure one predictor; return dict(metrics=..., curves=..., per_label=..., sample=...)."""
    fps, seed_frames, skeleton = data.fps, data.seed_frames, data.skeleton
    out_metrics, curves, per_label = {}, {}, {}

    def tick(what):
        if progress is not None:
            progress.set_postfix_str(what)
            progress.update(1)

    # --- short horizon: every held-out window, ground truth available -------------------------
    seed = data.windows[:, :seed_frames]
    truth = data.windows[:, seed_frames:]
    curve_frames = min(config.angle_curve_frames, truth.shape[1])
    short_frames = max(curve_frames, metrics.frame_index(max(config.horizons_ms), fps) + 1)
    generated = heldout_rollout(predictor, data, config, short_frames)
    usable = min(short_frames, truth.shape[1])
    curves['mean_angle_truth'] = metrics.mean_joint_angle(truth[:, :curve_frames], skeleton)
    curves['mean_angle_generated'] = metrics.mean_joint_angle(generated[:, :curve_frames], skeleton)
    curves['angle_deviation'] = np.abs(curves['mean_angle_generated'] - curves['mean_angle_truth'])
    out_metrics['angle_deviation_deg'] = float(curves['angle_deviation'].mean())
    curves['angle_deviation_paired'] = metrics.paired_mean_angle_deviation(
        generated[:, :curve_frames], truth[:, :curve_frames], skeleton)
    out_metrics['angle_deviation_paired_deg'] = float(curves['angle_deviation_paired'].mean())
    angle_error = metrics.angle_error(generated[:, :usable], truth[:, :usable], skeleton)
    position_error = metrics.mpjpe(generated[:, :usable], truth[:, :usable])
    curves['angle_error'], curves['mpjpe'] = angle_error, position_error
    for ms, value in metrics.at_horizons(angle_error, fps, config.horizons_ms).items():
        out_metrics[f'angle_error_deg@{ms}ms'] = value
    for ms, value in metrics.at_horizons(position_error, fps, config.horizons_ms).items():
        out_metrics[f'mpjpe_mm@{ms}ms'] = value
    out_metrics['blend_discontinuity'] = metrics.blend_discontinuity(seed, generated, data.windows)
    tick('short horizon')

    # --- long horizon: a few seeds per label, 30 s autoregressive rollouts ---------------------
    long_index = _long_seed_indices(data, config)
    long_labels = data.reference_labels[long_index]
    long_seed = data.reference_windows[long_index, :seed_frames]
    horizon = int(round(max(config.long_seconds) * fps))
    long_generated = rollout(predictor, long_seed, label_controls(predictor, data, long_labels), horizon,
                             generator=_generator(config.seed + 2), batch_size=config.batch_size)
    raw_generated = _raw_rollout(predictor, long_seed, label_controls(predictor, data, long_labels), horizon,
                                 config, long_generated)
    tick('long rollouts')
    second = int(round(fps))
    continued = np.concatenate([long_seed[:, -1:], long_generated], axis=1)  # generated frame i at i + 1
    for seconds in config.long_seconds:
        frames = int(round(seconds * fps))
        prefix = long_generated[:, :frames]
        out_metrics[f'bone_error_pct@{_s(seconds)}'] = metrics.bone_length_error(prefix, long_seed[:, 0],
                                                                                  skeleton)
        out_metrics[f'bone_error_raw_pct@{_s(seconds)}'] = metrics.bone_length_error(
            raw_generated[:, :frames], long_seed[:, 0], skeleton)
        last = long_generated[:, max(0, frames - second):frames]
        with_seed = continued[:, max(0, frames - second):frames + 1]  # the final second and the frame before
        ratios, spectra = [], []
        for label in np.unique(long_labels):
            rows = long_labels == label
            ratios.append(metrics.motion_energy(with_seed[rows], fps) / references.energy[int(label)])
            crops = last[rows][:, -config.npss_frames:] if last.shape[1] >= config.npss_frames else None
            if crops is not None:
                spectra.append(metrics.npss_against_set(metrics.joint_angles(crops, skeleton),
                                                        references.npss_features[int(label)]))
        out_metrics[f'energy_ratio@{_s(seconds)}'] = float(np.mean(ratios))
        out_metrics[f'npss@{_s(seconds)}'] = float(np.mean(spectra)) if spectra else float('nan')
    speeds = metrics.joint_speed(continued, fps)
    real_speed = np.array([references.energy[int(k)] for k in long_labels])[:, None]
    seconds_total = speeds.shape[1] // second
    curves['energy_ratio_per_second'] = (speeds[:, :seconds_total * second] / real_speed).reshape(
        len(long_labels), seconds_total, second).mean(axis=(0, 2))
    tick('long-horizon metrics')

    # --- control: the independent recogniser on generated motion ------------------------------
    predicted = recognizer.predict_sequence(long_generated, config.recognizer_stride)
    hits = predicted == long_labels[:, None]
    out_metrics['control_accuracy'] = float(hits.mean())
    per_label['control_accuracy'] = {data.label_names[k]: float(hits[long_labels == k].mean())
                                     for k in np.unique(long_labels)}
    out_metrics.update(_label_switch(predictor, data, recognizer, config))
    tick('control')

    # --- diversity (several samples from the same seed and label) and timing (batch 1) --------
    out_metrics['diversity_mm'] = heldout_diversity(predictor, data, config)
    first_control = label_controls(predictor, data, data.labels[:1])
    out_metrics['ms_per_horizon'] = _time_predictor(predictor, seed[:1], first_control, config.timing_calls)
    tick('diversity and timing')

    # --- realism: the served path (Synthesizer) over long rollouts, against real frames --------
    realism_rows = {}
    realism_config = config.realism_config()
    if references.realism is not None and realism_config.enabled:
        from motion_synth_node.evaluation import realism
        first = {data.label_names[k]: data.reference_windows[data.reference_indices(k)[0], :seed_frames]
                 for k in np.unique(data.reference_labels)}
        realism_rows = realism.evaluate_realism(predictor, references.realism, recognizer, realism_config,
                                                random_seed=config.seed + 6, fallback_seeds=first)
        out_metrics.update(realism.summary_metrics(realism_rows, realism_config))
        tick('realism')

    # --- one stored sample for the report's pose strips and animation --------------------------
    sample_label = _sample_label(data, config)
    row = int(np.flatnonzero(long_labels == sample_label)[0])
    sample = {'seed': long_seed[row], 'generated': long_generated[row],
              'truth': data.reference_windows[long_index[row]], 'label': data.label_names[sample_label]}
    return {'metrics': out_metrics, 'curves': {k: np.asarray(v).tolist() for k, v in curves.items()},
            'per_label': per_label, 'sample': sample, 'realism': realism_rows}


def _raw_rollout(predictor, seed, controls, horizon: int, config: EvalConfig,
                 served: np.ndarray) -> np.ndarray:
    """Return the rollout of the network's own output: bone re-projection off (same noise as ``served``).

    The predictor re-projects every bone onto the seed's lengths by default,
    which makes the served bone error ~0 for every model; the skeleton loss
    can only be judged on what the network itself generates.
    """
    if not getattr(predictor, 'reproject_bones', False):
        return served
    raw = copy.copy(predictor)                 # shares the network; the caller's predictor is untouched
    raw.reproject_bones = False
    return rollout(raw, seed, controls, horizon, generator=_generator(config.seed + 2),
                   batch_size=config.batch_size)


def _label_switch(predictor, data: EvalData, recognizer: ActionRecognizer, config: EvalConfig) -> dict:
    """Roll out under label a, switch to b; latency (frames) until the recogniser reports b."""
    present = np.unique(data.reference_labels)
    if len(present) < 2:
        return {'switch_latency_frames': float('nan'), 'switch_success': float('nan'),
                'switch_accuracy': float('nan')}
    rng = np.random.default_rng(config.seed + 4)
    sources, targets = [], []
    for label in present:
        others = present[present != label]
        for target in rng.choice(others, min(len(others), config.switch_targets_per_label), replace=False):
            sources.append(int(rng.choice(data.reference_indices(label))))
            targets.append(int(target))
    sources, targets = np.array(sources), np.array(targets)
    before = max(1, int(round(config.switch_before_s * data.fps / predictor.future_frames)))
    after = max(1, int(round(config.switch_after_s * data.fps / predictor.future_frames)))
    controls = np.stack([label_controls(predictor, data, data.reference_labels[sources])] * before
                        + [label_controls(predictor, data, targets)] * after)
    seed = data.reference_windows[sources, :data.seed_frames]
    generated = rollout(predictor, seed, controls, (before + after) * predictor.future_frames,
                        generator=_generator(config.seed + 5), batch_size=config.batch_size)
    motion = np.concatenate([seed, generated], axis=1)
    switch = data.seed_frames + before * predictor.future_frames  # first frame under the new label
    width = recognizer.window_frames
    if switch - width + 1 < 0:
        raise ConfigError('switch_before_s is too short for a recogniser window before the switch')
    # window k ends at frame switch + k
    predicted = recognizer.predict_sequence(motion[:, switch - width + 1:], stride=1)
    latencies = np.array([metrics.switch_latency(p, t) for p, t in zip(predicted, targets, strict=True)])
    final = predicted[:, -int(round(data.fps)):]
    shown = np.isfinite(latencies)
    return {'switch_latency_frames': float(np.mean(latencies[shown])) if shown.any() else float('nan'),
            'switch_success': float(shown.mean()),
            'switch_accuracy': float(np.mean(final == targets[:, None]))}


def _time_predictor(predictor, seed, control, calls: int) -> float:
    """Median milliseconds of one predict call (batch 1)."""
    generator = _generator(0)
    predictor.predict(seed, control, generator=generator)  # warm-up
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        predictor.predict(seed, control, generator=generator)
        times.append(time.perf_counter() - start)
    return float(1000.0 * np.median(times))


def _s(seconds) -> str:
    return f'{float(seconds):g}s'


def aggregate(runs: list[dict]) -> dict:
    """Group runs by ``run['group']``: metric mean and std over runs (sample std, None for one run).

    Curves are averaged over the runs of a group.
    """
    groups = {}
    for run in runs:
        groups.setdefault(run['group'], []).append(run)
    summary = {}
    for name, members in groups.items():
        keys = list(members[0]['metrics'])
        stats = {}
        for key in keys:
            values = np.array([m['metrics'].get(key, float('nan')) for m in members], dtype=np.float64)
            finite = values[np.isfinite(values)]
            stats[key] = {
                'mean': float(finite.mean()) if finite.size else None,
                'std': float(finite.std(ddof=1)) if finite.size > 1 else None,
                'n': int(finite.size),
            }
        curves = {}
        for key in members[0]['curves']:
            length = min(len(m['curves'][key]) for m in members)
            curves[key] = np.mean([m['curves'][key][:length] for m in members], axis=0).tolist()
        from motion_synth_node.evaluation.realism import aggregate_rows
        summary[name] = {'runs': [m['name'] for m in members], 'kind': members[0].get('kind'),
                         'metrics': stats, 'curves': curves,
                         'realism': aggregate_rows([m.get('realism') for m in members])}
    return summary


def write_results(out_dir, runs: list[dict], data: EvalData, references: References, config: EvalConfig,
                  extra: dict | None = None) -> Path:
    """Write results.json, results.csv (per group), runs.csv (per run), samples.safetensors."""
    from safetensors.numpy import save_file
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    groups = aggregate(runs)
    document = {
        'format': RESULTS_FORMAT,
        'created': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
        'config': asdict(config),
        'data': data.summary,
        'skeleton': data.skeleton.to_dict(),
        'label_names': data.label_names,
        'fps': data.fps,
        'seed_frames': data.seed_frames,
        'recognizer': {'real_accuracy': references.recognizer_real_accuracy,
                       'real_per_label': references.recognizer_real_per_label},
        'realism_reference': _realism_reference(references, config),
        'groups': groups,
        'runs': [{k: v for k, v in run.items() if k != 'sample'} for run in runs],
        **(extra or {}),
    }
    (out_dir / 'results.json').write_text(json.dumps(_finite(document), indent=1))
    keys = list(runs[0]['metrics'])
    with open(out_dir / 'results.csv', 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(['group', 'n'] + [f'{k}_{s}' for k in keys for s in ('mean', 'std')])
        for name, group in groups.items():
            row = [name, len(group['runs'])]
            for key in keys:
                row += [_cell(group['metrics'][key]['mean']), _cell(group['metrics'][key]['std'])]
            writer.writerow(row)
    with open(out_dir / 'runs.csv', 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(['group', 'run', 'source'] + keys)
        for run in runs:
            writer.writerow([run['group'], run['name'], run.get('source', '')]
                            + [_cell(run['metrics'][k]) for k in keys])
    _write_realism_csv(out_dir / 'realism.csv', runs, references)
    tensors, labels = {}, {}
    for index, run in enumerate(runs):
        for key in ('seed', 'generated', 'truth'):
            tensors[f'{index}/{key}'] = np.ascontiguousarray(run['sample'][key], dtype=np.float32)
        labels[str(index)] = {'group': run['group'], 'name': run['name'], 'label': run['sample']['label']}
    save_file(tensors, str(out_dir / 'samples.safetensors'), metadata={'runs': json.dumps(labels)})
    return out_dir / 'results.json'


def _realism_reference(references: References, config: EvalConfig) -> dict | None:
    """Return what results.json records of the realism evaluation's real side: targets, floor, real rows."""
    reference = references.realism
    if reference is None:
        return None
    realism_config = config.realism_config()
    return {'targets': realism_config.targets, 'variants': realism_config.variant_options(),
            'floor_z_m': reference.floor_z, 'foot_joints': [reference.bank.skeleton.joint_names[i]
                                                            for i in reference.feet],
            'real': {label: {'limb_speed_m_s': reference.speed[label],
                             'pelvis_height_m': reference.pelvis_height[label],
                             'frame_step_m': reference.step[label],
                             'bank_frames': int(len(reference.bank.poses(label)))}
                     for label in reference.speed},
            'rows': reference.rows}


def _write_realism_csv(path: Path, runs: list[dict], references: References):
    """One row per run, variant, condition, source, label and rollout length, then the real rows."""
    from motion_synth_node.evaluation.realism import QUANTITIES
    if references.realism is None:
        return
    columns = ['condition', 'source', 'label', 'seconds', *QUANTITIES, 'recognizer_accuracy', 'pass']
    with open(path, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(['group', 'run', 'variant', *columns])
        for run in runs:
            for variant, rows in (run.get('realism') or {}).items():
                for row in rows:
                    writer.writerow([run['group'], run['name'], variant]
                                    + [_cell(row.get(c)) if isinstance(row.get(c), float) else row.get(c)
                                       for c in columns])
        for row in references.realism.rows:
            writer.writerow(['real', 'real', ''] + [_cell(row.get(c)) if isinstance(row.get(c), float)
                                                    else ('' if row.get(c) is None else row.get(c))
                                                    for c in columns])


def _cell(value) -> str:
    return '' if value is None or (isinstance(value, float) and not math.isfinite(value)) else f'{value:.6g}'


def _finite(value):
    """Replace NaN/inf by None so results.json is strict JSON."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.ndarray):
        return _finite(value.tolist())
    return value
