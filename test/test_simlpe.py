"""siMLPe: DCT round trip, shapes, zero-velocity start, label and noise conditioning, real training steps,
checkpoint round trip through ``motion-synth train``, and the GAN generator with a siMLPe backbone."""
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.fft import dct, idct

from motion_synth_node.checkpoint import load_predictor
from motion_synth_node.cli import main
from motion_synth_node.errors import ConfigError
from motion_synth_node.losses import reconstruction_loss, velocity_loss
from motion_synth_node.models import Generator, GeneratorConfig, SiMLPe, SiMLPeConfig
from motion_synth_node.models.priors import turn_continuation
from motion_synth_node.models.simlpe import dct_matrix
from motion_synth_node.predictor import GANPredictor, SiMLPePredictor
from motion_synth_node.training.config import load_train_config
from motion_synth_node.training.trainer import Trainer, load_dataset

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config' / 'train' / 'simlpe.yaml'
GAN_CONFIG = REPO / 'config' / 'train' / 'attention_wgan_gp.yaml'
SMALL = ['model.simlpe.layers=4', 'model.simlpe.hidden=32', 'training.batch_size=16',
         'training.num_threads=1', 'training.sample_every=0']


@pytest.fixture(scope='module')
def dataset():
    return load_dataset(str(REPO / 'config' / 'data' / 'pybullet.yaml'), progress=False)


@pytest.mark.parametrize('length', [1, 7, 30])
def test_dct_matrix_is_orthonormal_and_matches_scipy(length):
    matrix = dct_matrix(length)
    np.testing.assert_allclose(matrix.T @ matrix, np.eye(length), atol=1e-12)
    signal = np.random.default_rng(0).normal(size=(length, 5))
    np.testing.assert_allclose(matrix @ signal, dct(signal, type=2, norm='ortho', axis=0), atol=1e-12)
    np.testing.assert_allclose(matrix.T @ (matrix @ signal), signal, atol=1e-12)
    np.testing.assert_allclose(idct(matrix @ signal, type=2, norm='ortho', axis=0), signal, atol=1e-12)


@pytest.mark.parametrize('joints, seed_frames, future_frames', [(1, 6, 6), (15, 30, 30), (22, 10, 25),
                                                                  (4, 25, 10)])
def test_shapes_and_zero_velocity_start(joints, seed_frames, future_frames):
    torch.manual_seed(0)
    net = SiMLPe(SiMLPeConfig(joints, 3, seed_frames, future_frames, hidden=16, layers=3))
    seed = torch.randn(2, seed_frames, joints, 3)
    future = net(seed, torch.eye(3)[[0, 2]])
    assert future.shape == (2, future_frames, joints, 3)
    # blocks and the output layer start at ~0 (xavier gain 1e-8): the zero-velocity baseline
    torch.testing.assert_close(future, seed[:, -1:].expand(-1, future_frames, -1, -1), atol=1e-6, rtol=0)
    assert not any(name.startswith(('dct', 'idct')) for name in net.state_dict())   # derived, not saved


def test_output_depends_on_label_and_only_on_the_past():
    torch.manual_seed(1)
    net = SiMLPe(SiMLPeConfig(5, 4, 12, 8, hidden=16, layers=2, init_gain=1.0))
    seed = torch.randn(1, 12, 5, 3).expand(4, -1, -1, -1)
    future = net(seed, torch.eye(4))
    assert all(not torch.allclose(future[0], future[k]) for k in range(1, 4))
    assert torch.equal(net(seed, torch.eye(4)), future)                  # deterministic without noise


def test_chunked_output_is_the_rollout_of_one_chunk_passes():
    torch.manual_seed(2)
    config = dict(num_joints=4, num_labels=3, seed_frames=12, future_frames=10, hidden=16, layers=2,
                  init_gain=1.0, channel_mixing=True)
    net = SiMLPe(SiMLPeConfig(**config, chunk_frames=4))
    seed, control = torch.randn(2, 12, 4, 3), torch.eye(3)[[0, 1]]
    future = net(seed, control)
    assert future.shape == (2, 10, 4, 3)
    one_pass = SiMLPe(SiMLPeConfig(**{**config, 'future_frames': 4}))   # same weights, one chunk per call
    one_pass.load_state_dict(net.state_dict())
    window, expected = seed, []
    for _ in range(3):                                                     # 4 + 4 + 2 frames
        expected.append(one_pass(window, control))
        window = torch.cat([window, expected[-1]], dim=1)[:, -12:]
    torch.testing.assert_close(future, torch.cat(expected, dim=1)[:, :10])
    with pytest.raises(ValueError, match='chunk_frames'):
        SiMLPe(SiMLPeConfig(**config, chunk_frames=11))


def test_channel_mixing_adds_channel_layers_and_still_starts_at_zero_velocity():
    plain = SiMLPe(SiMLPeConfig(5, 2, 8, 8, hidden=16, layers=3))
    mixed = SiMLPe(SiMLPeConfig(5, 2, 8, 8, hidden=16, layers=3, channel_mixing=True))
    extra = sum(p.numel() for p in mixed.parameters()) - sum(p.numel() for p in plain.parameters())
    assert extra == 3 * (16 * 16 + 16 + 2 * 16)                           # per block: W_c, b_c, LayerNorm
    seed = torch.randn(3, 8, 5, 3)
    torch.testing.assert_close(mixed(seed, torch.eye(2)[[0, 1, 1]]), seed[:, -1:].expand(-1, 8, -1, -1),
                               atol=1e-6, rtol=0)


def _walker(frames: int, speed: float, rate: float, start_yaw: float = 0.3) -> torch.Tensor:
    """A rigid 3-joint body (root, left hip, right hip) walking forward at speed m/frame, turning at rate."""
    body = torch.tensor([[0.0, 0.0, 0.9], [0.0, 0.1, 0.9], [0.0, -0.1, 0.9]], dtype=torch.float64)  # x fwd
    yaw = start_yaw + rate * torch.arange(frames, dtype=torch.float64)
    if rate:
        radius = speed / rate             # centre to the left of the start; position on the circle
        root = torch.stack([radius * (torch.sin(yaw) - np.sin(start_yaw)),
                            -radius * (torch.cos(yaw) - np.cos(start_yaw))], -1)
    else:
        root = torch.arange(frames, dtype=torch.float64)[:, None] * speed * torch.tensor(
            [np.cos(start_yaw), np.sin(start_yaw)])
    cos, sin = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    x, y = body[None, :, 0], body[None, :, 1]
    return torch.stack([root[:, None, 0] + cos * x - sin * y, root[:, None, 1] + sin * x + cos * y,
                        body[None, :, 2].expand(frames, -1)], -1)[None]                    # (1, T, 3, 3)


@pytest.mark.parametrize('rate', [0.0, 0.05, -0.02])
def test_turn_continuation_carries_a_rigid_walk_and_turn_on_exactly(rate):
    motion = _walker(50, 0.04, rate)
    future = turn_continuation(motion[:, :30], 20, heading_joints=(1, 2))
    torch.testing.assert_close(future, motion[:, 30:], atol=1e-9, rtol=0)
    # without heading joints: no turn, the mean root velocity continued, the pose kept
    straight = turn_continuation(motion[:, :30], 20)
    step = (motion[0, 29, 0, :2] - motion[0, 0, 0, :2]) / 29
    torch.testing.assert_close(straight[0, :, 0, :2], motion[0, 29, 0, :2] + step * torch.arange(
        1, 21, dtype=torch.float64)[:, None])
    torch.testing.assert_close(straight[0] - straight[0, :, :1], (motion[0, 29] - motion[0, 29, :1])[None]
                               .expand(20, -1, -1))


@pytest.mark.parametrize('rate', [0.0, 0.05])
def test_turn_continuation_with_a_travel_gain_carries_that_share_of_the_walk(rate):
    motion = _walker(50, 0.04, rate)
    full = turn_continuation(motion[:, :30], 20, heading_joints=(1, 2))
    half = turn_continuation(motion[:, :30], 20, heading_joints=(1, 2), travel_gain=0.5)
    last = motion[:, 29, :1, :2]
    torch.testing.assert_close(half[..., :1, :2] - last, 0.5 * (full[..., :1, :2] - last), atol=1e-9, rtol=0)
    # the pose about the root still turns at the seed's rate; heights are kept
    torch.testing.assert_close(half - half[..., :1, :], full - full[..., :1, :], atol=1e-9, rtol=0)
    still = turn_continuation(motion[:, :30], 20, heading_joints=(1, 2), travel_gain=0.0)
    torch.testing.assert_close(still[..., 0, :], motion[:, 29:30, 0, :].expand(-1, 20, -1), atol=1e-9, rtol=0)


def test_turn_prior_starts_as_the_continuation_in_normalised_coordinates_and_trains(dataset, tmp_path):
    mean, std = torch.tensor([[0.1, -0.2, 0.9]]).repeat(3, 1), torch.tensor([[0.5, 0.4, 0.2]]).repeat(3, 1)
    net = SiMLPe(SiMLPeConfig(3, 2, 30, 20, hidden=16, layers=2, prior='turn', heading_joints=(1, 2)))
    net.set_normalizer(mean, std)
    motion = _walker(50, 0.04, 0.03).float()
    out = net((motion[:, :30] - mean) / std, torch.eye(2)[:1]) * std + mean
    torch.testing.assert_close(out, motion[:, 30:], atol=1e-4, rtol=0)
    assert {'norm_mean', 'norm_std'} <= set(net.state_dict())            # saved with the weights
    with pytest.raises(ValueError, match='prior'):
        SiMLPe(SiMLPeConfig(3, 2, 30, 20, prior='cv'))
    with pytest.raises(ConfigError, match='model.simlpe.prior must be one of'):
        load_train_config(CONFIG, ['model.simlpe.prior=cv'])
    # trained through the CLI: the checkpoint carries the normaliser and the heading joints
    out_dir = tmp_path / 'turn'
    assert main(['train', str(CONFIG), *[a for s in SMALL for a in ('--set', s)], '--set', 'training.steps=3',
                 '--set', 'model.simlpe.prior=turn', '--out', str(out_dir), '--no-progress']) == 0
    predictor = load_predictor(out_dir / 'model.safetensors')
    network = predictor.network
    assert network.config.prior == 'turn'
    assert tuple(network.config.heading_joints) == dataset.skeleton.heading_joints
    np.testing.assert_allclose(network.norm_mean.numpy(), dataset.normalizer.mean, atol=1e-6)
    seed = dataset.split('test').windows[:2, :30].astype(np.float32)
    future = predictor.predict(seed, np.eye(len(dataset.label_names), dtype=np.float32)[[0, 1]])
    assert np.isfinite(future).all() and future.shape == (2, 30, dataset.skeleton.num_joints, 3)


def test_backbone_generator_takes_noise_and_trains(dataset):
    torch.manual_seed(0)
    net = Generator(GeneratorConfig(15, 3, 30, 30, noise_dim=8, backbone='simlpe',
                                    simlpe={'hidden': 16, 'layers': 2, 'init_gain': 1.0}))
    assert isinstance(net.core, SiMLPe) and not hasattr(net, 'encoder')
    seed, control = torch.randn(2, 30, 15, 3), torch.eye(3)[[0, 1]]
    a = net(seed, control, generator=torch.Generator().manual_seed(3))
    b = net(seed, control, generator=torch.Generator().manual_seed(3))
    c = net(seed, control, generator=torch.Generator().manual_seed(4))
    assert a.shape == (2, 30, 15, 3) and torch.equal(a, b) and not torch.equal(a, c)
    with pytest.raises(ValueError, match='backbone must be one of'):
        Generator(GeneratorConfig(15, 3, backbone='transformer'))


def test_euclidean_losses_are_mean_joint_distances():
    prediction, target = torch.zeros(2, 3, 4, 3), torch.zeros(2, 3, 4, 3)
    target[..., 0], target[..., 1] = 3.0, 4.0                             # every joint 5 m off
    target[:, 1:] *= 2                                                    # frames 1, 2: 10 m off
    assert reconstruction_loss(prediction, target, distance='euclidean').item() == pytest.approx(25 / 3)
    assert velocity_loss(prediction, target, distance='euclidean').item() == pytest.approx(2.5)
    assert reconstruction_loss(prediction, target).item() == pytest.approx((25 + 100 + 100) / 3 / 3)
    with pytest.raises(ValueError, match='distance must be one of'):
        reconstruction_loss(prediction, target, distance='huber')


def test_a_few_real_training_steps_lower_the_loss(dataset, tmp_path):
    config = load_train_config(CONFIG, [*SMALL, 'training.lr_generator=0.003'])
    assert config['loss']['distance'] == 'euclidean' and config['model']['kind'] == 'simlpe'
    trainer = Trainer(config, dataset, tmp_path, progress=False)
    assert isinstance(trainer.network, SiMLPe) and trainer.critic is None and trainer.classifier is None
    torch.manual_seed(5)
    windows, control = trainer.sample_batch()
    weights = trainer.loss_weights(0)
    assert weights['adversarial'] == 0 and weights['skeleton'] == 0

    def loss():
        with torch.no_grad():
            return trainer.generator_objective(windows, control, weights, trainer.num_windows)[0].item()

    before = loss()
    for _ in range(15):
        trainer.train_step()
    assert loss() < 0.9 * before


def test_train_cli_writes_a_checkpoint_the_predictor_loader_serves(tmp_path):
    out = tmp_path / 'simlpe'
    assert main(['train', str(CONFIG), *[a for s in [*SMALL, 'training.steps=3'] for a in ('--set', s)],
                 '--out', str(out), '--no-progress']) == 0
    predictor = load_predictor(out / 'model.safetensors', num_threads=1)
    assert isinstance(predictor, SiMLPePredictor) and predictor.name == 'simlpe'
    assert predictor.metadata['network_config']['layers'] == 4
    labels = list(predictor.seed_windows)
    seeds = np.stack([predictor.seed_windows[label] for label in labels[:3]])
    control = np.stack([predictor.label_vector(label) for label in labels[:3]])
    future = predictor.predict(seeds, control)
    assert future.shape == (3, predictor.future_frames, predictor.skeleton.num_joints, 3)
    assert np.isfinite(future).all() and np.array_equal(future, predictor.predict(seeds, control))


def test_gan_with_simlpe_backbone_trains_adversarially_and_round_trips(tmp_path):
    out = tmp_path / 'gan'
    tiny = ['model.generator.backbone=simlpe', 'model.simlpe.layers=2', 'model.simlpe.hidden=16',
            'model.critic.hidden=16', 'model.classifier.hidden=16', 'training.batch_size=8',
            'training.num_threads=1', 'training.sample_every=0', 'training.warmup_steps=1',
            'training.steps=3']
    assert main(['train', str(GAN_CONFIG), *[a for s in tiny for a in ('--set', s)], '--out', str(out),
                 '--no-progress']) == 0
    predictor = load_predictor(out / 'model.safetensors')
    assert isinstance(predictor, GANPredictor)
    assert predictor.metadata['network_config']['backbone'] == 'simlpe'
    assert predictor.metadata['network_config']['simlpe'] == {
        'hidden': 16, 'layers': 2, 'init_gain': 1e-8, 'chunk_frames': 0, 'channel_mixing': False,
        'prior': 'last', 'heading_joints': list(predictor.skeleton.heading_joints)}
    assert isinstance(predictor.network.core, SiMLPe)
    lines = (out / 'losses.csv').read_text().splitlines()
    assert lines[-1].split(',')[2] == 'adversarial'                      # the critic ran
    label = predictor.label_names[0]
    seed, control = predictor.seed_windows[label][None], predictor.label_vector(label)[None]
    a = predictor.predict(seed, control, generator=torch.Generator().manual_seed(1))
    b = predictor.predict(seed, control, generator=torch.Generator().manual_seed(1))
    assert np.array_equal(a, b)


def test_bad_simlpe_options_are_named():
    with pytest.raises(ConfigError, match='model.generator.backbone must be one of'):
        load_train_config(GAN_CONFIG, ['model.generator.backbone=mlp'])
    # the conv backbone's prior and travel levers do not reach siMLPe: said, not dropped silently
    said = (r"backbone simlpe takes its prior from model.simlpe.prior \('last'\), not model.generator.prior "
            r"\('turn'\); model.generator.travel_input")
    with pytest.warns(UserWarning, match=said):
        load_train_config(GAN_CONFIG, ['model.generator.backbone=simlpe'])
    with pytest.raises(ConfigError, match='loss.distance must be one of'):
        load_train_config(CONFIG, ['loss.distance=l1'])
    with pytest.raises(ConfigError, match='model.simlpe needs hidden >= 1'):
        load_train_config(CONFIG, ['model.simlpe.hidden=0'])
