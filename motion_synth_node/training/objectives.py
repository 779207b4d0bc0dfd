"""One module per training stage: its forward returns the stage's loss, its parameters are its own network's.

Wrapping a stage (not a bare network) in DistributedDataParallel means one
forward per backward even though a rollout calls the generator k times and
the gradient penalty differentiates the critic twice; networks of the other
stages are held outside the module (not registered), frozen while it runs.
"""
from __future__ import annotations

import contextlib

import torch
from torch import nn

from motion_synth_node.losses import classification_loss, critic_loss, generator_loss
from motion_synth_node.training.rollout import best_of, rollout


@contextlib.contextmanager
def frozen(*networks):
    """Within the block, no parameter of ``networks`` requires grad (no gradient can reach them)."""
    networks = [net for net in networks if net is not None]
    saved = [[p.requires_grad for p in net.parameters()] for net in networks]
    for net in networks:
        net.requires_grad_(False)
    try:
        yield
    finally:
        for net, flags in zip(networks, saved, strict=True):
            for parameter, flag in zip(net.parameters(), flags, strict=True):
                parameter.requires_grad_(flag)


class CriticObjective(nn.Module):
    """WGAN-GP critic loss on real vs generated (seed + future) motions, normalised (B, T, J, 3)."""

    def __init__(self, critic: nn.Module, gp_weight: float):
        super().__init__()
        self.critic = critic
        self.gp_weight = gp_weight

    def forward(self, real: torch.Tensor, fake: torch.Tensor, control: torch.Tensor):
        """Return (loss, stats) for real/fake motions (B, T_s + T_f, J, 3) and control (B, L)."""
        def score(motion):  # real, fake and interpolates arrive as one (3B, ...) batch
            return self.critic(motion, control.repeat(motion.shape[0] // control.shape[0], 1))

        return critic_loss(score, real, fake, self.gp_weight)


class ClassifierObjective(nn.Module):
    """Cross-entropy of the classifier on REAL future windows only (normalised (B, T_f, J, 3))."""

    def __init__(self, classifier: nn.Module):
        super().__init__()
        self.classifier = classifier

    def forward(self, future: torch.Tensor, control: torch.Tensor):
        """Return (loss, {'classifier', 'classifier_accuracy'})."""
        logits = self.classifier(future)
        loss = classification_loss(logits, control)
        accuracy = (logits.argmax(1) == control.argmax(1)).float().mean()
        return loss, {'classifier': loss.item(), 'classifier_accuracy': accuracy.item()}


class GeneratorObjective(nn.Module):
    """Generator loss (eq. 8 + reconstruction) over a k-window autoregressive rollout.

    ``critic`` and ``classifier`` (may be None) are kept out of the module's
    parameters and frozen during the forward; only the forecaster learns.
    """

    def __init__(self, network: nn.Module, critic, classifier, normalizer, skeleton, seed_frames: int,
                 future_frames: int, skeleton_form: str = 'length', distance: str = 'squared',
                 blend_form: str = 'pose', critic_long: bool = False, variety_samples: int = 1):
        super().__init__()
        self.network = network
        self._others = (critic, classifier)          # a tuple: not registered as submodules
        self.normalizer = normalizer
        self.skeleton = skeleton
        self.seed_frames = seed_frames
        self.future_frames = future_frames
        self.skeleton_form = skeleton_form
        self.distance = distance
        self.blend_form = blend_form
        self.critic_long = critic_long      # score the whole rollout (seed + k futures) in one go
        self.variety_samples = variety_samples      # rollouts per row, the best of them kept (best_of)

    def forward(self, windows: torch.Tensor, control: torch.Tensor, weights: dict, num_windows: int,
                detach: bool = False, swap_fraction: float = 0.0, seed_noise_m: float = 0.0,
                skip_adversarial: torch.Tensor | None = None):
        """Return (loss, terms, rollout) for data windows (B, T_s + k T_f, J, 3) metres and control (B, L).

        ``swap_fraction`` of the rows (when the critic or classifier is in use) get another,
        random label: they have no ground truth (no reconstruction term) and learn the
        requested action from the critic and the classifier alone, so the label cannot be
        ignored in favour of the seed. ``seed_noise_m`` > 0 moves every joint of each row's
        first seed by a random offset (N(0, seed_noise_m^2) per axis, the same in every seed
        frame; global torch RNG) while the targets stay real: the network learns to bring a
        pose that is off back to real motion, as its own long rollouts need. ``skip_adversarial`` (B,)
        bool: rows left out of the adversarial term (every window of the row), e.g. those whose seed
        the trainer made (drift, recovery), which the critic never sees among its real motions.
        """
        critic, classifier = self._others
        use_critic = critic is not None and weights.get('adversarial', 0) > 0
        use_classifier = classifier is not None and weights.get('class', 0) > 0
        target_weight = row_weight = None
        if swap_fraction > 0 and (use_critic or use_classifier):
            control, swapped = swap_labels(control, swap_fraction)
            row_weight = (~swapped).to(windows.dtype)                  # (B,) 0: no ground truth
            target_weight = row_weight.repeat(num_windows)
        with frozen(critic, classifier):
            offset = None
            if seed_noise_m > 0:
                offset = torch.randn(windows.shape[0], 1, *windows.shape[2:], device=windows.device,
                                     dtype=windows.dtype) * seed_noise_m
            samples = self.variety_samples          # rows repeated sample-major, each with its own noise
            repeated = windows.repeat(samples, 1, 1, 1), control.repeat(samples, 1)
            roll = rollout(self.network, *repeated, self.normalizer, self.skeleton, self.seed_frames,
                           self.future_frames, num_windows, detach,
                           seed_offset=None if offset is None else offset.repeat(samples, 1, 1, 1))
            if samples > 1:
                roll = best_of(roll, samples, num_windows, row_weight)
            seed_n = self.normalizer.normalize(roll.seed)
            future_n = self.normalizer.normalize(roll.future)
            if not use_critic:
                scores = None
            elif self.critic_long:
                long = long_motion(roll)
                scores = critic(self.normalizer.normalize(long), control)
            else:
                scores = critic(torch.cat([seed_n, future_n], 1), roll.control)
            logits = classifier(future_n) if use_classifier else None
            adversarial_weight = None
            if skip_adversarial is not None:       # one score per row (long critic) or per row and window
                adversarial_weight = (~skip_adversarial).to(windows.dtype)
                if not self.critic_long:
                    adversarial_weight = adversarial_weight.repeat(num_windows)
            # the skeleton loss compares every window with the real first seed frame of the data window
            loss, terms = generator_loss(scores, roll.seed, roll.future, self.skeleton, weights,
                                         logits=logits, control=roll.control, target=roll.target,
                                         skeleton_form=self.skeleton_form, reference=roll.reference,
                                         target_weight=target_weight, distance=self.distance,
                                         blend_form=self.blend_form, adversarial_weight=adversarial_weight)
        return loss, terms, roll


def long_motion(roll) -> torch.Tensor:
    """Return the first seed the rollout began from and every generated window (B, T_s + k T_f, J, 3).

    In the data window's frame; the seed as the generator saw it (a noisy seed's offset included), so
    the critic sees no jump that the generator could not avoid.
    """
    return torch.cat([roll.start, roll.generated], 1)


def swap_labels(control: torch.Tensor, fraction: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Give a random ``fraction`` of the rows of one-hot ``control`` (B, L) another random label.

    Returns (new control (B, L), swapped (B,) bool). Uses the global torch RNG.
    """
    batch, labels = control.shape
    swapped = torch.rand(batch, device=control.device) < fraction
    if labels < 2:
        return control, torch.zeros_like(swapped)
    shift = torch.randint(1, labels, (batch,), device=control.device)
    new = (control.argmax(dim=1) + shift) % labels
    swapped_control = torch.nn.functional.one_hot(new, labels).to(control.dtype)
    return torch.where(swapped[:, None], swapped_control, control), swapped
