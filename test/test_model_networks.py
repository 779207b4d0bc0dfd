"""Networks: shapes for any joint count, self-attention maths, gamma at 0 and learning, bone re-projection."""
import pytest
import torch

from motion_synth_node.models import (
    Classifier,
    ClassifierConfig,
    Critic,
    CriticConfig,
    Generator,
    GeneratorConfig,
    LSTMConfig,
    LSTMForecaster,
    SelfAttention,
)
from motion_synth_node.models.bones import bone_lengths, reproject_bone_lengths
from motion_synth_node.models.layers import (
    channels_to_motion,
    motion_to_channels,
    motion_to_tokens,
    tokens_to_motion,
)
from motion_synth_node.models.priors import turn_continuation
from motion_synth_node.skeleton import Skeleton


def chain_skeleton(joints):
    return Skeleton([f'j{i}' for i in range(joints)], [-1] + [max(0, i - 2) for i in range(1, joints)])


@pytest.mark.parametrize('joints', [1, 4, 15, 31])
@pytest.mark.parametrize('attention', [True, False])
def test_shapes_for_any_joint_count(joints, attention):
    torch.manual_seed(0)
    labels, batch, seed_frames, future_frames = 3, 2, 12, 7
    seed = torch.randn(batch, seed_frames, joints, 3)
    control = torch.eye(labels)[[0, 2]]
    generator = Generator(GeneratorConfig(joints, labels, seed_frames, future_frames, hidden=16,
                                          attention=attention))
    future = generator(seed, control)
    assert future.shape == (batch, future_frames, joints, 3)
    critic = Critic(CriticConfig(joints, labels, hidden=16, attention=attention))
    assert critic(torch.cat([seed, future], 1), control).shape == (batch,)
    classifier = Classifier(ClassifierConfig(joints, labels, hidden=16))
    assert classifier(future).shape == (batch, labels)
    lstm = LSTMForecaster(LSTMConfig(joints, labels, seed_frames, future_frames, hidden=16))
    assert lstm(seed, control).shape == (batch, future_frames, joints, 3)
    has_attention = any(isinstance(m, SelfAttention) for m in generator.modules())
    assert has_attention == attention
    assert any(isinstance(m, SelfAttention) for m in critic.modules()) == attention


def test_residual_networks_start_as_zero_velocity():
    seed = torch.randn(3, 10, 5, 3)
    control = torch.eye(2)[[0, 1, 0]]
    nets = Generator(GeneratorConfig(5, 2, 10, 6, hidden=8)), LSTMForecaster(LSTMConfig(5, 2, 10, 6, 8))
    for net in nets:
        future = net(seed, control)
        assert torch.equal(future, seed[:, -1:].expand(-1, 6, -1, -1))


def test_extrapolating_generator_starts_as_constant_velocity():
    seed = torch.randn(2, 10, 4, 3)
    net = Generator(GeneratorConfig(4, 2, 10, 6, hidden=8, extrapolate=True))
    future = net(seed, torch.eye(2))
    steps = torch.arange(1, 7, dtype=seed.dtype)[None, :, None, None]
    torch.testing.assert_close(future, seed[:, -1:] + steps * (seed[:, -1:] - seed[:, -2:-1]))


def test_turn_prior_generator_starts_as_the_turn_continuation():
    from motion_synth_node.models.priors import turn_continuation

    seed = torch.randn(2, 10, 4, 3) * 0.1 + torch.linspace(0, 0.5, 10)[None, :, None, None]
    mean, std = torch.full((4, 3), 0.2), torch.full((4, 3), 0.5)
    net = Generator(GeneratorConfig(4, 2, 10, 6, hidden=8, prior='turn', heading_joints=(1, 2)))
    net.set_normalizer(mean, std)
    future = net((seed - mean) / std, torch.eye(2)) * std + mean           # the head starts at zero
    torch.testing.assert_close(future, turn_continuation(seed, 6, (1, 2)), atol=1e-5, rtol=0)
    assert {'norm_mean', 'norm_std'} <= set(net.state_dict())
    with pytest.raises(ValueError, match="prior 'turn' needs residual"):
        Generator(GeneratorConfig(4, 2, 10, 6, prior='turn', extrapolate=True))
    with pytest.raises(ValueError, match='travel_gain'):
        Generator(GeneratorConfig(4, 2, 10, 6, prior='last', travel_gain=0.5))
    with pytest.raises(ValueError, match='travel_gain'):
        Generator(GeneratorConfig(4, 2, 10, 6, prior='turn', travel_gain=1.5, heading_joints=(1, 2)))
    damped = Generator(GeneratorConfig(4, 2, 10, 6, hidden=8, prior='turn', heading_joints=(1, 2),
                                       travel_gain=0.5))
    damped.set_normalizer(mean, std)
    torch.testing.assert_close(damped((seed - mean) / std, torch.eye(2)) * std + mean,
                               turn_continuation(seed, 6, (1, 2), travel_gain=0.5), atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match='prior must be one of'):
        Generator(GeneratorConfig(4, 2, 10, 6, prior='ctrv'))


def test_travel_blind_generator_sees_the_poses_not_the_travel():
    """travel_input=False: seeds that differ only in how far the root went give the same future."""
    torch.manual_seed(0)
    mean, std = torch.full((4, 3), 0.2), torch.full((4, 3), 0.5)
    net = Generator(GeneratorConfig(4, 2, 10, 6, hidden=8, travel_input=False, noise_dim=0))
    net.set_normalizer(mean, std)
    torch.nn.init.normal_(net.head.weight, std=0.1)                # a network that is not the identity
    seed = torch.randn(2, 10, 4, 3) * 0.1
    ramp = torch.linspace(-1.0, 0.0, 10)[None, :, None, None] * torch.tensor([0.7, -0.3, 0.0])   # travel
    walked = seed + ramp                                              # same last frame, another travel
    control = torch.eye(2)

    def future(x):
        return net((x - mean) / std, control) * std + mean

    torch.testing.assert_close(future(walked), future(seed), atol=1e-5, rtol=0)
    climbed = seed + torch.linspace(-1.0, 0.0, 10)[None, :, None, None] * torch.tensor([0.0, 0.0, 0.3])
    assert (future(climbed) - future(seed)).abs().max() > 1e-3       # heights are poses, not travel
    assert {'norm_mean', 'norm_std'} <= set(net.state_dict())
    with pytest.raises(ValueError, match='travel_input false needs residual'):
        Generator(GeneratorConfig(4, 2, 10, 6, travel_input=False, residual=False))


def test_travel_blind_turn_prior_adds_the_same_change_to_the_carried_walk():
    """travel_input=False, prior='turn': another travel moves only the prior; the network adds the same."""
    torch.manual_seed(0)
    mean, std = torch.full((4, 3), 0.2), torch.full((4, 3), 0.5)
    config = GeneratorConfig(4, 2, 10, 6, hidden=8, travel_input=False, prior='turn', noise_dim=0,
                             heading_joints=(1, 2))
    net = Generator(config)
    net.set_normalizer(mean, std)
    torch.nn.init.normal_(net.head.weight, std=0.1)
    seed = torch.randn(2, 10, 4, 3) * 0.1
    walked = seed + torch.linspace(-1.0, 0.0, 10)[None, :, None, None] * torch.tensor([0.7, -0.3, 0.0])
    control = torch.eye(2)

    def change(x):                                   # the future less the prior's carried walk, metres
        future = net((x - mean) / std, control) * std + mean
        return future - turn_continuation(x, 6, (1, 2))

    torch.testing.assert_close(change(walked), change(seed), atol=1e-5, rtol=0)
    assert change(seed).abs().max() > 1e-3                           # the network does add something
    walked_future = net((walked - mean) / std, control) * std + mean
    seed_future = net((seed - mean) / std, control) * std + mean
    assert (walked_future - seed_future)[..., :2].abs().max() > 0.1  # the travel is carried on


def test_the_training_config_knows_the_priors_the_networks_have():
    """training/config.py keeps its own (torch-free) copy of the prior names: it must not drift."""
    from motion_synth_node.models.priors import PRIORS
    from motion_synth_node.training import config

    assert config.PRIORS == PRIORS


def test_generator_noise_is_reproducible_with_a_torch_generator():
    net = Generator(GeneratorConfig(4, 2, 8, 8, hidden=8, residual=False))
    seed, control = torch.randn(2, 8, 4, 3), torch.eye(2)
    a = net(seed, control, generator=torch.Generator().manual_seed(3))
    b = net(seed, control, generator=torch.Generator().manual_seed(3))
    c = net(seed, control, generator=torch.Generator().manual_seed(4))
    assert torch.equal(a, b) and not torch.equal(a, c)


@pytest.mark.parametrize('options', [
    {},
    {'attention': False, 'kernel_size': 3, 'layers': 1, 'noise_dim': 0},
    {'residual': False},
    {'velocity': False},
    {'extrapolate': True},
    {'prior': 'turn', 'heading_joints': (1, 2), 'travel_input': False, 'travel_gain': 0.5},
    {'backbone': 'simlpe'},
])
@pytest.mark.parametrize('batch', [1, 3])
def test_generator_inference_path_gives_the_forward_future(options, batch):
    torch.manual_seed(5)
    net = Generator(GeneratorConfig(5, 3, 10, 7, hidden=16, **options))
    net.set_normalizer(torch.full((5, 3), 0.1), torch.full((5, 3), 0.6))
    with torch.no_grad():                      # every weight off its start (zero head, gamma 0)
        for parameter in net.parameters():
            parameter.add_(0.3 * torch.randn_like(parameter))
    net.double()                               # the same maths to double rounding, not float32's
    seed, control = torch.randn(batch, 10, 5, 3).double(), torch.eye(3)[[0, 2, 1][:batch]].double()
    noise = net.sample_noise(batch, 'cpu', torch.Generator().manual_seed(1)).double()
    with torch.inference_mode():
        expected = net(seed, control, noise=noise)
        fast = net.infer(seed, control, noise=noise)
        drawn = net.infer(seed, control, generator=torch.Generator().manual_seed(1))
    assert expected.abs().max() > 0.5                          # the network's output is not trivial
    torch.testing.assert_close(fast, expected, atol=1e-9, rtol=1e-9)
    torch.testing.assert_close(drawn.double(), expected, atol=1e-5, rtol=1e-5)   # noise drawn in float32


@pytest.mark.parametrize('options', [
    {'frames_per_token': 3},
    {'frames_per_token': 2, 'kernel_size': 3, 'prior': 'turn', 'heading_joints': (1, 2),
     'travel_input': False, 'travel_gain': 0.5},
    {'frames_per_token': 6, 'attention': False, 'noise_dim': 0, 'velocity': False},
    {'frames_per_token': 3, 'kernel_sizes': (3, 1, 1, 5, 3), 'prior': 'turn', 'heading_joints': (1, 2),
     'travel_input': False, 'travel_gain': 0.5},
])
@pytest.mark.parametrize('batch', [1, 3])
def test_token_generator_inference_path_gives_the_forward_future(options, batch):
    torch.manual_seed(6)
    net = Generator(GeneratorConfig(5, 3, 12, 6, hidden=16, **options))
    net.set_normalizer(torch.full((5, 3), 0.1), torch.full((5, 3), 0.6))
    with torch.no_grad():
        for parameter in net.parameters():
            parameter.add_(0.3 * torch.randn_like(parameter))
    net.double()
    seed, control = torch.randn(batch, 12, 5, 3).double(), torch.eye(3)[[0, 2, 1][:batch]].double()
    noise = net.sample_noise(batch, 'cpu', torch.Generator().manual_seed(1)).double()
    with torch.inference_mode():
        expected = net(seed, control, noise=noise)
        fast = net.infer(seed, control, noise=noise)
    assert expected.shape == (batch, 6, 5, 3) and expected.abs().max() > 0.5
    torch.testing.assert_close(fast, expected, atol=1e-9, rtol=1e-9)


def test_tokens_hold_consecutive_frames_and_convolutions_run_over_the_tokens():
    motion = torch.randn(2, 12, 5, 3)
    tokens = motion_to_tokens(motion, 3)                                   # (B, 4, 3 * 15)
    assert tokens.shape == (2, 4, 45)
    torch.testing.assert_close(tokens[:, 1], motion[:, 3:6].flatten(1), atol=0, rtol=0)
    torch.testing.assert_close(tokens_to_motion(tokens, 5, 3), motion, atol=0, rtol=0)
    channels = motion_to_channels(motion, 3)
    torch.testing.assert_close(channels_to_motion(channels, 5, 3), motion, atol=0, rtol=0)
    net = Generator(GeneratorConfig(5, 3, 12, 6, hidden=16, frames_per_token=3))
    assert net.encoder[0][0].in_channels == 45 + 3 + 8 and net.head.out_channels == 45
    assert (net.time_map.in_features, net.time_map.out_features) == (4, 2)
    for frames in ((12, 4), (10, 6)):                         # a frame count the tokens do not divide
        with pytest.raises(ValueError, match='frames_per_token must be >= 1 and divide'):
            Generator(GeneratorConfig(5, 3, *frames, hidden=16, frames_per_token=3))
    with pytest.raises(ValueError, match='frames_per_token is an option of the conv backbone, not simlpe'):
        Generator(GeneratorConfig(5, 3, 12, 6, backbone='simlpe', frames_per_token=3))


def test_each_convolution_takes_its_own_kernel_and_a_wrong_list_is_refused():
    net = Generator(GeneratorConfig(5, 3, 12, 6, hidden=16, kernel_sizes=[3, 1, 1, 5, 3]))
    convs = [block[0] for block in (*net.encoder, *net.decoder)] + [net.head]
    assert [conv.kernel_size[0] for conv in convs] == [3, 1, 1, 5, 3]
    assert [conv.padding[0] for conv in convs] == [1, 0, 0, 2, 1]         # every one keeps the frame count
    assert net(torch.randn(2, 12, 5, 3), torch.eye(3)[:2]).shape == (2, 6, 5, 3)
    plain = Generator(GeneratorConfig(5, 3, 12, 6, hidden=16, kernel_size=3))
    plain_convs = [block[0] for block in (*plain.encoder, *plain.decoder)] + [plain.head]
    assert {conv.kernel_size[0] for conv in plain_convs} == {3}
    for wrong in ([3, 1, 1, 3], [3, 1, 2, 1, 3], [3, 1, 0, 1, 3], [3.0, 1, 1, 1, 3], [True, 1, 1, 1, 3]):
        with pytest.raises(ValueError, match=r'kernel_sizes must list 5 odd integers >= 1 \(encoder'):
            Generator(GeneratorConfig(5, 3, 12, 6, hidden=16, kernel_sizes=wrong))
    with pytest.raises(ValueError, match='generator kernel_size must be odd and >= 1, got 4'):
        Generator(GeneratorConfig(5, 3, 12, 6, hidden=16, kernel_size=4))
    with pytest.raises(ValueError, match='kernel_sizes is an option of the conv backbone, not simlpe'):
        Generator(GeneratorConfig(5, 3, 12, 6, backbone='simlpe', kernel_sizes=[1, 1, 1, 1, 1]))


@pytest.mark.parametrize('residual', [True, False])
@pytest.mark.parametrize('batch', [1, 3])
def test_lstm_inference_path_gives_the_forward_future(residual, batch):
    torch.manual_seed(6)
    net = LSTMForecaster(LSTMConfig(5, 3, 10, 7, hidden=16, residual=residual))
    with torch.no_grad():                      # every weight off its start (the zero decoder)
        for parameter in net.parameters():
            parameter.add_(0.3 * torch.randn_like(parameter))
    net.double()
    seed, control = torch.randn(batch, 10, 5, 3).double(), torch.eye(3)[[0, 2, 1][:batch]].double()
    with torch.inference_mode():
        expected = net(seed, control)
        fast = net.infer(seed, control)
    assert (expected[:, -1] - expected[:, 0]).abs().max() > 0.1     # the rollout moves
    torch.testing.assert_close(fast, expected, atol=1e-9, rtol=1e-9)


def test_self_attention_matches_equations_1_to_3():
    torch.manual_seed(1)
    layer = SelfAttention(16)
    assert layer.f.out_channels == 2 and layer.v.out_channels == 16
    assert layer.gamma.item() == 0.0
    x = torch.randn(2, 16, 5)
    assert torch.equal(layer(x), x)  # gamma = 0: identity
    with torch.no_grad():
        layer.gamma.fill_(0.7)
    y = layer(x)
    wf, wg, wh, wv = (m.weight[:, :, 0] for m in (layer.f, layer.g, layer.h, layer.v))
    for b in range(2):
        xs = x[b]                                             # (C, N)
        for j in range(5):
            s = torch.stack([(wf @ xs[:, i]) @ (wg @ xs[:, j]) for i in range(5)])
            beta = torch.exp(s) / torch.exp(s).sum()
            o_j = wv @ sum(beta[i] * (wh @ xs[:, i]) for i in range(5))
            torch.testing.assert_close(y[b, :, j], 0.7 * o_j + xs[:, j], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(layer.last_attention.sum(-1), torch.ones(2, 5))


def test_gamma_moves_under_training():
    torch.manual_seed(2)
    net = Generator(GeneratorConfig(3, 2, 8, 8, hidden=16, residual=False))
    gammas = [m.gamma for m in net.modules() if isinstance(m, SelfAttention)]
    assert gammas and all(g.item() == 0.0 for g in gammas)
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-2)
    seed, control, target = torch.randn(8, 8, 3, 3), torch.eye(2)[[0, 1] * 4], torch.randn(8, 8, 3, 3)
    for _ in range(5):
        optimizer.zero_grad()
        ((net(seed, control, noise=torch.zeros(8, 8)) - target) ** 2).mean().backward()
        optimizer.step()
    assert all(abs(g.item()) > 1e-4 for g in gammas)


def test_bone_reprojection_restores_reference_lengths_and_directions():
    torch.manual_seed(3)
    skeleton = chain_skeleton(7)
    poses = torch.randn(4, 6, 7, 3)
    target = torch.rand(len(skeleton.bones)) + 0.1
    out = reproject_bone_lengths(poses, target, skeleton)
    torch.testing.assert_close(bone_lengths(out, skeleton), target.expand(4, 6, -1))
    torch.testing.assert_close(out[..., 0, :], poses[..., 0, :])
    for parent, child in skeleton.bones:
        before = poses[..., child, :] - poses[..., parent, :]
        after = out[..., child, :] - out[..., parent, :]
        cosine = torch.nn.functional.cosine_similarity(before, after, dim=-1)
        torch.testing.assert_close(cosine, torch.ones_like(cosine))
    # already-correct poses are unchanged
    torch.testing.assert_close(reproject_bone_lengths(out, target, skeleton), out)


def test_the_turn_priors_cached_rows_serve_training_after_a_first_use_in_inference_mode():
    from motion_synth_node.models import priors

    priors._prior_rows.cache_clear()
    seed = torch.randn(2, 10, 4, 3)
    with torch.inference_mode():                                   # the predictor's first horizon
        turn_continuation(seed, 6, (1, 2))
    net = Generator(GeneratorConfig(4, 2, 10, 6, hidden=8, prior='turn', heading_joints=(1, 2)))
    fed_back = seed.clone().requires_grad_()          # a rollout's next seed is the network's own output
    net(fed_back, torch.eye(2)).square().mean().backward()         # then a training step
    assert fed_back.grad is not None and net.head.weight.grad is not None
