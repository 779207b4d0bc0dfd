"""Losses of the Attention WGAN-GP (paper eqs. 6-11) and the reconstruction term (ROS-free).

Geometric losses (skeleton, blend, reconstruction) are computed in metres on
canonical-frame motion; the critic and the classifier see normalised motion.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from motion_synth_node.data.timeline import constant_velocity_next
from motion_synth_node.models.bones import bone_lengths, bone_vectors
from motion_synth_node.skeleton import Skeleton

SKELETON_LOSS_FORMS = ('length', 'vector')
BLEND_LOSS_FORMS = ('pose', 'velocity')


def _interpolate(real: torch.Tensor, fake: torch.Tensor, generator=None) -> torch.Tensor:
    """Return m = eps r + (1 - eps) f with one eps ~ U[0, 1] per sample, as a leaf requiring grad."""
    eps = torch.rand(real.shape[0], *([1] * (real.dim() - 1)), device=real.device, dtype=real.dtype,
                     generator=generator)
    return (eps * real.detach() + (1 - eps) * fake.detach()).requires_grad_(True)


def _penalty(scores: torch.Tensor, mixed: torch.Tensor) -> torch.Tensor:
    """Return E[(||d scores / d mixed||_2 - 1)^2], differentiable w.r.t. the critic weights."""
    grad, = torch.autograd.grad(scores.sum(), mixed, create_graph=True)
    return ((grad.flatten(1).norm(dim=1) - 1) ** 2).mean()


def gradient_penalty(score_fn, real: torch.Tensor, fake: torch.Tensor,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """Return L_gp = E[(||grad_m D(m)||_2 - 1)^2] on random interpolates m = eps r + (1 - eps) f (eq. 7).

    Args:
        score_fn: maps a (B, T, J, 3) motion to (B,) scores (differentiable twice).
        real: (B, T, J, 3) real motion r (seed and future concatenated).
        fake: (B, T, J, 3) generated motion f.
        generator: optional RNG for eps ~ U[0, 1] (one per sample).

    """
    mixed = _interpolate(real, fake, generator)
    return _penalty(score_fn(mixed), mixed)


def critic_loss(score_fn, real: torch.Tensor, fake: torch.Tensor, gp_weight: float = 10.0,
                generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict]:
    """Return the WGAN-GP critic loss E[D(f)] - E[D(r)] + lambda * L_gp and its parts.

    The paper prints eq. 6 as E[D(r)] - E[D(f)] + lambda L_gp; minimising that
    would teach the critic to score fakes higher. We implement the standard
    WGAN-GP objective (Gulrajani et al. 2017): the critic minimises
    E[D(f)] - E[D(r)] + lambda L_gp, and the generator minimises -E[D(f)] (eq. 8).

    Real, fake and interpolated motions go through ``score_fn`` in ONE batch,
    so a DistributedDataParallel critic sees a single forward per backward.

    Args:
        score_fn: (B, T, J, 3) motion -> (B,) scores.
        real: (B, T, J, 3) real motions r = (x, z).
        fake: (B, T, J, 3) generated motions f = (x, G(x)).
        gp_weight: lambda.
        generator: optional RNG for the interpolation weights.

    Returns:
        (loss, {'critic_real', 'critic_fake', 'wasserstein', 'gradient_penalty'} floats).

    """
    batch = real.shape[0]
    mixed = _interpolate(real, fake, generator)
    scores = score_fn(torch.cat([real.detach(), fake.detach(), mixed]))
    score_real, score_fake, score_mixed = scores[:batch], scores[batch:2 * batch], scores[2 * batch:]
    penalty = _penalty(score_mixed, mixed)
    wasserstein = score_real.mean() - score_fake.mean()
    loss = -wasserstein + gp_weight * penalty
    return loss, {'critic_real': score_real.mean().item(), 'critic_fake': score_fake.mean().item(),
                  'wasserstein': wasserstein.item(), 'gradient_penalty': penalty.item()}


def skeleton_loss(seed: torch.Tensor, future: torch.Tensor, skeleton: Skeleton,
                  form: str = 'length') -> torch.Tensor:
    """Return L_skel of the future against the first seed frame (eq. 9).

    ``'length'`` (default): mean over batch, frames and bones of (|x_0^s| - |z_t^s|)^2,
    the bone-length intent stated in the paper's text. ``'vector'``: eq. 9 as
    printed, mean of ||x_0^s - z_t^s||^2 over batch, frames and bones, which
    also penalises every bone rotation.

    Args:
        seed: (B, T_s, J, 3) metres.
        future: (B, T_f, J, 3) metres.
        skeleton: defines the bone set S.
        form: 'length' or 'vector'.

    """
    if form == 'length':
        reference = bone_lengths(seed[:, :1], skeleton)                        # (B, 1, S)
        return ((bone_lengths(future, skeleton) - reference) ** 2).mean()
    if form == 'vector':
        reference = bone_vectors(seed[:, :1], skeleton)                        # (B, 1, S, 3)
        return ((bone_vectors(future, skeleton) - reference) ** 2).sum(-1).mean()
    raise ValueError(f'skeleton loss form must be one of {SKELETON_LOSS_FORMS}, got {form!r}')


def blend_loss(seed: torch.Tensor, future: torch.Tensor, form: str = 'pose') -> torch.Tensor:
    """Return the seam term of the first future pose z_0.

    ``'pose'``: L_blend = E[||x_T - z_0||^2] against the last seed pose (eq. 10,
    the paper's form; it pulls z_0 onto x_T, so the seam nearly stops).
    ``'velocity'``: E[||(2 x_T - x_{T-1}) - z_0||^2] against the constant-velocity
    continuation of the seed, what the synthesizer's run-time blend aims at.

    Args:
        seed: (B, T_s >= 2, J, 3) metres.
        future: (B, T_f, J, 3) metres.
        form: 'pose' or 'velocity'.

    """
    if form == 'pose':
        expected = seed[:, -1]
    elif form == 'velocity':
        expected = constant_velocity_next(seed)
    else:
        raise ValueError(f'blend loss form must be one of {BLEND_LOSS_FORMS}, got {form!r}')
    return ((expected - future[:, 0]) ** 2).sum(dim=(1, 2)).mean()


def classification_loss(logits: torch.Tensor, control: torch.Tensor) -> torch.Tensor:
    """Return the cross-entropy -E[sum_l y_l log softmax(logits)_l] (eq. 11); control may be soft.

    Args:
        logits: (B, L) classifier outputs.
        control: (B, L) one-hot (or blended) label weights.

    """
    return -(control * F.log_softmax(logits, dim=1)).sum(dim=1).mean()


DISTANCES = ('squared', 'euclidean')


def weighted_mean(error: torch.Tensor, sample_weight: torch.Tensor | None = None) -> torch.Tensor:
    """Return the mean of a per-sample error (B, ...) over everything, or weighted per sample.

    With ``sample_weight`` (B,): the per-sample means weighted by it (rows of weight 0 left out; all
    weights 0 give 0).
    """
    if sample_weight is None:
        return error.mean()
    per_sample = error.flatten(1).mean(dim=1) if error.dim() > 1 else error
    return (per_sample * sample_weight).sum() / sample_weight.sum().clamp_min(1e-12)


def reconstruction_loss(prediction: torch.Tensor, target: torch.Tensor,
                        sample_weight: torch.Tensor | None = None, distance: str = 'squared') -> torch.Tensor:
    """Return the error of (B, T, J, 3) ``prediction`` against ``target``, averaged over everything.

    ``distance``: 'squared', the mean squared error over every coordinate (metres^2), or
    'euclidean', the mean per-joint Euclidean distance (metres: MPJPE, siMLPe's L2 loss).
    ``sample_weight`` (B,) weights the per-sample means (e.g. 0 for rows without a ground truth).
    """
    if distance == 'squared':
        error = (prediction - target) ** 2
    elif distance == 'euclidean':
        error = torch.linalg.vector_norm(prediction - target, dim=-1)
    else:
        raise ValueError(f'distance must be one of {DISTANCES}, got {distance!r}')
    return weighted_mean(error, sample_weight)


def velocity_loss(prediction: torch.Tensor, target: torch.Tensor,
                  sample_weight: torch.Tensor | None = None, distance: str = 'squared') -> torch.Tensor:
    """Return the error of frame-to-frame velocities (B, T - 1, J, 3) of prediction vs target.

    Penalises jitter that a position error barely sees. ``sample_weight`` and ``distance`` as in
    reconstruction_loss.
    """
    return reconstruction_loss(prediction.diff(dim=1), target.diff(dim=1), sample_weight, distance)


def speed_loss(prediction: torch.Tensor, target: torch.Tensor,
                sample_weight: torch.Tensor | None = None, eps: float = 1e-8) -> torch.Tensor:
    """Return the squared error of each joint's mean speed over the window, prediction vs target.

    Speeds are frame-to-frame step lengths (metres per frame) of (B, T, J, 3) motion averaged over
    the window, (B, J); the error is their squared difference (metres^2 per frame^2) averaged over
    the joints. Blind to the phase of the motion, so it does not reward the slow average that the
    position and velocity errors settle on when the next second is ambiguous. ``sample_weight`` (B,)
    as in reconstruction_loss.
    """
    def mean_speed(motion):
        return ((motion.diff(dim=1) ** 2).sum(-1) + eps).sqrt().mean(dim=1)         # (B, J)

    return weighted_mean((mean_speed(prediction) - mean_speed(target)) ** 2, sample_weight)


def floor_loss(prediction: torch.Tensor, target: torch.Tensor,
               sample_weight: torch.Tensor | None = None) -> torch.Tensor:
    """Return the squared error of each frame's lowest joint height, prediction vs target (metres^2).

    (B, T, J, 3) motions, z up; per frame the minimum over the joints of z (the foot on the floor
    while walking), compared frame by frame and averaged over the frames. The position error lets an
    ambiguous future settle on the average of its feet, which floats above the floor; this term does
    not (lever M). ``sample_weight`` (B,) as in reconstruction_loss.
    """
    lowest = prediction[..., 2].amin(dim=-1), target[..., 2].amin(dim=-1)                      # (B, T)
    return weighted_mean((lowest[0] - lowest[1]) ** 2, sample_weight)


def generator_loss(fake_scores: torch.Tensor | None, seed: torch.Tensor, future: torch.Tensor,
                   skeleton: Skeleton, weights: dict, logits: torch.Tensor | None = None,
                   control: torch.Tensor | None = None, target: torch.Tensor | None = None,
                   skeleton_form: str = 'length', reference: torch.Tensor | None = None,
                   target_weight: torch.Tensor | None = None,
                   distance: str = 'squared', blend_form: str = 'pose',
                   adversarial_weight: torch.Tensor | None = None) -> tuple[torch.Tensor, dict]:
    """Return L_gen = -w_adv E[D(f)] + w_skel L_skel + w_blend L_blend + w_class L_class + w_mse MSE (eq. 8).

    Plus w_vel times the velocity MSE when ``weights['velocity']`` is set, w_speed times the
    per-joint mean-speed error (speed_loss) when ``weights['speed']`` is, and w_floor times the
    lowest-joint height error (floor_loss) when ``weights['floor']`` is.

    Terms whose weight is 0 (or whose input is None) are skipped.

    Args:
        fake_scores: (B,) critic scores of the generated motion, or None.
        seed: (B, T_s, J, 3) metres, the seed each future continues.
        future: (B, T_f, J, 3) metres, generated.
        skeleton: bone set of L_skel.
        weights: {'adversarial', 'skeleton', 'blend', 'class', 'reconstruction', 'velocity',
            'speed', 'floor'} -> float.
        logits: (B, L) frozen classifier logits of the generated motion, or None.
        control: (B, L) the requested labels.
        target: (B, T_f, J, 3) metres, the real future (for the reconstruction term), or None.
        skeleton_form: 'length' or 'vector'.
        reference: (B, 1, J, 3) metres, the skeleton-loss reference pose; default the first seed frame.
        target_weight: (B,) per-sample weights of the reconstruction term (default all 1).
        distance: 'squared' or 'euclidean' error of the reconstruction and velocity terms.
        blend_form: 'pose' (eq. 10) or 'velocity' (constant-velocity continuation), see blend_loss.
        adversarial_weight: (B,) per-sample weights of the adversarial term (default all 1; rows of
            weight 0 are left out of it).

    Returns:
        (loss, {term name: float}).

    """
    terms = {}
    if fake_scores is not None and weights.get('adversarial', 0):
        terms['adversarial'] = -weighted_mean(fake_scores, adversarial_weight)
    if weights.get('skeleton', 0):
        terms['skeleton'] = skeleton_loss(seed if reference is None else reference, future, skeleton,
                                          skeleton_form)
    if weights.get('blend', 0):
        terms['blend'] = blend_loss(seed, future, blend_form)
    if logits is not None and weights.get('class', 0):
        terms['class'] = classification_loss(logits, control)
    if target is not None and weights.get('reconstruction', 0):
        terms['reconstruction'] = reconstruction_loss(future, target, target_weight, distance)
    if target is not None and weights.get('velocity', 0):
        terms['velocity'] = velocity_loss(future, target, target_weight, distance)
    if target is not None and weights.get('speed', 0):
        terms['speed'] = speed_loss(future, target, target_weight)
    if target is not None and weights.get('floor', 0):
        terms['floor'] = floor_loss(future, target, target_weight)
    loss = sum((weights[name] * value for name, value in terms.items()), future.new_zeros(()))
    return loss, {name: value.item() for name, value in terms.items()}
