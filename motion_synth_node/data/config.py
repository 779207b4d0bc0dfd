"""The data configuration (``config/data/*.yaml``): defaults, loading and checks."""
from __future__ import annotations

import copy
from pathlib import Path

from motion_synth_node.config_file import parse_override, read_yaml_mapping
from motion_synth_node.errors import ConfigError

#: every key of a data config, with its default
DEFAULTS = {
    'sources': ['pybullet'],   # files, folders, globs, or 'pybullet'
    'labels': {},              # take id (file stem) -> label, overriding the file-name rule
    'bvh_scale': None,         # metres per BVH unit; None guesses from the skeleton size
    'rosbag_topic': None,      # skeleton topic of rosbag2 sources; None: the only PoseArray/JointState one
    'fps': 30,                 # every clip is resampled to this rate
    'seed_frames': 30,
    'future_frames': 30,
    'rollout_windows': 2,      # K: each window holds seed_frames + K * future_frames frames
    'stride': 1,               # frames between window starts
    'wrap_cyclic': True,       # windows of looping clips run on into the next cycle
    'pad_short': True,         # non-cyclic clips shorter than a window hold their end poses
    'mirror_splits': ['train'],  # splits augmented with left/right mirror images
    'time_warp': [],             # train clips also played this many times faster (e.g. [0.8, 1.2]); [] = off
    'split': {
        'seed': 0,
        'val_fraction': 0.15,  # of a take's duration, when a take is split by time
        'test_fraction': 0.15,
        'gap_frames': 30,      # frames left unused between time-split segments
        'held_out_takes': {'val': [], 'test': []},  # takes that go to a split whole
    },
}


def _merge(defaults: dict, given: dict, where: str) -> dict:
    merged = copy.deepcopy(defaults)
    for key, value in given.items():
        if key not in defaults:
            raise ConfigError(f'{where}: unknown key {key!r}; known keys: {", ".join(defaults)}')
        if isinstance(defaults[key], dict) and defaults[key] and isinstance(value, dict):
            merged[key] = _merge(defaults[key], value, f'{where}.{key}')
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


def _check(config: dict, where: str):
    for key in ('fps',):
        if not isinstance(config[key], int | float) or config[key] <= 0:
            raise ConfigError(f'{where}: {key} must be a positive number, got {config[key]!r}')
    for key in ('seed_frames', 'future_frames', 'rollout_windows', 'stride'):
        if not isinstance(config[key], int) or config[key] < 1:
            raise ConfigError(f'{where}: {key} must be a positive integer, got {config[key]!r}')
    if isinstance(config['sources'], str):
        config['sources'] = [config['sources']]
    if not config['sources']:
        raise ConfigError(f'{where}: sources is empty')
    if not isinstance(config['time_warp'], list) or any(
            isinstance(factor, bool) or not isinstance(factor, (int, float)) or factor <= 0
            for factor in config['time_warp']):
        raise ConfigError(f'{where}: time_warp must be a list of positive speed factors, '
                          f'got {config["time_warp"]!r}')
    unknown = set(config['mirror_splits']) - {'train', 'val', 'test'}
    if unknown:
        raise ConfigError(f'{where}: mirror_splits names unknown splits {sorted(unknown)}')
    split = config['split']
    for key in ('val_fraction', 'test_fraction'):
        if not 0 <= split[key] < 1:
            raise ConfigError(f'{where}: split.{key} must be in [0, 1), got {split[key]!r}')
    if split['val_fraction'] + split['test_fraction'] >= 1:
        raise ConfigError(f'{where}: split.val_fraction + split.test_fraction must be < 1')
    if not isinstance(split['gap_frames'], int) or split['gap_frames'] < 0:
        raise ConfigError(f'{where}: split.gap_frames must be a non-negative integer')
    held = split['held_out_takes'] or {}
    if set(held) - {'val', 'test'}:
        raise ConfigError(f'{where}: split.held_out_takes keys must be val and test, got {sorted(held)}')
    split['held_out_takes'] = {'val': list(held.get('val') or []), 'test': list(held.get('test') or [])}
    both = set(split['held_out_takes']['val']) & set(split['held_out_takes']['test'])
    if both:
        raise ConfigError(f'{where}: takes held out for both val and test: {sorted(both)}')
    if config['bvh_scale'] is not None and not (isinstance(config['bvh_scale'], int | float)
                                                 and config['bvh_scale'] > 0):
        raise ConfigError(f'{where}: bvh_scale must be a positive number or null')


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
