"""The prepared dataset training reads: canonical windows per split + normaliser (no pickle).

On disk: ``dir/dataset.safetensors`` (``{split}.windows`` (N, T, J, 3)
float32, ``{split}.labels`` / ``{split}.takes`` (N,) int64,
``{split}.mirrored`` (N,) uint8, ``normalizer.mean`` / ``normalizer.std``
(J, 3), and the train clips' motion-matching database ``motion_db.frames`` /
``motion_db.segments``) and ``dir/dataset.json`` (skeleton, labels, frame
counts, meta).
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from motion_synth_node.data.clip import Clip
from motion_synth_node.data.config import load_data_config, window_frames
from motion_synth_node.data.normalization import Normalizer
from motion_synth_node.data.splits import SPLITS, describe_splits, plan_splits
from motion_synth_node.data.windows import canonical_windows, clip_windows
from motion_synth_node.errors import MotionDataError
from motion_synth_node.json_file import read_json
from motion_synth_node.motion_matching import MotionDatabase
from motion_synth_node.skeleton import Skeleton

FORMAT_VERSION = 1
WEIGHTS_FILE = 'dataset.safetensors'
META_FILE = 'dataset.json'


@dataclass
class WindowSet:
    """The windows of one split.

    Attributes:
        windows: (N, seed_frames + K * future_frames, J, 3) float32 metres,
            canonicalised on frame seed_frames - 1 (not normalised).
        labels: (N,) int64 index into ``label_names``.
        takes: (N,) int64 index into ``meta['takes']``.
        mirrored: (N,) bool, True for mirror-augmented windows.

    """

    windows: np.ndarray
    labels: np.ndarray
    takes: np.ndarray
    mirrored: np.ndarray

    def __len__(self) -> int:
        return int(self.windows.shape[0])


@dataclass
class PreparedDataset:
    """Canonical windows of every split, the skeleton, labels and the train-split normaliser."""

    skeleton: Skeleton
    label_names: list[str]
    fps: float
    seed_frames: int
    future_frames: int
    rollout_windows: int
    normalizer: Normalizer
    splits: dict[str, WindowSet]
    meta: dict = field(default_factory=dict)
    motion_db: MotionDatabase | None = None     # real train frames per label (None: prepared before it)

    @property
    def window_frames(self) -> int:
        """Frames per window: seed_frames + rollout_windows * future_frames."""
        return self.seed_frames + self.rollout_windows * self.future_frames

    def split(self, name: str) -> WindowSet:
        """Return the WindowSet of ``train``, ``val`` or ``test``."""
        if name not in self.splits:
            raise KeyError(f'unknown split {name!r}; splits: {", ".join(self.splits)}')
        return self.splits[name]

    def fingerprint(self) -> str:
        """Return a sha256 (hex) of what training reads: train windows, labels, label names, normaliser."""
        import hashlib

        digest = hashlib.sha256(json.dumps([self.label_names, self.fps, self.seed_frames,
                                            self.future_frames]).encode())
        train = self.splits.get('train')
        arrays = [(self.normalizer.mean, np.float32), (self.normalizer.std, np.float32)]
        if train is not None:
            arrays += [(train.windows, np.float32), (train.labels, np.int64), (train.mirrored, np.uint8)]
        for array, dtype in arrays:
            digest.update(str(array.shape).encode())
            digest.update(np.ascontiguousarray(array, dtype=dtype).reshape(-1).view(np.uint8))  # no copy
        return digest.hexdigest()

    def save(self, directory: str | Path) -> Path:
        """Write ``dataset.safetensors`` + ``dataset.json`` into ``directory``; return it."""
        from safetensors.numpy import save_file
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        tensors = {'normalizer.mean': self.normalizer.mean, 'normalizer.std': self.normalizer.std}
        for name, windows in self.splits.items():
            tensors[f'{name}.windows'] = np.ascontiguousarray(windows.windows, dtype=np.float32)
            tensors[f'{name}.labels'] = windows.labels.astype(np.int64)
            tensors[f'{name}.takes'] = windows.takes.astype(np.int64)
            tensors[f'{name}.mirrored'] = windows.mirrored.astype(np.uint8)
        header = {'format_version': FORMAT_VERSION, 'skeleton': self.skeleton.to_dict(),
                  'label_names': self.label_names, 'fps': self.fps, 'seed_frames': self.seed_frames,
                  'future_frames': self.future_frames, 'rollout_windows': self.rollout_windows,
                  'splits': list(self.splits), 'meta': self.meta}
        if self.motion_db is not None:
            db_tensors, header['motion_db'] = self.motion_db.to_tensors()
            tensors.update({name: value.numpy() for name, value in db_tensors.items()})
        save_file(tensors, str(directory / WEIGHTS_FILE))
        (directory / META_FILE).write_text(json.dumps(header, indent=1))
        return directory

    @classmethod
    def load(cls, directory: str | Path) -> PreparedDataset:
        """Read what :meth:`save` wrote; MotionDataError names a missing or inconsistent file."""
        from safetensors import SafetensorError
        from safetensors.numpy import load_file
        directory = Path(directory)
        meta_path, weights_path = directory / META_FILE, directory / WEIGHTS_FILE
        header = read_json(meta_path, 'the prepared dataset',
                           hint='; write it with `motion-synth data prepare CONFIG`')
        if header.get('format_version') != FORMAT_VERSION:
            raise MotionDataError(f'{meta_path}: format_version {header.get("format_version")!r}, '
                                  f'expected {FORMAT_VERSION}; prepare the dataset again')
        try:
            tensors = load_file(str(weights_path))
        except (OSError, SafetensorError) as error:
            raise MotionDataError(f'{weights_path}: cannot read the windows: {error}') from None
        try:
            skeleton = Skeleton.from_dict(header['skeleton'])
            splits = {}
            for name in header['splits']:
                splits[name] = WindowSet(windows=tensors[f'{name}.windows'],
                                         labels=tensors[f'{name}.labels'],
                                         takes=tensors[f'{name}.takes'],
                                         mirrored=tensors[f'{name}.mirrored'].astype(bool))
            dataset = cls(skeleton=skeleton, label_names=list(header['label_names']), fps=header['fps'],
                          seed_frames=header['seed_frames'], future_frames=header['future_frames'],
                          rollout_windows=header['rollout_windows'],
                          normalizer=Normalizer(tensors['normalizer.mean'], tensors['normalizer.std']),
                          splits=splits, meta=header.get('meta', {}))
            if header.get('motion_db'):
                import torch
                dataset.motion_db = MotionDatabase.from_tensors(
                    {name: torch.from_numpy(value) for name, value in tensors.items()},
                    header['motion_db'], skeleton)
        except (KeyError, ValueError, TypeError) as error:
            raise MotionDataError(f'{directory}: inconsistent prepared dataset: {error!r}') from None
        dataset._check(directory)
        return dataset

    def _check(self, where):
        shape = (self.window_frames, self.skeleton.num_joints, 3)
        for name, windows in self.splits.items():
            count = len(windows)
            if windows.windows.shape[1:] != shape:
                raise MotionDataError(f'{where}: {name} windows are {windows.windows.shape}, '
                                      f'expected (N, {shape})')
            if not (len(windows.labels) == len(windows.takes) == len(windows.mirrored) == count):
                raise MotionDataError(f'{where}: {name} labels/takes/mirrored do not match {count} windows')
            if count and (windows.labels.min() < 0 or windows.labels.max() >= len(self.label_names)):
                raise MotionDataError(f'{where}: {name} labels out of range for '
                                      f'{len(self.label_names)} labels')
        if self.normalizer.mean.shape != shape[1:]:
            raise MotionDataError(f'{where}: normalizer is {self.normalizer.mean.shape}, '
                                  f'expected {shape[1:]}')


def check_same_skeleton(clips: list[Clip]) -> Skeleton:
    """Return the skeleton every clip shares; MotionDataError names the first file that differs."""
    if not clips:
        raise MotionDataError('no clips to prepare')
    first = clips[0]
    for clip in clips[1:]:
        if clip.skeleton.joint_names != first.skeleton.joint_names or \
                clip.skeleton.parents != first.skeleton.parents:
            ours, theirs = set(clip.skeleton.joint_names), set(first.skeleton.joint_names)
            detail = (f'joints not in {first.source}: {sorted(ours - theirs)}; '
                      f'missing: {sorted(theirs - ours)}'
                      if ours != theirs else 'same joints in another order or hierarchy')
            raise MotionDataError(f'{clip.source}: skeleton differs from {first.source} '
                                  f'({clip.skeleton.num_joints} vs {first.skeleton.num_joints} joints; '
                                  f'{detail})')
    return first.skeleton


def time_warped(clip: Clip, factor: float, fps: float) -> Clip:
    """Return ``clip`` played ``factor`` times faster, resampled to ``fps``."""
    from motion_synth_node.data.timeline import resample

    return resample(clip.with_positions(clip.positions, fps=clip.fps * float(factor)), fps)


def _case_notes(label_names: list[str]) -> list[str]:
    """Return notes on labels that differ only in case (``Walk``, ``walk``): they stay separate classes."""
    alike = {}
    for name in label_names:
        alike.setdefault(name.casefold(), []).append(name)
    return [f'labels {", ".join(names)} differ only in case: they are {len(names)} classes (name them '
            'alike with labels: in the data config, or in the recordings)'
            for names in alike.values() if len(names) > 1]


_SIDED = re.compile(r'(^|[_\W])(left|right)($|[_\W])', re.IGNORECASE)


def _mirror_labels(config: dict, label_names: list[str], notes: list | None) -> dict:
    """Return ``mirror_labels`` checked against the data's labels; note sided labels it leaves as they are.

    A mirror image of a left turn turns right: without the map it would be trained as a left turn.
    ``notes`` None: no split is mirrored (nothing to note).
    """
    mirror_of = dict(config['mirror_labels'])
    unknown = sorted({label for pair in mirror_of.items() for label in pair} - set(label_names))
    if unknown:
        raise MotionDataError(f'mirror_labels names labels the data does not have: {", ".join(unknown)} '
                              f'(labels: {", ".join(label_names)})')
    if notes is not None:
        sided = [label for label in label_names if _SIDED.search(label) and label not in mirror_of]
        if sided:
            notes.append(f'labels that name a side keep their label when mirrored: {", ".join(sided)} '
                         '(mirror_labels maps them, e.g. turn_left: turn_right)')
    return mirror_of


def prepare_dataset(config: dict | str | Path | None = None, clips: list[Clip] | None = None,
                    progress: bool = True) -> PreparedDataset:
    """Load, resample, split, window, canonicalise and mirror clips; fit the normaliser on train.

    Args:
        config: data config dict or YAML path (see ``config/data/pybullet.yaml``).
        clips: already loaded clips (default: ``load_clips(config['sources'])``).
        progress: show a tqdm progress bar.

    """
    from tqdm import tqdm

    from motion_synth_node.data.loaders import load_clips
    config = load_data_config(config)
    if clips is None:
        clips = load_clips(config['sources'], labels=config['labels'], bvh_scale=config['bvh_scale'],
                           rosbag_topic=config['rosbag_topic'])
    skeleton = check_same_skeleton(clips)
    label_names = sorted({clip.label for clip in clips})
    takes = sorted({clip.take for clip in clips})
    splits, notes = plan_splits(clips, config)
    mirror_splits = set(config['mirror_splits'])
    if mirror_splits and not skeleton.mirror_pairs:
        # a reflection without swapping sides would put each left joint on the right
        notes.append('the skeleton has no left/right pairs: mirror augmentation skipped')
        mirror_splits = set()
    notes += _case_notes(label_names)
    mirror_of = _mirror_labels(config, label_names, notes if mirror_splits else None)
    length = window_frames(config)
    seed_frames = config['seed_frames']
    collected = {name: ([], [], [], []) for name in SPLITS}
    jobs = [(name, clip) for name in SPLITS for clip in splits[name]]
    jobs += [('train', time_warped(clip, factor, config['fps']))
             for factor in config['time_warp'] for clip in splits['train']]
    for name, clip in tqdm(jobs, desc='windows', unit='clip', disable=not progress):
        world = clip_windows(clip, length, config['stride'], wrap=config['wrap_cyclic'],
                             pad_short=config['pad_short'])
        if not len(world):
            continue
        local, mirrored = canonical_windows(world, seed_frames, skeleton,
                                            with_mirror=name in mirror_splits)
        windows, labels, take_ids, flags = collected[name]
        windows.append(local)
        labels.append(np.where(mirrored, label_names.index(mirror_of.get(clip.label, clip.label)),
                               label_names.index(clip.label)).astype(np.int64))
        take_ids.append(np.full(len(local), takes.index(clip.take), dtype=np.int64))
        flags.append(mirrored)
    sets = {}
    joints = skeleton.num_joints
    for name, (windows, labels, take_ids, flags) in collected.items():
        sets[name] = WindowSet(
            windows=np.concatenate(windows) if windows else np.zeros((0, length, joints, 3), np.float32),
            labels=np.concatenate(labels) if labels else np.zeros(0, np.int64),
            takes=np.concatenate(take_ids) if take_ids else np.zeros(0, np.int64),
            mirrored=np.concatenate(flags) if flags else np.zeros(0, bool))
    if not len(sets['train']):
        raise MotionDataError(f'no training windows of {length} frames: clips too short for '
                              'seed_frames + rollout_windows * future_frames (try pad_short: true)')
    summary = describe_splits(splits, notes)
    for name in SPLITS:
        summary[name]['windows'] = len(sets[name])
    meta = {'sources': sorted({clip.source for clip in clips}), 'takes': takes, 'split': summary,
            'config': config}
    motion_db = MotionDatabase.from_clips(splits['train'], label_names, config['fps'], seed_frames,
                                          config['future_frames'], length if config['pad_short'] else 0)
    return PreparedDataset(skeleton=skeleton, label_names=label_names, fps=float(config['fps']),
                           seed_frames=seed_frames, future_frames=config['future_frames'],
                           rollout_windows=config['rollout_windows'],
                           normalizer=Normalizer.fit(sets['train'].windows), splits=sets, meta=meta,
                           motion_db=motion_db)
