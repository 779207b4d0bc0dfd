"""Checkpoints without pickle: safetensors weights + JSON metadata, integrity-checked, written atomically.

A model checkpoint (``*.safetensors``) carries everything a predictor needs:
the forecasting network's weights, one real seed window per label (tensor
``seed_windows`` (L, T_s, J, 3) metres) and, in the safetensors header's
``__metadata__``, JSON with the skeleton, normaliser, label names, fps, seed
and horizon lengths, model kind + config, predictor options, data summary,
training config and code revision. A model may also carry a motion-matching
database (real frames per label for the synthesizer's run-time guards, tensors
``motion_db.*`` and metadata ``motion_db``; see :mod:`motion_synth_node.motion_matching`).
A sha256 over the JSON and every tensor's
name, dtype, shape and bytes is stored beside it, so a truncated or edited file
is refused with a CheckpointError instead of loading garbage.

Training state for ``--resume`` uses the same container: network and
optimiser tensors, with optimiser hyper-parameters, step and RNG states as JSON.
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from motion_synth_node.errors import CheckpointError

FORMAT = 'motion_synth_node/checkpoint'
FORMAT_VERSION = 1
MODEL_KINDS = ('gan', 'lstm', 'simlpe')


def default_checkpoint_path() -> Path:
    """Return the shipped default model, ``motion_synth_node/pretrained/default.safetensors``."""
    return Path(__file__).resolve().parent / 'pretrained' / 'default.safetensors'


def code_revision() -> str:
    """Return the git revision of this source tree (``<sha>[-dirty]``), else the package version."""
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(['git', 'rev-parse', '--short=12', 'HEAD'], cwd=here, capture_output=True,
                             text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain', '--untracked-files=no', '--', str(here)],
                               cwd=here, capture_output=True, text=True, timeout=5).stdout.strip()
        return sha + ('-dirty' if dirty else '')
    except (OSError, subprocess.SubprocessError):
        from importlib.metadata import PackageNotFoundError, version
        try:
            return 'motion_synth_node ' + version('motion_synth_node')
        except PackageNotFoundError:
            return 'unknown'


def _digest(meta_json: str, tensors: dict) -> str:
    """Return the sha256 hex digest of the metadata JSON and every tensor (sorted by name)."""
    import torch

    digest = hashlib.sha256(meta_json.encode())
    for name in sorted(tensors):
        array = tensors[name].detach().cpu().contiguous()
        digest.update(f'{name}|{array.dtype}|{tuple(array.shape)}|'.encode())
        digest.update(array.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def write_container(path, tensors: dict, meta: dict) -> Path:
    """Write ``tensors`` (name -> torch.Tensor) and JSON-able ``meta`` to ``path`` atomically."""
    from safetensors.torch import save

    path = Path(path)
    tensors = {name: value.detach().cpu().contiguous().clone() for name, value in tensors.items()}
    meta_json = json.dumps({'format': FORMAT, 'format_version': FORMAT_VERSION, **meta}, sort_keys=True)
    payload = save(tensors, metadata={'motion_synth': meta_json, 'sha256': _digest(meta_json, tensors)})
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    try:
        with os.fdopen(handle, 'wb') as stream:
            stream.write(payload)
            stream.flush()
            os.fsync(stream.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temp, 0o666 & ~umask)       # mkstemp creates 0600; give the usual file mode
        os.replace(temp, path)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise
    return path


def read_container(path) -> tuple[dict, dict]:
    """Read and verify a container; return (tensors, meta). CheckpointError on any problem."""
    from safetensors import SafetensorError
    from safetensors.torch import load

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f'{path}: no such checkpoint file')
    data = path.read_bytes()
    try:
        header_size = int.from_bytes(data[:8], 'little')
        if len(data) < 8 or header_size > len(data) - 8:
            raise ValueError('header larger than the file')
        header = json.loads(data[8:8 + header_size])
        tensors = load(data)
    except (SafetensorError, ValueError, UnicodeDecodeError, OSError) as error:
        raise CheckpointError(f'{path}: not a readable safetensors file (truncated or corrupt?): {error}') \
            from None
    extra = header.get('__metadata__') or {}
    if 'motion_synth' not in extra or 'sha256' not in extra:
        raise CheckpointError(f'{path}: not a motion_synth_node checkpoint (no motion_synth metadata)')
    if _digest(extra['motion_synth'], tensors) != extra['sha256']:
        raise CheckpointError(f'{path}: checksum mismatch: the file was modified or damaged after writing')
    try:
        meta = json.loads(extra['motion_synth'])
    except ValueError as error:
        raise CheckpointError(f'{path}: metadata is not valid JSON: {error}') from None
    if meta.get('format') != FORMAT or meta.get('format_version') != FORMAT_VERSION:
        raise CheckpointError(f'{path}: unsupported checkpoint format {meta.get("format")!r} '
                              f'version {meta.get("format_version")!r} (expected {FORMAT} {FORMAT_VERSION})')
    return tensors, meta


def save_checkpoint(path, *, kind: str, network, network_config: dict, skeleton, normalizer, label_names,
                    fps: float, seed_frames: int, future_frames: int, seed_windows: dict,
                    predictor_options: dict | None = None, data_summary: dict | None = None,
                    train_config: dict | None = None, extra: dict | None = None,
                    motion_db=None) -> Path:
    """Write a model checkpoint that :func:`load_predictor` turns into a MotionPredictor.

    Args:
        path: destination ``*.safetensors`` (written atomically).
        kind: 'gan' (network is a Generator), 'lstm' (an LSTMForecaster) or 'simlpe' (a SiMLPe).
        network: the forecasting torch module (seed, control -> future, canonical normalised frame).
        network_config: its config dataclass as a dict.
        skeleton: Skeleton of every array.
        normalizer: Normalizer the network was trained with.
        label_names: L labels, in control-vector order.
        fps: frame rate.
        seed_frames: T_s.
        future_frames: T_f.
        seed_windows: label -> (T_s, J, 3) real seed window in metres, one per label.
        predictor_options: e.g. {'reproject_bones': True}.
        data_summary: what the model was trained on.
        train_config: the resolved training config.
        extra: anything else JSON-able (final losses, wall time).
        motion_db: optional MotionDatabase of real frames per label (run-time guards).

    """
    import torch

    if kind not in MODEL_KINDS:
        raise ValueError(f'model kind must be one of {MODEL_KINDS}, got {kind!r}')
    label_names = list(label_names)
    missing = [label for label in label_names if label not in seed_windows]
    if missing:
        raise ValueError(f'no seed window for labels {missing}')
    windows = np.stack([np.asarray(seed_windows[label], dtype=np.float32) for label in label_names])
    if windows.shape[1:] != (seed_frames, skeleton.num_joints, 3):
        raise ValueError(f'seed windows must be (T_s={seed_frames}, J={skeleton.num_joints}, 3), '
                         f'got {windows.shape[1:]}')
    tensors = {f'net.{name}': value for name, value in network.state_dict().items()}
    tensors['seed_windows'] = torch.from_numpy(windows)
    meta = {
        'kind': kind, 'network_config': network_config, 'skeleton': skeleton.to_dict(),
        'normalizer': normalizer.to_dict(), 'label_names': label_names, 'fps': float(fps),
        'seed_frames': int(seed_frames), 'future_frames': int(future_frames),
        'predictor_options': predictor_options or {}, 'data_summary': data_summary or {},
        'train_config': train_config or {}, 'code_revision': code_revision(), 'extra': extra or {},
    }
    if motion_db is not None:
        db_tensors, meta['motion_db'] = motion_db.to_tensors()
        tensors.update(db_tensors)
    return write_container(path, tensors, meta)


def build_network(kind: str, network_config: dict):
    """Return the untrained forecasting network of ``kind`` built from its config dict."""
    from motion_synth_node.models import (
        Generator,
        GeneratorConfig,
        LSTMConfig,
        LSTMForecaster,
        SiMLPe,
        SiMLPeConfig,
    )

    if kind == 'gan':
        return Generator(GeneratorConfig(**network_config))
    if kind == 'lstm':
        return LSTMForecaster(LSTMConfig(**network_config))
    if kind == 'simlpe':
        return SiMLPe(SiMLPeConfig(**network_config))
    raise ValueError(f'model kind must be one of {MODEL_KINDS}, got {kind!r}')


def load_predictor(path=None, device: str = 'cpu', num_threads: int | None = None):
    """Return the MotionPredictor stored in ``path`` (None = the shipped default model).

    Raises CheckpointError for a missing, truncated, tampered or incompatible file.
    """
    import torch

    from motion_synth_node.data.normalization import Normalizer
    from motion_synth_node.motion_matching import MotionDatabase
    from motion_synth_node.predictor import GANPredictor, LSTMPredictor, SiMLPePredictor, model_variant
    from motion_synth_node.skeleton import Skeleton

    path = Path(path) if path is not None else default_checkpoint_path()
    if num_threads:
        torch.set_num_threads(int(num_threads))
    tensors, meta = read_container(path)
    try:
        kind = meta['kind']
        skeleton = Skeleton.from_dict(meta['skeleton'])
        normalizer = Normalizer.from_dict(meta['normalizer'])
        network = build_network(kind, meta['network_config'])
        weights = {name[4:]: value for name, value in tensors.items() if name.startswith('net.')}
        network.load_state_dict(weights, strict=True)
        windows = tensors['seed_windows'].numpy()
        labels = meta['label_names']
        predictor_class = {'gan': GANPredictor, 'lstm': LSTMPredictor, 'simlpe': SiMLPePredictor}[kind]
        predictor = predictor_class(
            network, skeleton=skeleton, normalizer=normalizer, label_names=labels,
            fps=meta['fps'], seed_frames=meta['seed_frames'], future_frames=meta['future_frames'],
            seed_windows=dict(zip(labels, windows, strict=True)), device=device,
            **meta.get('predictor_options', {}))
        predictor.motion_db = MotionDatabase.from_tensors(tensors, meta.get('motion_db'), skeleton)
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        raise CheckpointError(f'{path}: incompatible checkpoint: {error}') from None
    predictor.metadata = meta
    predictor.name = model_variant(kind, meta['network_config'], meta.get('train_config'), meta.get('extra'))
    return predictor


# ---- training state (optimisers and RNGs without pickle) -------------------------------------------

def optimizer_state_to_tensors(prefix: str, state_dict: dict) -> tuple[dict, dict]:
    """Split an optimiser state_dict into tensors {prefix.state.<param>.<key>} and JSON-able rest."""
    import torch

    tensors, scalars = {}, {}
    for index, state in state_dict['state'].items():
        for key, value in state.items():
            if torch.is_tensor(value):
                tensors[f'{prefix}.state.{index}.{key}'] = value
            else:
                scalars[f'{index}.{key}'] = value
    return tensors, {'param_groups': state_dict['param_groups'], 'scalars': scalars}


def optimizer_state_from_tensors(prefix: str, tensors: dict, meta: dict) -> dict:
    """Inverse of :func:`optimizer_state_to_tensors`: an optimiser state_dict."""
    state = {}
    start = f'{prefix}.state.'
    for name, value in tensors.items():
        if name.startswith(start):
            index, key = name[len(start):].split('.', 1)
            state.setdefault(int(index), {})[key] = value
    for name, value in meta['scalars'].items():
        index, key = name.split('.', 1)
        state.setdefault(int(index), {})[key] = value
    groups = [{key: tuple(value) if isinstance(value, list) and key != 'params' else value
               for key, value in group.items()} for group in meta['param_groups']]  # JSON lists -> tuples
    return {'state': state, 'param_groups': groups}


def rng_state() -> tuple[dict, dict]:
    """Return (tensors, JSON) of the python, numpy and torch global RNG states (CUDA's where it is in use)."""
    import random

    import torch

    version, internal, gauss = random.getstate()
    numpy_state = np.random.get_state(legacy=False)
    numpy_state['state']['key'] = numpy_state['state']['key'].tolist()
    tensors = {'rng.torch': torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():      # noise drawn on a GPU
        states = torch.cuda.get_rng_state_all()
        tensors.update({f'rng.cuda.{index}': state for index, state in enumerate(states)})
    return tensors, {'python': [version, list(internal), gauss], 'numpy': numpy_state}


def set_rng_state(tensors: dict, meta: dict) -> None:
    """Restore what :func:`rng_state` returned."""
    import random

    import torch

    version, internal, gauss = meta['python']
    random.setstate((version, tuple(internal), gauss))
    numpy_state = {**meta['numpy'], 'state': {**meta['numpy']['state']}}
    numpy_state['state']['key'] = np.asarray(numpy_state['state']['key'], dtype=np.uint32)
    np.random.set_state(numpy_state)
    torch.set_rng_state(tensors['rng.torch'])
    devices = sum(key.startswith('rng.cuda.') for key in tensors)
    cuda = [tensors[f'rng.cuda.{index}'] for index in range(devices)]
    if not cuda:
        return
    if torch.cuda.is_available() and torch.cuda.device_count() == len(cuda):
        torch.cuda.set_rng_state_all(cuda)
    else:
        import warnings

        here = torch.cuda.device_count() if torch.cuda.is_available() else 0
        warnings.warn(f'the resume state holds the RNG of {len(cuda)} GPU(s) and this machine has {here}: '
                      'noise drawn on a GPU does not continue the run exactly', stacklevel=2)
