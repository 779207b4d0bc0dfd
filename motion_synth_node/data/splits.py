"""Train / validation / test splits with no leakage, reproducible from a seed.

The rule, per action label (takes in sorted order; the draws of a label use
``numpy.random.default_rng([split.seed, crc32(label)])``, so adding data of
one label never reshuffles another):

1. Takes named in ``split.held_out_takes`` go whole to that split; the
   label's other takes go to train.
2. Otherwise, a label with two or more takes sends one take, drawn with the
   seed, whole to test; with three or more, another to val; the rest to train.
3. A split a label still lacks (val for two takes, both for one take) is cut
   by time from each of its training takes: ``[train | gap | val | gap |
   test]``, val and test each ``fraction`` of the take but at least one
   window long, with ``gap_frames`` unused between segments. A take too short
   for that stays whole in train (the split summary lists it).

Every clip is first resampled to ``fps``. A time-split segment is a
non-cyclic clip (windows never wrap across a cut), so no frame of one split
appears in a window of another. Takes sent whole to a split keep their loop
flag (a held-out cyclic take still wraps).
"""
from __future__ import annotations

import zlib
from collections import defaultdict

import numpy as np

from motion_synth_node.data.clip import Clip
from motion_synth_node.data.config import load_data_config, window_frames
from motion_synth_node.data.timeline import cut, resample
from motion_synth_node.errors import ConfigError

SPLITS = ('train', 'val', 'test')


def plan_splits(clips: list[Clip], config: dict | None = None) -> tuple[dict[str, list[Clip]], list[str]]:
    """Return the splits (see the module doc) and notes on takes that could not be split by time."""
    config = load_data_config(config)
    options = config['split']
    length = window_frames(config)
    gap = options['gap_frames']
    held = {take: name for name in ('val', 'test') for take in options['held_out_takes'][name]}
    unknown = sorted(set(held) - {clip.take for clip in clips})
    if unknown:
        raise ConfigError(f'split.held_out_takes names takes that are not in the data: {unknown}; '
                          f'takes: {", ".join(sorted({clip.take for clip in clips}))}')
    by_label = defaultdict(list)
    for clip in clips:
        by_label[clip.label].append(resample(clip, config['fps']))
    splits = {name: [] for name in SPLITS}
    notes = []
    for label in sorted(by_label):
        label_clips = sorted(by_label[label], key=lambda c: c.take)
        takes = sorted({c.take for c in label_clips})
        whole = {take: held[take] for take in takes if take in held}
        if not whole and len(takes) >= 2:
            rng = np.random.default_rng([int(options['seed']), zlib.crc32(label.encode())])
            order = [takes[i] for i in rng.permutation(len(takes))]
            whole[order[0]] = 'test'
            if len(takes) >= 3:
                whole[order[1]] = 'val'
        missing = [name for name in ('val', 'test') if name not in whole.values()]
        for clip in label_clips:
            name = whole.get(clip.take)
            if name is not None:
                splits[name].append(clip)
                continue
            parts = _cut_by_time(clip, missing, options, length, gap)
            if parts is None:
                if missing:
                    notes.append(f'{clip.take} ({label}, {clip.num_frames} frames): too short to cut '
                                 f'{"/".join(missing)} by time; whole take in train')
                splits['train'].append(clip)
                continue
            for part_name, part in parts.items():
                splits[part_name].append(part)
    return splits, notes


def split_clips(clips: list[Clip], config: dict | None = None) -> dict[str, list[Clip]]:
    """Return {'train', 'val', 'test'} -> clips at ``config['fps']``; see the module doc for the rule."""
    return plan_splits(clips, config)[0]


def _cut_by_time(clip, names, options, length, gap):
    """Cut ``clip`` into train + ``names`` segments; None when too short (or nothing to cut)."""
    if not names:
        return None
    sizes = {name: max(int(round(options[f'{name}_fraction'] * clip.num_frames)), length) for name in names}
    train_frames = clip.num_frames - sum(sizes.values()) - gap * len(names)
    if any(options[f'{name}_fraction'] <= 0 for name in names) or train_frames < length:
        return None
    parts = {'train': cut(clip, 0, train_frames)}
    start = train_frames
    for name in names:
        start += gap
        parts[name] = cut(clip, start, start + sizes[name])
        start += sizes[name]
    return parts


def describe_splits(splits: dict[str, list[Clip]], notes: list[str] | None = None) -> dict:
    """Return a JSON-able summary: per split, its takes and seconds per label."""
    summary = {}
    for name, clips in splits.items():
        seconds = defaultdict(float)
        for clip in clips:
            seconds[clip.label] += clip.num_frames / clip.fps
        summary[name] = {'takes': sorted({c.take for c in clips}),
                         'seconds_per_label': {k: round(v, 3) for k, v in sorted(seconds.items())}}
    if notes:
        summary['notes'] = list(notes)
    return summary
