"""Training configuration (``config/train/*.yaml``): defaults, ``--set`` overrides and checks."""
from __future__ import annotations

import copy
import math
from pathlib import Path

from motion_synth_node.config_file import is_integer, parse_override, read_yaml_mapping
from motion_synth_node.errors import ConfigError

#: every key of a training config, with its default (the default model's values)
DEFAULTS = {
    'data': '../data/pybullet.yaml',     # data config (relative to this file), or a prepared dataset dir
    'model': {
        'kind': 'gan',                   # gan | lstm | simlpe
        'generator': {'hidden': 128, 'layers': 2, 'kernel_size': 5, 'attention': True, 'noise_dim': 8,
                      'residual': True, 'velocity': True, 'extrapolate': False,
                      'backbone': 'conv',    # conv (the paper's) | simlpe (model.simlpe's network + noise)
                      'prior': 'turn',       # turn (the seed's walk and turn carried on) | last (the paper's)
                      'travel_input': True,   # false: the network sees the seed's poses, not its travel
                      'travel_gain': 1.0,     # prior turn: share of the seed's mean walk carried on
                      'frames_per_token': 1,  # consecutive frames per step of the conv features
                      'kernel_sizes': []},    # per convolution (encoder, decoder, head); []: kernel_size
        'critic': {'hidden': 64, 'layers': 2, 'kernel_size': 5, 'attention': True, 'label_projection': True},
        'classifier': {'hidden': 64, 'layers': 2, 'kernel_size': 5},
        'lstm': {'hidden': 256, 'residual': True},
        # kind simlpe, or backbone simlpe; prior: last (zero-velocity start) | turn (the seed's walk and
        # turn carried on; models/priors.py)
        'simlpe': {'hidden': 64, 'layers': 48, 'init_gain': 1.0e-8, 'chunk_frames': 0,
                   'channel_mixing': False, 'prior': 'last'},
    },
    'loss': {
        'gp_weight': 10.0,               # lambda of the gradient penalty
        'adversarial': 1.0,              # weight of -E[D(f)] in the generator loss
        'skeleton': 10.0,                # w_skel (metres^2)
        'skeleton_form': 'length',       # length | vector (eq. 9 as printed)
        'blend_form': 'velocity',        # velocity (z_0 onto 2 x_T - x_T-1) | pose (eq. 10 printed: x_T)
        'blend': 10.0,                   # w_blend (metres^2)
        'class': 0.1,                    # w_class
        'reconstruction': 100.0,         # MSE to the real future (metres^2), during and after warm-up
        'reconstruction_final': 10.0,    # ... decayed linearly to this after warm-up
        'reconstruction_decay_steps': 1000,
        'velocity': 1000.0,              # MSE of frame-to-frame velocities (metres^2), against jitter
        'speed': 0.0,                    # error of each joint's mean speed over the window (metres^2
                                         # per frame^2; phase-free: against the slow average, lever L)
        'floor': 0.0,                    # error of each frame's lowest joint height (metres^2; against
                                         # the average future floating off the floor, lever M)
        'distance': 'squared',           # reconstruction/velocity terms: squared (MSE) | euclidean (metres,
                                         # mean per-joint distance: siMLPe's L2)
    },
    'training': {
        'steps': 4500,                   # steps (each: n_critic, 1 classifier, n_generator updates)
        'warmup_steps': 3000,            # first steps: generator on reconstruction/skeleton/blend only
        'batch_size': 64,                # per process
        'n_critic': 1,
        'n_generator': 1,
        'lr_generator': 1.0e-3,
        'lr_generator_final': 1.0e-4,    # ... decayed linearly to this over the run
        'lr_critic': 8.0e-4,
        'lr_classifier': 1.0e-3,
        'betas': [0.0, 0.9],
        'rollout_windows': 2,            # k windows generated autoregressively per sample (<= dataset K)
        'detach_rollout': False,         # cut gradients between rollout windows
        'variety_samples': 1,            # rollouts per generator row (own noise each); every term on the
                                         # one nearest the real future (best-of-k variety loss; 1 = off)
        'control_swap_fraction': 0.0,    # generator rows given another label (no MSE; critic + class only)
        'transition_fraction': 0.0,      # generator rows whose future is a real clip of another label
        'critic_long': False,            # the critic scores the whole rollout (seed + k futures) at once
        'body_scale': 0.0,               # each window scaled by a random factor in 1 +- this (bone lengths)
        'seed_noise_m': 0.0,             # generator seeds: each joint moved by N(0, this^2) per axis (m)
        'recovery_fraction': 0.0,        # generator rows whose seed is tilted / lifted; the future recovers
        'recovery_tilt_degrees': 45.0,   # ... largest tilt about a horizontal axis through the root
        'recovery_lift_m': 0.0,          # ... largest lift or drop (m)
        'drift_fraction': 0.0,           # generator rows seeded from the forecaster's own rollouts, their
                                         # future the nearest real window's (lever K; training/levers.py)
        'drift_horizons': 8.0,           # ... mean rollout length (horizons) before a pool row starts over
        'drift_velocity_weight': 1.0,    # ... velocity's weight in the match (0: the pose alone)
        'adversarial_real_seeds_only': False,   # the adversarial term skips the rows given drift or
                                         # recovery seeds (the critic never sees such seeds; lever N)
        'seed': 0,
        'num_threads': 1,                # torch threads per process
        'log_every': 10,                 # steps between CSV / event-log rows
        'checkpoint_every': 250,         # steps between checkpoints (model + resume state)
        'sample_every': 500,             # steps between sample rollouts (NPZ + PNG); 0 = off
        'sample_windows': 4,             # windows per sample rollout
        'device': 'auto',                # auto | cpu | cuda
    },
    'predictor': {
        'reproject_bones': True,         # rescale each bone to the seed's lengths at inference
    },
}

MODEL_KINDS = ('gan', 'lstm', 'simlpe')
GENERATOR_BACKBONES = ('conv', 'simlpe')
PRIORS = ('last', 'turn')                        # model.generator/simlpe.prior; as models.priors.PRIORS
DISTANCES = ('squared', 'euclidean')
#: network sizes: (section, key, smallest value); checked when the config is loaded, before any data or
#: model work (PyTorch's own errors come late and name no key)
SIZES = (('generator', 'hidden', 1), ('generator', 'layers', 1), ('generator', 'noise_dim', 0),
         ('generator', 'frames_per_token', 1),
         ('critic', 'hidden', 1), ('critic', 'layers', 0), ('classifier', 'hidden', 1),
         ('classifier', 'layers', 0), ('lstm', 'hidden', 1), ('simlpe', 'chunk_frames', 0))
#: sections whose kernel_size must be odd (same-padding convolutions keep the frame count only then)
KERNELS = ('generator', 'critic', 'classifier')
LEARNING_RATES = ('lr_generator', 'lr_critic', 'lr_classifier')
MAX_SEED = 2**31 - 1          # numpy takes seeds below 2**32; room for the per-rank and per-step offsets


def _merge(defaults: dict, given: dict, where: str, section: str = '') -> dict:
    """Return ``defaults`` updated with ``given``; ConfigError names the source and the key.

    ``where`` is the source (a file, ``--set TEXT``), ``section`` the key path of ``defaults`` inside the
    config ('' at the top): an error reads ``SOURCE: unknown key 'k' in SECTION (known: ...)``.
    """
    merged = copy.deepcopy(defaults)
    for key, value in given.items():
        name = f'{section}.{key}' if section else str(key)
        if key not in defaults:
            inside = f' in {section}' if section else ''
            raise ConfigError(f'{where}: unknown key {key!r}{inside} (known: {", ".join(defaults)})')
        if isinstance(defaults[key], dict):
            if not isinstance(value, dict):
                raise ConfigError(f'{where}: {name}: expected a mapping, got {value!r}')
            merged[key] = _merge(defaults[key], value, where, name)
        else:
            merged[key] = _check_type(defaults[key], value, f'{where}: {name}')
    return merged


def _check_type(default, value, where: str):
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f'{where}: expected true or false, got {value!r}')
    elif isinstance(default, int):
        if not is_integer(value):
            raise ConfigError(f'{where}: expected an integer, got {value!r}')
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{where}: expected a number, got {value!r}')
        value = float(value)
    elif isinstance(default, str) and not isinstance(value, str):
        raise ConfigError(f'{where}: expected a string, got {value!r}')
    elif isinstance(default, list) and not isinstance(value, list):
        raise ConfigError(f'{where}: expected a list, got {value!r}')
    return value


def flatten_config(config: dict, prefix: str = '') -> dict:
    """Return a nested config as {'section.key': value} (for comparing two configs key by key)."""
    flat = {}
    for key, value in config.items():
        if isinstance(value, dict):
            flat.update(flatten_config(value, f'{prefix}{key}.'))
        else:
            flat[f'{prefix}{key}'] = value
    return flat


def _nest(keys: list[str], value) -> dict:
    for key in reversed(keys):
        value = {key: value}
    return value


def load_train_config(path: str | Path | None, overrides=()) -> dict:
    """Return the full config from a YAML file (None = defaults) plus ``key=value`` overrides.

    The ``data`` path is resolved relative to the config file; the default one (a file without
    ``data``) relative to the package's own ``config/train``, where it names the pybullet clips.
    ConfigError names the file or override and the problem.
    """
    given, where, base = {}, 'train config', Path(__file__).resolve().parents[2] / 'config' / 'train'
    if path is not None:
        path = Path(path)
        where = str(path)
        given = read_yaml_mapping(path, 'training options')
        if 'data' in given:
            base = path.resolve().parent
    config = _merge(DEFAULTS, given, where)
    for text in overrides:
        keys, value = parse_override(text)
        config = _merge(config, _nest(keys, value), f'--set {text}')
        if keys == ['data'] and path is not None:     # a given data path: relative to the config file
            base = path.resolve().parent
    data = Path(config['data']).expanduser()
    config['data'] = str(data if data.is_absolute() else (base / data).resolve())
    _check(config, where)
    return config


def _check(config: dict, where: str) -> None:
    model, loss, training = config['model'], config['loss'], config['training']
    _check_ranges(config, where)
    if model['kind'] not in MODEL_KINDS:
        raise ConfigError(f'{where}: model.kind must be one of {MODEL_KINDS}, got {model["kind"]!r}')
    if loss['skeleton_form'] not in ('length', 'vector'):
        raise ConfigError(f'{where}: loss.skeleton_form must be length or vector')
    if loss['distance'] not in DISTANCES:
        raise ConfigError(f'{where}: loss.distance must be one of {DISTANCES}, got {loss["distance"]!r}')
    if model['generator']['backbone'] not in GENERATOR_BACKBONES:
        raise ConfigError(f'{where}: model.generator.backbone must be one of {GENERATOR_BACKBONES}, '
                          f'got {model["generator"]["backbone"]!r}')
    if model['simlpe']['layers'] < 0 or model['simlpe']['hidden'] < 1:
        raise ConfigError(f'{where}: model.simlpe needs hidden >= 1 and layers >= 0')
    if model['generator']['prior'] not in PRIORS:
        raise ConfigError(f'{where}: model.generator.prior must be one of {PRIORS}, '
                          f'got {model["generator"]["prior"]!r}')
    if model['generator']['prior'] == 'turn' and (model['generator']['extrapolate']
                                                  or not model['generator']['residual']):
        raise ConfigError(f"{where}: model.generator.prior 'turn' needs residual true, extrapolate false")
    if not model['generator']['travel_input'] and not model['generator']['residual']:
        raise ConfigError(f'{where}: model.generator.travel_input false needs residual true')
    gain = model['generator']['travel_gain']
    if not 0.0 <= gain <= 1.0 or (gain != 1.0 and model['generator']['prior'] != 'turn'):
        raise ConfigError(f"{where}: model.generator.travel_gain must be in [0, 1] (other than 1 only with "
                          f"prior 'turn'), got {gain}")
    if model['simlpe']['prior'] not in PRIORS:
        raise ConfigError(f'{where}: model.simlpe.prior must be one of {PRIORS}, '
                          f'got {model["simlpe"]["prior"]!r}')
    if loss['blend_form'] not in ('pose', 'velocity'):
        raise ConfigError(f'{where}: loss.blend_form must be pose or velocity')
    if not 0 <= training['transition_fraction'] <= 1 or not 0 <= training['body_scale'] < 1:
        raise ConfigError(f'{where}: training.transition_fraction must be in [0, 1] and body_scale in [0, 1)')
    if not (0 <= training['recovery_fraction'] <= 1 and 0 <= training['recovery_tilt_degrees'] <= 90
            and training['recovery_lift_m'] >= 0):
        raise ConfigError(f'{where}: training.recovery_fraction must be in [0, 1], recovery_tilt_degrees in '
                          f'[0, 90] and recovery_lift_m >= 0')
    if not (0 <= training['drift_fraction'] <= 1 and training['drift_horizons'] >= 1
            and training['drift_velocity_weight'] >= 0):
        raise ConfigError(f"{where}: training.drift_fraction must be in [0, 1], drift_horizons >= 1 and "
                          f"drift_velocity_weight >= 0, got {training['drift_fraction']}, "
                          f"{training['drift_horizons']} and {training['drift_velocity_weight']}")
    samples = training['variety_samples']
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError(f'{where}: training.variety_samples must be an integer >= 1, got {samples!r}')
    if training['seed_noise_m'] < 0:
        raise ConfigError(f'{where}: training.seed_noise_m must be >= 0, got {training["seed_noise_m"]}')
    for key in ('steps', 'batch_size', 'n_critic', 'n_generator', 'rollout_windows', 'log_every',
                'checkpoint_every', 'num_threads'):
        if training[key] < 1:
            raise ConfigError(f'{where}: training.{key} must be >= 1, got {training[key]}')
    if not 0 <= training['control_swap_fraction'] <= 1:
        raise ConfigError(f'{where}: training.control_swap_fraction must be in [0, 1]')
    if training['warmup_steps'] < 0 or training['sample_every'] < 0:
        raise ConfigError(f'{where}: training.warmup_steps and sample_every must be >= 0')
    if len(training['betas']) != 2:
        raise ConfigError(f'{where}: training.betas must be two numbers')
    if training['device'] not in ('auto', 'cpu', 'cuda'):
        raise ConfigError(f'{where}: training.device must be auto, cpu or cuda')
    for key in ('gp_weight', 'adversarial', 'skeleton', 'blend', 'class', 'reconstruction',
                'reconstruction_final', 'velocity', 'speed', 'floor'):
        if loss[key] < 0:
            raise ConfigError(f'{where}: loss.{key} must be >= 0, got {loss[key]}')


def _check_ranges(config: dict, where: str) -> None:
    """Refuse sizes, rates and numbers that PyTorch would reject (or turn into NaN) only later."""
    model, training = config['model'], config['training']
    for name, value in flatten_config(config).items():   # a NaN passes every comparison: refuse it here
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f'{where}: {name} must be a finite number, got {value}')
    for section, key, least in SIZES:
        if model[section][key] < least:
            raise ConfigError(f'{where}: model.{section}.{key} must be >= {least}, got {model[section][key]}')
    for section in KERNELS:
        kernel = model[section]['kernel_size']
        if kernel < 1 or kernel % 2 == 0:
            raise ConfigError(f'{where}: model.{section}.kernel_size must be odd and >= 1, got {kernel}')
    kernels, convolutions = model['generator']['kernel_sizes'], 2 * model['generator']['layers'] + 1
    odd = all(is_integer(k) and k >= 1 and k % 2 for k in kernels)
    if kernels and (len(kernels) != convolutions or not odd):
        raise ConfigError(f'{where}: model.generator.kernel_sizes must list {convolutions} odd integers >= 1 '
                          f'(the encoder, decoder and head convolutions of layers '
                          f'{model["generator"]["layers"]}), or be [] for kernel_size; got {kernels}')
    generator = model['generator']
    conv_levers = {key: generator[key] for key, plain in (('travel_input', True), ('travel_gain', 1.0))
                   if generator[key] != plain}
    if model['kind'] == 'gan' and generator['backbone'] == 'simlpe' and (
            conv_levers or generator['prior'] != model['simlpe']['prior']):
        import warnings
        warnings.warn(f'{where}: backbone simlpe takes its prior from model.simlpe.prior '
                      f'({model["simlpe"]["prior"]!r}), not model.generator.prior ({generator["prior"]!r})'
                      + (f'; {", ".join(f"model.generator.{k}: {v}" for k, v in conv_levers.items())} '
                         'apply to the conv backbone only' if conv_levers else ''), UserWarning, stacklevel=4)
    if model['simlpe']['init_gain'] < 0:
        raise ConfigError(f'{where}: model.simlpe.init_gain must be >= 0, got {model["simlpe"]["init_gain"]}')
    for key in LEARNING_RATES:
        if not training[key] > 0:
            raise ConfigError(f'{where}: training.{key} must be > 0, got {training[key]}')
    if training['lr_generator_final'] < 0:
        raise ConfigError(f'{where}: training.lr_generator_final must be >= 0, '
                          f'got {training["lr_generator_final"]}')
    betas = training['betas']
    if len(betas) != 2 or not all(isinstance(b, (int, float)) and not isinstance(b, bool) and 0 <= b < 1
                                  for b in betas):
        raise ConfigError(f'{where}: training.betas must be two numbers in [0, 1), got {betas}')
    training['betas'] = [float(b) for b in betas]       # Adam takes two floats, not an int and a float
    if not 0 <= training['seed'] <= MAX_SEED:
        raise ConfigError(f'{where}: training.seed must be in [0, {MAX_SEED}], got {training["seed"]}')
    if training['sample_windows'] < 1:
        raise ConfigError(f'{where}: training.sample_windows must be >= 1, got {training["sample_windows"]}')
    if config['loss']['reconstruction_decay_steps'] < 0:
        raise ConfigError(f'{where}: loss.reconstruction_decay_steps must be >= 0, '
                          f'got {config["loss"]["reconstruction_decay_steps"]}')
