"""Motion quality metrics on joint positions (ROS-free, numpy only).

Every function takes positions in metres, shaped ``(..., T, J, 3)`` (T frames,
J joints in the skeleton's order) and returns plain numbers or arrays. The
formulas are repeated in ``docs/evaluation.md``. Notation: x_t^j is joint j at
frame t of real motion, z_t^j of generated motion, fps the frame rate.
"""
from __future__ import annotations

import itertools

import numpy as np

from motion_synth_node.skeleton import Skeleton

# Horizons (milliseconds after the last seed frame) at which short-term errors are reported.
HORIZONS_MS = (80, 160, 320, 400, 560, 1000)
_EPS = 1e-9


def joint_angle_triplets(skeleton: Skeleton) -> np.ndarray:
    """Return (A, 3) joint index triplets (grandparent, parent, child), one per angle.

    A bone (parent, child) has an angle when its parent joint has a parent too,
    i.e. when there is a parent bone (grandparent, parent) to measure against.
    """
    triplets = [(skeleton.parents[parent], parent, child)
                for parent, child in skeleton.bones if skeleton.parents[parent] >= 0]
    if not triplets:
        raise ValueError('the skeleton has no bone with a parent bone, so it has no joint angles')
    return np.array(triplets, dtype=np.int64)


def joint_angles(positions: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Return joint angles (..., A) in radians of positions (..., J, 3).

    theta = arccos(<b, b_parent> / (|b| |b_parent|)) with b = x^child - x^parent
    and b_parent = x^parent - x^grandparent: the angle between each bone and its
    parent bone, so invariant to translation, rotation and uniform scale.
    0 means the bone continues its parent bone straight on.
    """
    positions = np.asarray(positions, dtype=np.float64)
    triplets = joint_angle_triplets(skeleton)
    bone = positions[..., triplets[:, 2], :] - positions[..., triplets[:, 1], :]
    parent_bone = positions[..., triplets[:, 1], :] - positions[..., triplets[:, 0], :]
    norms = np.linalg.norm(bone, axis=-1) * np.linalg.norm(parent_bone, axis=-1)
    cosine = np.sum(bone * parent_bone, axis=-1) / np.maximum(norms, _EPS)
    return np.arccos(np.clip(cosine, -1.0, 1.0))


def mean_joint_angle(positions: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Return the mean joint angle per frame (T,) in degrees of motions (N, T, J, 3).

    a_t = mean over motions n and angles k of theta_{n,t,k}: the curve of the
    paper's Fig. 2.
    """
    positions = _motions(positions, 'positions')
    return np.degrees(joint_angles(positions, skeleton).mean(axis=(0, 2)))


def mean_angle_deviation(generated: np.ndarray, truth: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Return |a_t(generated) - a_t(truth)| per frame (T,) in degrees; inputs (N, T, J, 3).

    The absolute deviation of the Fig. 2 curve from ground truth.
    """
    generated, truth = _same_shape(generated, truth)
    return np.abs(mean_joint_angle(generated, skeleton) - mean_joint_angle(truth, skeleton))


def paired_mean_angle_deviation(generated: np.ndarray, truth: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Return mean over motions of |mean-angle(z_n,t) - mean-angle(x_n,t)| per frame (T,) in degrees.

    Like :func:`mean_angle_deviation` but each generated motion is compared
    with its own ground truth before averaging, so a model cannot score well
    by matching only the average over many phases of a cycle (which even a
    frozen pose does when windows start at every phase).
    """
    generated, truth = _same_shape(generated, truth)
    generated_mean = joint_angles(generated, skeleton).mean(axis=2)  # (N, T)
    truth_mean = joint_angles(truth, skeleton).mean(axis=2)
    return np.degrees(np.abs(generated_mean - truth_mean).mean(axis=0))


def frame_index(ms: float, fps: float) -> int:
    """Return the index into a generated future of the frame ``ms`` milliseconds after the seed.

    The future's frame i lies (i + 1) / fps after the last seed frame, so the
    index is max(round(ms * fps / 1000), 1) - 1 (at 30 fps: 80 ms -> 1, 1000 ms -> 29).
    """
    return max(int(round(ms * fps / 1000.0)), 1) - 1


def angle_error(generated: np.ndarray, truth: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Return the mean absolute joint-angle error per frame (T,) in degrees; inputs (N, T, J, 3).

    e_t = mean over n and k of |theta_{n,t,k}(z) - theta_{n,t,k}(x)|.
    """
    generated, truth = _same_shape(generated, truth)
    difference = np.abs(joint_angles(generated, skeleton) - joint_angles(truth, skeleton))
    return np.degrees(difference.mean(axis=(0, 2)))


def mpjpe(generated: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Return the mean per-joint position error per frame (T,) in millimetres; inputs (N, T, J, 3).

    MPJPE_t = 1000 * mean over n and j of |z_{n,t}^j - x_{n,t}^j| (positions in
    the common frame they are given in, global trajectory included).
    """
    generated, truth = _same_shape(generated, truth)
    return 1000.0 * np.linalg.norm(generated - truth, axis=-1).mean(axis=(0, 2))


def at_horizons(per_frame: np.ndarray, fps: float, horizons_ms=HORIZONS_MS) -> dict[int, float]:
    """Pick a per-frame curve (T,) at each horizon in ms; NaN where the curve is too short."""
    per_frame = np.asarray(per_frame, dtype=np.float64)
    picked = {}
    for ms in horizons_ms:
        index = frame_index(ms, fps)
        picked[int(ms)] = float(per_frame[index]) if index < len(per_frame) else float('nan')
    return picked


def bone_length_error(generated: np.ndarray, reference_pose: np.ndarray, skeleton: Skeleton) -> float:
    """Return the mean relative bone-length error in percent.

    100 * mean over n, t and bones s of | |z_{n,t}^s| - |x_{n,0}^s| | / |x_{n,0}^s|,
    with generated motions (N, T, J, 3) and reference_pose (N, J, 3) the pose
    whose bone lengths are right (the first seed frame).
    """
    generated = _motions(generated, 'generated')
    reference_pose = np.asarray(reference_pose, dtype=np.float64)
    if reference_pose.shape != (generated.shape[0], *generated.shape[2:]):
        raise ValueError(f'reference_pose must be {(generated.shape[0], *generated.shape[2:])}, '
                         f'got {reference_pose.shape}')
    reference = skeleton.bone_lengths(reference_pose)[:, None]  # (N, 1, B)
    lengths = skeleton.bone_lengths(generated)  # (N, T, B)
    return float(100.0 * np.mean(np.abs(lengths - reference) / np.maximum(reference, _EPS)))


def mean_step(positions: np.ndarray) -> float:
    """Return the mean frame-to-frame joint displacement in metres of motions (N, T, J, 3).

    d = mean over n, t and j of |x_{n,t+1}^j - x_{n,t}^j|.
    """
    positions = _motions(positions, 'positions')
    if positions.shape[1] < 2:
        raise ValueError('a frame-to-frame displacement needs at least 2 frames')
    return float(np.linalg.norm(np.diff(positions, axis=1), axis=-1).mean())


def blend_discontinuity(seed: np.ndarray, generated: np.ndarray, real: np.ndarray) -> float:
    """Return the seed -> generation jump relative to real motion's frame-to-frame step.

    jump = mean over n and j of |z_{n,0}^j - x_{n,T_s-1}^j| (first generated frame
    against last seed frame), divided by mean_step(real). Real motion continued
    at its own pace scores about 1, a frozen continuation 0, a jump far above 1
    is a visible discontinuity. Seed (N, T_s, J, 3), generated (N, T_f, J, 3),
    real (N', T, J, 3) real motion to take the typical step from.
    """
    seed, generated = _motions(seed, 'seed'), _motions(generated, 'generated')
    if seed.shape[0] != generated.shape[0] or seed.shape[2:] != generated.shape[2:]:
        raise ValueError(f'seed {seed.shape} and generated {generated.shape} do not match')
    jump = float(np.linalg.norm(generated[:, 0] - seed[:, -1], axis=-1).mean())
    return jump / max(mean_step(real), _EPS)


def joint_speed(positions: np.ndarray, fps: float) -> np.ndarray:
    """Return the mean joint speed per frame step (..., T - 1) in m/s of positions (..., T, J, 3).

    v_t = fps * mean over j of |x_{t+1}^j - x_t^j|.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim < 3 or positions.shape[-1] != 3 or positions.shape[-3] < 2:
        raise ValueError(f'positions must be (..., T >= 2, J, 3), got {positions.shape}')
    return fps * np.linalg.norm(np.diff(positions, axis=-3), axis=-1).mean(axis=-1)


def motion_energy(positions: np.ndarray, fps: float) -> float:
    """Return the motion energy E in m/s: the mean joint speed over all motions and frames.

    E = mean over t of v_t (see :func:`joint_speed`); a frozen pose has E = 0.
    """
    return float(joint_speed(positions, fps).mean())


def energy_ratio(generated: np.ndarray, real: np.ndarray, fps: float) -> float:
    """Return E(generated) / E(real): 1 moves as much as real motion, 0 is a collapse to a still pose."""
    real_energy = motion_energy(real, fps)
    if real_energy <= _EPS:
        raise ValueError('the real motion does not move (energy 0): no energy ratio')
    return motion_energy(generated, fps) / real_energy


def normalised_power_spectra(signals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (spectra (N, K, F) summing to 1 over K, power (N, F)) of signals (N, T, F).

    Each feature's mean is removed first (the DC term would otherwise dominate
    joint angles, which never average to zero); K = T // 2 + 1 frequencies of
    the one-sided power spectrum |rfft|^2. A feature without power (a frozen
    joint) gets all its mass at frequency 0.
    """
    signals = np.asarray(signals, dtype=np.float64)
    if signals.ndim != 3 or signals.shape[1] < 2:
        raise ValueError(f'signals must be (N, T >= 2, F), got {signals.shape}')
    centred = signals - signals.mean(axis=1, keepdims=True)
    power_spectrum = np.abs(np.fft.rfft(centred, axis=1)) ** 2  # (N, K, F)
    power = power_spectrum.sum(axis=1)  # (N, F)
    spectra = power_spectrum / np.maximum(power[:, None], _EPS)
    silent = power <= _EPS
    spectra[:, 0][silent] = 1.0
    return spectra, power


def npss(generated: np.ndarray, truth: np.ndarray) -> float:
    """Return the normalised power spectrum similarity (Gopalakrishnan et al. 2019); lower is better.

    For each pair n and feature f, p = |rfft|^2 normalised to sum 1, the earth
    mover's distance between the two spectra is the L1 distance of their
    cumulative sums, EMD_{n,f} = sum_k |cumsum(p^z)_k - cumsum(p^x)_k|, and
    NPSS = sum_{n,f} w_{n,f} EMD_{n,f} with w_{n,f} = P^x_{n,f} / sum_{n,f} P^x_{n,f}
    the share of ground-truth power of that feature. Inputs (N, T, F) paired.
    """
    generated, truth = np.asarray(generated), np.asarray(truth)
    if generated.shape != truth.shape:
        raise ValueError(f'generated {generated.shape} and truth {truth.shape} differ in shape')
    spectra_generated, _ = normalised_power_spectra(generated)
    spectra_truth, power_truth = normalised_power_spectra(truth)
    total = power_truth.sum()
    if total <= _EPS:
        raise ValueError('the ground truth has no power (it does not move): NPSS is undefined')
    emd = np.abs(np.cumsum(spectra_generated, axis=1) - np.cumsum(spectra_truth, axis=1)).sum(axis=1)
    return float(np.sum(power_truth / total * emd))


def npss_against_set(generated: np.ndarray, real: np.ndarray) -> float:
    """Return NPSS of every generated sequence (N, T, F) paired with every real one (M, T, F).

    For long generations there is no frame-aligned ground truth; comparing each
    against all real motions of its label measures whether its frequency
    content is that of the action.
    """
    generated, real = np.asarray(generated), np.asarray(real)
    if generated.shape[1:] != real.shape[1:]:
        raise ValueError(f'generated {generated.shape} and real {real.shape} differ in (T, F)')
    pairs_generated = np.repeat(generated, len(real), axis=0)
    pairs_real = np.tile(real, (len(generated), 1, 1))
    return npss(pairs_generated, pairs_real)


def diversity(samples: np.ndarray) -> float:
    """Return the mean pairwise distance in mm between S samples (S, N, T, J, 3) of the same inputs.

    D = 1000 * mean over pairs s < s', n, t and j of |z_{s,n,t}^j - z_{s',n,t}^j|;
    a deterministic model scores 0.
    """
    samples = np.asarray(samples, dtype=np.float64)
    if samples.ndim != 5 or samples.shape[0] < 2:
        raise ValueError(f'samples must be (S >= 2, N, T, J, 3), got {samples.shape}')
    distances = [np.linalg.norm(samples[a] - samples[b], axis=-1).mean()
                 for a, b in itertools.combinations(range(samples.shape[0]), 2)]
    return float(1000.0 * np.mean(distances))


def switch_latency(predicted_labels: np.ndarray, target: int) -> float:
    """Return the frames after a label switch until a recogniser first reports ``target``.

    predicted_labels (T,) holds the recogniser's label for the window ending at
    each frame after the switch (frame 0 = first frame generated under the new
    label); the latency is the first t with predicted_labels[t] == target, plus 1
    (frames generated so far), or NaN if the label never shows.
    """
    predicted_labels = np.asarray(predicted_labels)
    hits = np.flatnonzero(predicted_labels == target)
    return float(hits[0] + 1) if hits.size else float('nan')


def _motions(positions, name: str) -> np.ndarray:
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 4 or positions.shape[-1] != 3:
        raise ValueError(f'{name} must be motions (N, T, J, 3), got {positions.shape}')
    return positions


def _same_shape(generated, truth) -> tuple[np.ndarray, np.ndarray]:
    generated, truth = _motions(generated, 'generated'), _motions(truth, 'truth')
    if generated.shape != truth.shape:
        raise ValueError(f'generated {generated.shape} and truth {truth.shape} differ in shape')
    return generated, truth
