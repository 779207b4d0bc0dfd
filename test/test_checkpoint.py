"""Checkpoints: exact round trip; truncated, tampered or incompatible files refused; predictor frames."""
import json
import math
import random

import numpy as np
import pytest
import torch

from motion_synth_node.checkpoint import (
    default_checkpoint_path,
    load_predictor,
    optimizer_state_from_tensors,
    optimizer_state_to_tensors,
    read_container,
    rng_state,
    save_checkpoint,
    set_rng_state,
    write_container,
)
from motion_synth_node.data.deepmimic import humanoid_skeleton
from motion_synth_node.data.normalization import Normalizer
from motion_synth_node.errors import CheckpointError
from motion_synth_node.models import (
    Generator,
    GeneratorConfig,
    LSTMConfig,
    LSTMForecaster,
    SiMLPe,
    SiMLPeConfig,
)
from motion_synth_node.models.bones import bone_lengths
from motion_synth_node.predictor import GANPredictor, LSTMPredictor, NetworkPredictor, SiMLPePredictor

LABELS = ['jump', 'run', 'walk']
SEED_FRAMES, FUTURE_FRAMES = 10, 8


@pytest.fixture(scope='module')
def skeleton():
    return humanoid_skeleton()


def _seeds(skeleton, batch=3, seed=0):
    rng = np.random.default_rng(seed)
    base = rng.normal(0, 0.3, (1, 1, skeleton.num_joints, 3)) + np.array([0.0, 0.0, 1.0])
    return (base + rng.normal(0, 0.02, (batch, SEED_FRAMES, skeleton.num_joints, 3))).astype(np.float32)


def _network(kind, joints):
    torch.manual_seed(0)
    if kind == 'gan':
        config = GeneratorConfig(joints, len(LABELS), SEED_FRAMES, FUTURE_FRAMES, hidden=16, residual=False)
        return Generator(config), config
    if kind == 'simlpe':
        config = SiMLPeConfig(joints, len(LABELS), SEED_FRAMES, FUTURE_FRAMES, hidden=16, layers=3,
                              init_gain=1.0)
        return SiMLPe(config), config
    config = LSTMConfig(joints, len(LABELS), SEED_FRAMES, FUTURE_FRAMES, hidden=16, residual=False)
    return LSTMForecaster(config), config


def _save(path, skeleton, kind='gan', **options):
    network, config = _network(kind, skeleton.num_joints)
    rng = np.random.default_rng(1)
    joints = skeleton.num_joints
    normalizer = Normalizer(rng.normal(0, 0.1, (joints, 3)), rng.uniform(0.1, 0.5, (joints, 3)))
    windows = dict(zip(LABELS, _seeds(skeleton, len(LABELS)), strict=True))
    save_checkpoint(path, kind=kind, network=network, network_config=vars(config), skeleton=skeleton,
                    normalizer=normalizer, label_names=LABELS, fps=30.0, seed_frames=SEED_FRAMES,
                    future_frames=FUTURE_FRAMES, seed_windows=windows, predictor_options=options,
                    data_summary={'sources': ['test']}, train_config={'note': 'unit test'})
    return network, normalizer, windows


@pytest.mark.parametrize('kind', ['gan', 'lstm', 'simlpe'])
def test_round_trip_reproduces_outputs_exactly(tmp_path, skeleton, kind):
    path = tmp_path / 'model.safetensors'
    network, normalizer, windows = _save(path, skeleton, kind)
    original = NetworkPredictor(network, kind=kind, skeleton=skeleton, normalizer=normalizer,
                                label_names=LABELS, fps=30.0, seed_frames=SEED_FRAMES,
                                future_frames=FUTURE_FRAMES)
    loaded = load_predictor(path, num_threads=1)
    seed, control = _seeds(skeleton, 4, seed=5), np.eye(3, dtype=np.float32)[[0, 1, 2, 1]]
    a = original.predict(seed, control, generator=torch.Generator().manual_seed(2))
    b = loaded.predict(seed, control, generator=torch.Generator().manual_seed(2))
    assert a.shape == (4, FUTURE_FRAMES, skeleton.num_joints, 3)
    assert np.array_equal(a, b)
    assert loaded.skeleton == skeleton and loaded.label_names == LABELS and loaded.fps == 30.0
    assert (loaded.seed_frames, loaded.future_frames) == (SEED_FRAMES, FUTURE_FRAMES)
    for label in LABELS:
        assert np.array_equal(loaded.seed_windows[label], windows[label])
    np.testing.assert_array_equal(loaded.normalizer.std, normalizer.std)
    meta = loaded.metadata
    assert meta['kind'] == kind and meta['data_summary'] == {'sources': ['test']}
    assert meta['code_revision'] and meta['network_config']['hidden'] == 16
    assert loaded.name == ('attention_wgan_gp' if kind == 'gan' else kind)
    assert isinstance(loaded, {'gan': GANPredictor, 'lstm': LSTMPredictor, 'simlpe': SiMLPePredictor}[kind])


@pytest.mark.parametrize('kind', ['gan', 'lstm', 'simlpe', 'shipped'])
def test_traced_predictor_gives_the_eager_numbers_for_every_batch_size(tmp_path, skeleton, kind):
    if kind == 'shipped':                    # residual, turn prior, attention, bone re-projection
        predictor = load_predictor(None, num_threads=1)
        seeds = np.stack([predictor.seed_windows[label] for label in predictor.label_names[:5]])
    else:
        _save(tmp_path / 'model.safetensors', skeleton, kind)
        predictor = load_predictor(tmp_path / 'model.safetensors', num_threads=1)
        seeds = _seeds(skeleton, 5, seed=7)
    controls = np.eye(predictor.num_labels, dtype=np.float32)[np.arange(5) % predictor.num_labels]
    eager = {batch: predictor.predict(seeds[:batch], controls[:batch], torch.Generator().manual_seed(batch))
             for batch in (1, 2, 5)}
    assert predictor.trace() is predictor and predictor.traced is not None
    for batch, expected in eager.items():
        traced = predictor.predict(seeds[:batch], controls[:batch], torch.Generator().manual_seed(batch))
        np.testing.assert_allclose(traced, expected, atol=1e-5)
    if kind in ('gan', 'shipped'):           # the noise still comes from the generator
        a, b = (predictor.predict(seeds[:2], controls[:2], torch.Generator().manual_seed(s)) for s in (1, 2))
        assert not np.allclose(a, b)


def test_traced_graph_holds_no_skeleton_setup(skeleton):
    """The bone-chain matrix is a constant of the graph, not rebuilt on every call (a first call of the
    cached helper inside the trace used to record its 14-bone construction loop)."""
    from motion_synth_node.models import bones

    for cached in (bones._chains, bones._to_bones, bones._to_joints):
        cached.cache_clear()
    predictor = load_predictor(None, num_threads=1).trace()
    kinds = [node.kind() for node in predictor.traced.graph.nodes()]
    assert 'aten::matmul' in kinds
    assert 'aten::copy_' not in kinds and 'aten::zeros' not in kinds


def test_traced_graph_has_no_scalar_arithmetic():
    """No operation of the shipped traced graph takes a 0-dim tensor or a traced size as an operand.

    Each such operand costs a scalar conversion per call (several microseconds each in the batch-1
    graph, where the whole predict path is ~1 ms): the prior, the attention's gamma and the
    canonicalisation keep their constants at least 1-D or folded into weights.
    """
    predictor = load_predictor(None, num_threads=1).trace()
    graph = predictor.traced.graph
    assert not list(graph.findAllNodes('prim::NumToTensor'))
    arithmetic = {'aten::mul', 'aten::div', 'aten::add', 'aten::sub'}
    scalars = []
    for node in graph.nodes():
        if node.kind() not in arithmetic:
            continue
        for value in list(node.inputs())[:2]:
            if value.node().kind() == 'prim::Constant' and value.type().kind() == 'TensorType':
                if value.toIValue().dim() == 0:
                    scalars.append(str(node).strip())
    assert not scalars, scalars


def test_predictor_works_in_the_seed_frame_and_keeps_bone_lengths(tmp_path, skeleton):
    path = tmp_path / 'model.safetensors'
    _save(path, skeleton, reproject_bones=True)
    predictor = load_predictor(path)
    seed, control = _seeds(skeleton, 2, seed=3), np.eye(3, dtype=np.float32)[[2, 0]]
    angle = 1.1
    cos, sin = math.cos(angle), math.sin(angle)
    rotation = np.array([[cos, -sin, 0], [sin, cos, 0], [0, 0, 1]], dtype=np.float32)
    shift = np.array([3.0, -2.0, 0.0], dtype=np.float32)
    moved = seed @ rotation.T + shift
    future = predictor.predict(seed, control, generator=torch.Generator().manual_seed(0))
    future_moved = predictor.predict(moved, control, generator=torch.Generator().manual_seed(0))
    np.testing.assert_allclose(future_moved, future @ rotation.T + shift, atol=2e-4)
    lengths = bone_lengths(torch.from_numpy(seed), skeleton).mean(dim=1, keepdim=True)
    np.testing.assert_allclose(bone_lengths(torch.from_numpy(future), skeleton),
                               lengths.expand(-1, FUTURE_FRAMES, -1), atol=1e-5)
    with pytest.raises(ValueError, match='valid labels'):
        predictor.label_vector('fly')
    with pytest.raises(ValueError, match='seed must be'):
        predictor.predict(seed[:, :3], control)


def test_truncated_tampered_and_foreign_files_are_refused(tmp_path, skeleton):
    path = tmp_path / 'model.safetensors'
    _save(path, skeleton)
    data = path.read_bytes()

    truncated = tmp_path / 'truncated.safetensors'
    truncated.write_bytes(data[:len(data) // 2])
    with pytest.raises(CheckpointError, match='truncated'):
        load_predictor(truncated)
    tiny = tmp_path / 'tiny.safetensors'
    tiny.write_bytes(data[:5])
    with pytest.raises(CheckpointError, match='truncated'):
        load_predictor(tiny)

    weights = bytearray(data)
    weights[-7] ^= 0x40                          # a bit of the last tensor
    flipped = tmp_path / 'flipped.safetensors'
    flipped.write_bytes(bytes(weights))
    with pytest.raises(CheckpointError, match='checksum'):
        load_predictor(flipped)

    header = data.replace(b'\\"fps\\": 30.0', b'\\"fps\\": 60.0')    # same length, still valid JSON
    assert header != data
    edited = tmp_path / 'edited.safetensors'
    edited.write_bytes(header)
    with pytest.raises(CheckpointError, match='checksum'):
        load_predictor(edited)

    with pytest.raises(CheckpointError, match='no such checkpoint'):
        load_predictor(tmp_path / 'missing.safetensors')

    from safetensors.torch import save_file
    foreign = tmp_path / 'foreign.safetensors'
    save_file({'w': torch.zeros(2)}, str(foreign))
    with pytest.raises(CheckpointError, match='not a motion_synth_node checkpoint'):
        load_predictor(foreign)


def test_incompatible_metadata_is_refused(tmp_path, skeleton):
    path = tmp_path / 'model.safetensors'
    _save(path, skeleton)
    tensors, meta = read_container(path)
    meta['network_config']['hidden'] = 32        # weights no longer fit
    write_container(path, tensors, {k: v for k, v in meta.items() if not k.startswith('format')})
    with pytest.raises(CheckpointError, match='incompatible'):
        load_predictor(path)
    meta['network_config']['hidden'] = 16
    meta['kind'] = 'diffusion'
    write_container(path, tensors, {k: v for k, v in meta.items() if not k.startswith('format')})
    with pytest.raises(CheckpointError, match='incompatible'):
        load_predictor(path)


def test_checkpoint_code_never_unpickles():
    from pathlib import Path
    source = (Path(__file__).resolve().parents[1] / 'motion_synth_node' / 'checkpoint.py').read_text()
    assert 'torch.load' not in source and 'import pickle' not in source and 'allow_pickle=True' not in source


def test_optimizer_and_rng_state_round_trip(tmp_path):
    torch.manual_seed(0)
    net = torch.nn.Linear(3, 2)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3, betas=(0.0, 0.9))
    for _ in range(3):
        optimizer.zero_grad()
        net(torch.randn(4, 3)).pow(2).sum().backward()
        optimizer.step()
    tensors, meta = optimizer_state_to_tensors('opt', optimizer.state_dict())
    rng_tensors, rng_meta = rng_state()
    path = write_container(tmp_path / 'state.safetensors', {**tensors, **rng_tensors},
                           {'opt': meta, 'rng': rng_meta})
    expected = (random.random(), np.random.rand(), torch.rand(2))
    loaded, loaded_meta = read_container(path)
    json.dumps(loaded_meta)
    set_rng_state(loaded, loaded_meta['rng'])
    assert (random.random(), np.random.rand()) == expected[:2] and torch.equal(torch.rand(2), expected[2])
    restored = torch.optim.Adam(net.parameters(), lr=0.5)
    restored.load_state_dict(optimizer_state_from_tensors('opt', loaded, loaded_meta['opt']))
    original, again = optimizer.state_dict(), restored.state_dict()
    assert again['param_groups'] == original['param_groups']
    for index, state in original['state'].items():
        for key, value in state.items():
            assert torch.equal(torch.as_tensor(again['state'][index][key]), torch.as_tensor(value))


def test_rng_state_keeps_the_gpu_generators_where_they_are_in_use(tmp_path, monkeypatch):
    """No GPU here: torch.cuda's state calls are replaced by a two-device stand-in that keeps bytes."""
    devices = [torch.tensor([1, 2, 3], dtype=torch.uint8), torch.tensor([4, 5], dtype=torch.uint8)]
    restored = []
    monkeypatch.setattr(torch.cuda, 'is_available', lambda: True)
    monkeypatch.setattr(torch.cuda, 'is_initialized', lambda: True)
    monkeypatch.setattr(torch.cuda, 'device_count', lambda: 2)
    monkeypatch.setattr(torch.cuda, 'get_rng_state_all', lambda: [state.clone() for state in devices])
    monkeypatch.setattr(torch.cuda, 'set_rng_state_all', restored.extend)
    rng_tensors, rng_meta = rng_state()
    assert sorted(key for key in rng_tensors if key.startswith('rng.cuda.')) == ['rng.cuda.0', 'rng.cuda.1']
    path = write_container(tmp_path / 'state.safetensors', rng_tensors, {'rng': rng_meta})
    loaded, loaded_meta = read_container(path)
    set_rng_state(loaded, loaded_meta['rng'])
    assert [state.tolist() for state in restored] == [[1, 2, 3], [4, 5]]
    restored.clear()
    monkeypatch.setattr(torch.cuda, 'device_count', lambda: 1)     # resumed on another machine
    with pytest.warns(UserWarning, match='RNG of 2 GPU.s. and this machine has 1'):
        set_rng_state(loaded, loaded_meta['rng'])
    assert restored == []
    monkeypatch.setattr(torch.cuda, 'is_initialized', lambda: False)   # a CPU run: no GPU state written
    assert not any(key.startswith('rng.cuda.') for key in rng_state()[0])


def test_default_checkpoint_path_points_into_the_package():
    path = default_checkpoint_path()
    assert path.name == 'default.safetensors' and path.parent.name == 'pretrained'


def test_the_shipped_default_model_loads_and_continues_its_seeds():
    predictor = load_predictor()
    assert predictor.kind == 'gan' and predictor.num_labels >= 10 and predictor.fps == 30.0
    assert predictor.name == 'wgan_gp'                 # the fast default's generator has no attention
    labels = predictor.label_names
    seeds = np.stack([predictor.seed_windows[label] for label in labels])
    control = np.stack([predictor.label_vector(label) for label in labels])
    future = predictor.predict(seeds, control, generator=torch.Generator().manual_seed(0))
    assert future.shape == (len(labels), predictor.future_frames, predictor.skeleton.num_joints, 3)
    assert np.isfinite(future).all()
    jump = np.linalg.norm(future[:, 0] - seeds[:, -1], axis=-1).mean()
    assert jump < 0.1, f'first generated frame is {jump:.3f} m from the last seed frame'
    size = default_checkpoint_path().stat().st_size
    assert size < 20 * 1024 * 1024
