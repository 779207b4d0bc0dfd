"""The data configuration (``config/data/*.yaml``): defaults, loading and checks."""
from __future__ import annotations

import copy
import os
from pathlib import Path

from motion_synth_node.config_file import is_integer, is_number, parse_override, read_yaml_mapping
from motion_synth_node.errors import ConfigError

#: every key of a data config, with its default
DEFAULTS = {
    'sources': ['pybullet'],   # files, folders, globs, or 'pybullet'
    'labels': {},              # take id (file stem) -> label, overriding the file-name rule
    'bvh_scale': None,         # metres per BVH unit; None guesses from the skeleton size
    'rosbag_topic': None,      # skeleton topic(s) of rosbag2 sources; None: the only PoseArray/JointState one
    'fps': 30,                 # every clip is resampled to this rate
    'seed_frames': 30,
    'future_frames': 30,
    'rollout_windows': 2,      # K: each window holds seed_frames + K * future_frames frames
    'stride': 1,               # frames between window starts
    'wrap_cyclic': True,       # windows of looping clips run on into the next cycle
    'pad_short': True,         # non-cyclic clips shorter than a window hold their end poses
    'mirror_splits': ['train'],  # splits augmented with left/right mirror images
    'mirror_labels': {},         # label -> the label of its mirror image (turn_left: turn_right); else kept
    'time_warp': [],             # train clips also played this many times faster (e.g. [0.8, 1.2]); [] = off
    'split': {
        'seed': 0,
        'val_fraction': 0.15,  # of a take's duration, when a take is split by time
        'test_fraction': 0.15,
        'gap_frames': 30,      # frames left unused between time-split segments
        'held_out_takes': {'val': [], 'test': []},  # takes that go to a split whole
    },
}


#: sections whose keys are fixed (merged key by key with the defaults); ``labels`` is a free mapping
_SECTIONS = ('split', 'split.held_out_takes')


def _merge(defaults: dict, given: dict, where: str, prefix: str = '') -> dict:
    merged = copy.deepcopy(defaults)
    for key, value in given.items():
        if key not in defaults:
            raise ConfigError(f'{where}: unknown key {key!r}; known keys: {", ".join(defaults)}')
        name = f'{prefix}{key}'
        if name in _SECTIONS:
            if value is None:   # an empty section (only comments in YAML): the defaults
                value = {}
            if not isinstance(value, dict):
                raise ConfigError(f'{where}: {name}: expected a mapping, got {value!r}')
            merged[key] = _merge(defaults[key], value, where, f'{name}.')
        else:
            merged[key] = value
    return merged


def load_data_config(config: dict | str | Path | None) -> dict:
    """Return a full data config from a dict, a YAML path or None (defaults); ConfigError on bad values."""
    where = 'data config'
    if config is None:
        config = {}
    elif not isinstance(config, dict):
        path = Path(config)
        where = str(path)
        config = read_yaml_mapping(path, 'data options')
        config = config.get('data', config)
        config = {**config, 'sources': _relative_to(path.parent, config.get('sources', DEFAULTS['sources']))}
    merged = _merge(DEFAULTS, config, where)
    _check(merged, where)
    return merged


def _relative_to(folder: Path, sources):
    """Resolve relative sources against the config's folder where something exists there."""
    if isinstance(sources, str):
        sources = [sources]
    if not isinstance(sources, list):
        return sources
    resolved = []
    for source in sources:
        text = str(source)
        candidate = folder / text
        if text != 'pybullet' and not Path(text).is_absolute() and (
                candidate.exists() or (any(ch in text for ch in '*?[') and any(folder.glob(text)))):
            text = str(candidate)
        resolved.append(text)
    return resolved


def _names(value, where: str, key: str) -> list[str]:
    """Return a list of names (a single name is a list of one); ConfigError for anything else."""
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(item, str) for item in value):
        raise ConfigError(f'{where}: {key}: expected a list of names, got {value!r}')
    return value


def _check(config: dict, where: str):
    if not is_number(config['fps']) or config['fps'] <= 0:
        raise ConfigError(f'{where}: fps must be a positive number, got {config["fps"]!r}')
    for key in ('seed_frames', 'future_frames', 'rollout_windows', 'stride'):
        if not is_integer(config[key]) or config[key] < 1:
            raise ConfigError(f'{where}: {key} must be a positive integer, got {config[key]!r}')
    for key in ('wrap_cyclic', 'pad_short'):
        if not isinstance(config[key], bool):
            raise ConfigError(f'{where}: {key}: expected true or false, got {config[key]!r}')
    if isinstance(config['sources'], str | os.PathLike):
        config['sources'] = [config['sources']]
    if not isinstance(config['sources'], list) or not all(
            isinstance(source, str | os.PathLike) for source in config['sources']):
        raise ConfigError(f'{where}: sources: expected a list of files, folders, globs or pybullet, '
                          f'got {config["sources"]!r}')
    if not config['sources']:
        raise ConfigError(f'{where}: sources is empty')
    labels = config['labels'] if config['labels'] is not None else {}
    if not isinstance(labels, dict):
        raise ConfigError(f'{where}: labels: expected a mapping of take ids to labels, got {labels!r}')
    for take, label in labels.items():
        if not isinstance(take, str) or not isinstance(label, str) or not label.strip():
            raise ConfigError(f'{where}: labels: expected take id: label (strings), got {take!r}: {label!r}')
    config['labels'] = labels
    topic = config['rosbag_topic']
    if isinstance(topic, list):
        if not topic or not all(isinstance(t, str) and t.startswith('/') for t in topic) \
                or len(set(topic)) != len(topic):
            raise ConfigError(f'{where}: rosbag_topic: a list must name different topics (/...), '
                              f'got {topic!r}')
    elif topic is not None and not isinstance(topic, str):
        raise ConfigError(f'{where}: rosbag_topic: expected a topic name, a list of them or null, '
                          f'got {topic!r}')
    if not isinstance(config['time_warp'], list) or any(
            not is_number(factor) or factor <= 0 for factor in config['time_warp']):
        raise ConfigError(f'{where}: time_warp must be a list of positive speed factors, '
                          f'got {config["time_warp"]!r}')
    mirror_labels = config['mirror_labels'] if config['mirror_labels'] is not None else {}
    if not isinstance(mirror_labels, dict) or not all(isinstance(a, str) and isinstance(b, str) and a.strip()
                                                      and b.strip() for a, b in mirror_labels.items()):
        raise ConfigError(f'{where}: mirror_labels: expected label: label of its mirror image (strings), '
                          f'got {mirror_labels!r}')
    config['mirror_labels'] = mirror_labels
    config['mirror_splits'] = _names(config['mirror_splits'], where, 'mirror_splits')
    unknown = set(config['mirror_splits']) - {'train', 'val', 'test'}
    if unknown:
        raise ConfigError(f'{where}: mirror_splits names unknown splits {sorted(unknown)}')
    split = config['split']
    if not is_integer(split['seed']) or split['seed'] < 0:
        raise ConfigError(f'{where}: split.seed: expected an integer >= 0, got {split["seed"]!r}')
    for key in ('val_fraction', 'test_fraction'):
        if not is_number(split[key]) or not 0 <= split[key] < 1:
            raise ConfigError(f'{where}: split.{key} must be in [0, 1), got {split[key]!r}')
    if split['val_fraction'] + split['test_fraction'] >= 1:
        raise ConfigError(f'{where}: split.val_fraction + split.test_fraction must be < 1')
    if not is_integer(split['gap_frames']) or split['gap_frames'] < 0:
        raise ConfigError(f'{where}: split.gap_frames must be a non-negative integer, '
                          f'got {split["gap_frames"]!r}')
    held = split['held_out_takes']
    split['held_out_takes'] = {name: _names(held[name] if held[name] is not None else [], where,
                                            f'split.held_out_takes.{name}') for name in ('val', 'test')}
    both = set(split['held_out_takes']['val']) & set(split['held_out_takes']['test'])
    if both:
        raise ConfigError(f'{where}: takes held out for both val and test: {sorted(both)}')
    if config['bvh_scale'] is not None and not (is_number(config['bvh_scale']) and config['bvh_scale'] > 0):
        raise ConfigError(f'{where}: bvh_scale must be a positive number or null, '
                          f'got {config["bvh_scale"]!r}')


def apply_overrides(config: dict, overrides: list[str]) -> dict:
    """Return ``config`` with ``KEY=VALUE`` overrides (dotted keys, YAML values) applied and checked."""
    config = copy.deepcopy(config)
    for item in overrides or []:
        parts, value = parse_override(item, example='stride=2 or split.seed=1')
        target = config
        for part in parts[:-1]:
            if not isinstance(target.get(part), dict):
                raise ConfigError(f'--set {item!r}: {part!r} is not a section of the data config')
            target = target[part]
        target[parts[-1]] = value
    return load_data_config(config)


def window_frames(config: dict) -> int:
    """Frames per window: seed_frames + rollout_windows * future_frames."""
    return int(config['seed_frames'] + config['rollout_windows'] * config['future_frames'])
