"""Losses equal hand-computed values; the gradient penalty agrees with finite differences."""
import math

import pytest
import torch

from motion_synth_node.losses import (
    blend_loss,
    classification_loss,
    critic_loss,
    generator_loss,
    gradient_penalty,
    reconstruction_loss,
    skeleton_loss,
)
from motion_synth_node.models import Critic, CriticConfig
from motion_synth_node.skeleton import Skeleton

TWO_JOINTS = Skeleton(['root', 'tip'], [-1, 0])


def two_joint_motion(tips):
    """(1, T, 2, 3): root at the origin, tip at the given (x, y, z) per frame."""
    tips = torch.tensor(tips, dtype=torch.float64)
    return torch.stack([torch.zeros_like(tips), tips], dim=1)[None]


def test_skeleton_loss_length_and_vector_forms_by_hand():
    seed = two_joint_motion([[1.0, 0, 0], [5.0, 5, 5]])        # reference bone: first seed frame, length 1
    future = two_joint_motion([[0, 2.0, 0], [0, 0, 1.0]])       # lengths 2 and 1, both rotated
    # length form: mean over frames of (1 - 2)^2, (1 - 1)^2
    assert skeleton_loss(seed, future, TWO_JOINTS).item() == pytest.approx(0.5)
    # vector form: ||(1,0,0) - (0,2,0)||^2 = 5, ||(1,0,0) - (0,0,1)||^2 = 2
    assert skeleton_loss(seed, future, TWO_JOINTS, form='vector').item() == pytest.approx(3.5)
    with pytest.raises(ValueError, match='length'):
        skeleton_loss(seed, future, TWO_JOINTS, form='angle')


def test_blend_loss_by_hand():
    seed = two_joint_motion([[9.0, 9, 9], [1.0, 0, 0]])
    future = two_joint_motion([[1.0, 2, 2], [7.0, 7, 7]])
    # last seed pose vs first future pose: root 0, tip ||(0, 2, 2)||^2 = 8
    assert blend_loss(seed, future).item() == pytest.approx(8.0)
    batch = torch.cat([seed, seed]), torch.cat([future, seed[:, -1:].repeat(1, 2, 1, 1)])
    assert blend_loss(*batch).item() == pytest.approx(4.0)


def test_classification_loss_by_hand():
    logits = torch.tensor([[0.0, math.log(3.0)], [0.0, 0.0]])
    control = torch.tensor([[1.0, 0.0], [0.5, 0.5]])
    # sample 1: -log(1/4); sample 2: -(0.5 log 0.5 + 0.5 log 0.5) = log 2
    expected = (math.log(4.0) + math.log(2.0)) / 2
    assert classification_loss(logits, control).item() == pytest.approx(expected, rel=1e-6)
    hard = torch.nn.functional.cross_entropy(logits[:1], torch.tensor([0]))
    assert classification_loss(logits[:1], control[:1]).item() == pytest.approx(hard.item(), rel=1e-6)


def test_reconstruction_and_generator_loss_by_hand():
    seed = two_joint_motion([[1.0, 0, 0], [1.0, 0, 0]])
    future = two_joint_motion([[1.0, 0, 1.0], [2.0, 0, 0]])
    target = two_joint_motion([[1.0, 0, 0], [1.0, 0, 0]])
    assert reconstruction_loss(future, target).item() == pytest.approx(2.0 / 12)
    scores = torch.tensor([0.5, 1.5], dtype=torch.float64)
    logits = torch.tensor([[0.0, 0.0]], dtype=torch.float64)
    control = torch.tensor([[1.0, 0.0]], dtype=torch.float64)
    weights = {'adversarial': 1.0, 'skeleton': 2.0, 'blend': 3.0, 'class': 4.0, 'reconstruction': 5.0}
    loss, terms = generator_loss(scores, seed, future, TWO_JOINTS, weights, logits=logits, control=control,
                                 target=target)
    # adversarial -1; skeleton ((sqrt 2 - 1)^2 + 1) / 2; blend ||(0,0,1)||^2 = 1; class log 2; mse 1/6
    skel = ((math.sqrt(2) - 1) ** 2 + 1) / 2
    assert terms['adversarial'] == pytest.approx(-1.0)
    assert terms['skeleton'] == pytest.approx(skel)
    assert terms['blend'] == pytest.approx(1.0)
    assert terms['class'] == pytest.approx(math.log(2))
    assert loss.item() == pytest.approx(-1 + 2 * skel + 3 + 4 * math.log(2) + 5 / 6)
    # a zero weight drops the term
    _, terms = generator_loss(scores, seed, future, TWO_JOINTS, {**weights, 'skeleton': 0, 'blend': 0})
    assert 'skeleton' not in terms and 'blend' not in terms
    # rows of adversarial weight 0 are left out of the adversarial term (their score does not count)
    _, terms = generator_loss(scores, seed, future, TWO_JOINTS, weights,
                              adversarial_weight=torch.tensor([0.0, 1.0], dtype=torch.float64))
    assert terms['adversarial'] == pytest.approx(-1.5)


def test_critic_loss_uses_the_standard_sign_convention():
    def score(m):
        return m.flatten(1).sum(dim=1)        # linear critic, gradient norm sqrt(numel) everywhere

    real = torch.ones(4, 3, 2, 3)
    fake = torch.zeros(4, 3, 2, 3)
    loss, stats = critic_loss(score, real, fake, gp_weight=10.0)
    penalty = (math.sqrt(18) - 1) ** 2
    assert stats['critic_real'] == pytest.approx(18.0) and stats['critic_fake'] == 0.0
    assert stats['wasserstein'] == pytest.approx(18.0)
    assert stats['gradient_penalty'] == pytest.approx(penalty, rel=1e-5)
    # minimised by the critic: fakes low, reals high
    assert loss.item() == pytest.approx(0.0 - 18.0 + 10 * penalty, rel=1e-5)


def test_critic_loss_takes_the_penalty_at_the_interpolates():
    """A critic whose gradient norm depends on where it is taken: 2 ||m|| for sum(m^2)."""
    def score(m):
        return m.pow(2).flatten(1).sum(dim=1)

    real = torch.full((3, 4, 2, 3), 0.5, dtype=torch.float64)
    fake = torch.randn(3, 4, 2, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    _, stats = critic_loss(score, real, fake, gp_weight=10.0, generator=torch.Generator().manual_seed(4))
    eps = torch.rand(3, 1, 1, 1, generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    mixed = eps * real + (1 - eps) * fake
    expected = ((2 * mixed.flatten(1).norm(dim=1) - 1) ** 2).mean().item()
    assert stats['gradient_penalty'] == pytest.approx(expected, rel=1e-9)
    at_real = ((2 * real.flatten(1).norm(dim=1) - 1) ** 2).mean().item()
    at_fake = ((2 * fake.flatten(1).norm(dim=1) - 1) ** 2).mean().item()
    assert min(abs(expected - at_real), abs(expected - at_fake)) > 1.0        # the test can tell them apart
    penalty = gradient_penalty(score, real, fake, generator=torch.Generator().manual_seed(4))
    assert penalty.item() == pytest.approx(expected, rel=1e-9)                 # one definition in both paths


def tiny_critic():
    torch.manual_seed(5)
    return Critic(CriticConfig(num_joints=2, num_labels=2, hidden=4, layers=1, kernel_size=3)).double()


def test_gradient_penalty_matches_finite_differences():
    critic = tiny_critic()
    control = torch.eye(2, dtype=torch.float64)[[0, 1, 1]]
    real = torch.randn(3, 6, 2, 3, dtype=torch.float64)
    fake = torch.randn(3, 6, 2, 3, dtype=torch.float64)

    def score(m):
        return critic(m, control)

    penalty = gradient_penalty(score, real, fake, generator=torch.Generator().manual_seed(9))
    eps = torch.rand(3, 1, 1, 1, generator=torch.Generator().manual_seed(9), dtype=torch.float64)
    mixed = eps * real + (1 - eps) * fake
    h = 1e-6
    grads = torch.zeros_like(mixed)
    flat = mixed.reshape(3, -1)
    for b in range(3):
        for i in range(flat.shape[1]):
            up, down = flat.clone(), flat.clone()
            up[b, i] += h
            down[b, i] -= h
            grads.reshape(3, -1)[b, i] = (score(up.reshape(mixed.shape))[b]
                                          - score(down.reshape(mixed.shape))[b]) / (2 * h)
    expected = ((grads.flatten(1).norm(dim=1) - 1) ** 2).mean()
    assert penalty.item() == pytest.approx(expected.item(), rel=1e-6)


def test_critic_objective_scores_each_part_with_its_own_control():
    """The critic stage scores real, fake and interpolates in one batch, each with its row's label."""
    from motion_synth_node.training.objectives import CriticObjective

    critic = tiny_critic()
    control = torch.eye(2, dtype=torch.float64)[[0, 1, 1]]
    real = torch.randn(3, 6, 2, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    fake = torch.randn(3, 6, 2, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(3))
    torch.manual_seed(11)
    loss, stats = CriticObjective(critic, gp_weight=10.0)(real, fake, control)
    with torch.no_grad():
        assert stats['critic_real'] == pytest.approx(critic(real, control).mean().item(), rel=1e-9)
        assert stats['critic_fake'] == pytest.approx(critic(fake, control).mean().item(), rel=1e-9)
        swapped = critic(real, control[[1, 0, 0]]).mean().item()
    assert abs(stats['critic_real'] - swapped) > 1e-6                 # the label matters to this critic
    torch.manual_seed(11)
    penalty = gradient_penalty(lambda m: critic(m, control), real, fake)
    assert stats['gradient_penalty'] == pytest.approx(penalty.item(), rel=1e-9)
    assert loss.item() == pytest.approx(stats['critic_fake'] - stats['critic_real'] + 10 * penalty.item(),
                                        rel=1e-9)


def test_gradient_penalty_weight_gradient_matches_finite_differences():
    critic = tiny_critic()
    control = torch.eye(2, dtype=torch.float64)[[0, 1]]
    real = torch.randn(2, 6, 2, 3, dtype=torch.float64)
    fake = torch.randn(2, 6, 2, 3, dtype=torch.float64)

    def penalty():
        return gradient_penalty(lambda m: critic(m, control), real, fake,
                                generator=torch.Generator().manual_seed(1))

    weight = critic.features[0][0].weight
    critic.zero_grad()
    penalty().backward()                      # double backward through the input gradient
    analytic = weight.grad[1, 2, 0].item()
    h = 1e-6
    with torch.no_grad():
        weight[1, 2, 0] += h
    up = penalty().item()
    with torch.no_grad():
        weight[1, 2, 0] -= 2 * h
    down = penalty().item()
    assert analytic == pytest.approx((up - down) / (2 * h), rel=1e-5, abs=1e-9)


def test_weighted_reconstruction_ignores_rows_without_ground_truth():
    prediction = torch.zeros(3, 2, 1, 3)
    target = torch.stack([torch.full((2, 1, 3), v) for v in (1.0, 2.0, 100.0)])
    weight = torch.tensor([1.0, 1.0, 0.0])
    assert reconstruction_loss(prediction, target, weight).item() == pytest.approx((1 + 4) / 2)


def test_velocity_loss_by_hand():
    from motion_synth_node.losses import velocity_loss

    target = two_joint_motion([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])        # tip moves 1 per frame in x
    jitter = two_joint_motion([[0.0, 0, 0], [1.5, 0, 0], [2.0, 0, 0]])        # same end, uneven steps
    assert velocity_loss(target, target).item() == 0.0
    # velocities (1.5, 0.5) vs (1, 1) on one of 6 coordinates per frame: (0.25 + 0.25) / (2 * 6)
    assert velocity_loss(jitter, target).item() == pytest.approx(0.5 / 12)
    assert velocity_loss(jitter + 3.0, target).item() == pytest.approx(0.5 / 12)   # offsets do not count


def test_floor_loss_sees_feet_that_float():
    from motion_synth_node.losses import floor_loss

    frames = torch.arange(30, dtype=torch.float64) / 30
    lift = torch.sin(2 * math.pi * frames)                  # the tip (the foot) rises and falls once
    real = two_joint_motion(torch.stack([torch.zeros_like(lift), torch.zeros_like(lift),
                                         lift - 1.0], -1).tolist())     # root at 0, tip below it
    assert floor_loss(real, real).item() == pytest.approx(0.0, abs=1e-12)
    assert floor_loss(real + torch.tensor([0.5, -2.0, 0.0], dtype=torch.float64), real).item() == \
        pytest.approx(0.0, abs=1e-12)                                   # ground travel does not count
    floating = real + torch.tensor([0.0, 0.0, 0.1], dtype=torch.float64)
    assert floor_loss(floating, real).item() == pytest.approx(0.01, rel=1e-9)
    averaged = real.clone()
    averaged[..., 1, 2] = -1.0                    # the tip held at its mean height: (lift)^2 per frame
    assert floor_loss(averaged, real).item() == pytest.approx(0.5, rel=1e-9)
    weight = torch.tensor([0.0, 1.0], dtype=torch.float64)                       # rows without ground truth
    assert floor_loss(torch.cat([floating, real]), torch.cat([real, real]), weight).item() == \
        pytest.approx(0.0, abs=1e-12)
    prediction = floating.clone().requires_grad_(True)
    floor_loss(prediction, real).backward()                            # the gradient lowers the lowest joint
    assert (prediction.grad[..., 2].sum(-1) > 0).all()


def test_speed_loss_is_blind_to_the_phase_and_sees_a_slow_down():
    from motion_synth_node.losses import speed_loss, velocity_loss

    frames = torch.arange(31, dtype=torch.float64) / 30
    def swing(phase, amplitude=1.0):             # (1, 31, 2, 3): the tip circles once a second
        angle = 2 * math.pi * frames + phase
        return two_joint_motion(torch.stack([amplitude * torch.cos(angle), amplitude * torch.sin(angle),
                                             torch.zeros_like(angle)], -1).tolist())
    real = swing(0.0)
    shifted, slow = swing(1.0), swing(0.0, amplitude=0.5)
    assert speed_loss(real, real).item() == pytest.approx(0.0, abs=1e-12)
    assert speed_loss(shifted, real).item() == pytest.approx(0.0, abs=1e-12)   # another phase, same speed
    assert velocity_loss(shifted, real).item() > 1e-3                           # the velocity MSE punishes it
    # the tip's step 2 sin(pi / 30) against half of it, on one of the two joints (the root stands)
    step = 2 * math.sin(math.pi / 30)
    assert speed_loss(slow, real).item() == pytest.approx((step / 2) ** 2 / 2, rel=1e-6)
    weight = torch.tensor([0.0, 1.0], dtype=torch.float64)                       # rows without ground truth
    both = speed_loss(torch.cat([slow, real]), torch.cat([real, real]), weight)
    assert both.item() == pytest.approx(0.0, abs=1e-12)
    prediction = slow.clone().requires_grad_(True)
    speed_loss(prediction, real).backward()                       # the gradient pushes the slow tip outwards
    radial = (prediction.grad[0, :, 1, :2] * slow[0, :, 1, :2]).sum(-1)
    assert (radial < 0).all()
