"""Every metric on hand-made motions whose answers are known."""
import math

import numpy as np
import pytest

from motion_synth_node.evaluation import metrics
from motion_synth_node.predictor import ZeroVelocityPredictor
from motion_synth_node.skeleton import Skeleton

# root -> spine -> head, root -> hip -> knee -> foot
SKELETON = Skeleton(('root', 'spine', 'head', 'hip', 'knee', 'foot'), (-1, 0, 1, 0, 3, 4))
POSE = np.array([[0, 0, 1.0], [0, 0, 1.5], [0.1, 0, 1.9], [0, 0.1, 0.95], [0.1, 0.1, 0.5], [0.1, 0.3, 0.1]])


def _walk(frames=60, fps=30.0, seed=0):
    """(1, T, J, 3): the pose swinging its limbs while walking forward."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None, None] / fps
    phase = rng.uniform(0, 2 * np.pi, size=(1, 6, 3))
    swing = 0.1 * np.sin(2 * np.pi * 1.5 * t + phase)
    swing[:, 0] = 0.0
    forward = np.zeros((frames, 1, 3))
    forward[:, 0, 0] = 1.2 * t[:, 0, 0]
    return (POSE + swing + forward)[None]


def _rotation_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_triplets_skip_bones_without_parent_bone():
    triplets = metrics.joint_angle_triplets(SKELETON)
    assert triplets.tolist() == [[0, 1, 2], [0, 3, 4], [3, 4, 5]]
    with pytest.raises(ValueError, match='no joint angles'):
        metrics.joint_angle_triplets(Skeleton(('a', 'b'), (-1, 0)))


def test_known_joint_angles():
    chain = Skeleton(('a', 'b', 'c', 'd'), (-1, 0, 1, 2))
    pose = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 3, 0.0]])  # straight, then a right angle
    np.testing.assert_allclose(np.degrees(metrics.joint_angles(pose, chain)), [0.0, 90.0], atol=1e-6)


def test_rigid_rotation_scale_and_translation_leave_joint_angles_unchanged():
    motion = _walk()
    moved = 1.7 * motion @ _rotation_z(0.8).T + np.array([3.0, -2.0, 0.5])
    tilted = motion @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]]).T  # about x as well
    np.testing.assert_allclose(metrics.joint_angles(moved, SKELETON), metrics.joint_angles(motion, SKELETON),
                               atol=1e-9)
    np.testing.assert_allclose(metrics.mean_angle_deviation(tilted, motion, SKELETON), 0.0, atol=1e-9)
    assert metrics.angle_error(moved, motion, SKELETON).max() < 1e-6
    assert metrics.mpjpe(moved, motion).min() > 100.0  # positions do see the move


def test_mean_joint_angle_curve_and_deviation():
    motion = np.repeat(POSE[None, None], 5, axis=1)
    expected = np.degrees(metrics.joint_angles(POSE, SKELETON)).mean()
    np.testing.assert_allclose(metrics.mean_joint_angle(motion, SKELETON), expected)
    straight = np.array(POSE)
    straight[2] = [0, 0, 2.0]  # head straight above the spine: that angle becomes 0
    bent_angle = np.degrees(metrics.joint_angles(POSE, SKELETON))[0]
    deviation = metrics.mean_angle_deviation(np.repeat(straight[None, None], 5, 1), motion, SKELETON)
    np.testing.assert_allclose(deviation, bent_angle / 3, rtol=1e-6)


def test_paired_deviation_sees_what_the_averaged_curve_misses():
    # a cycle seen from every phase: the averaged curve of a frozen pose matches, the paired one does not
    motion = _walk(frames=40)[0]
    windows = np.stack([np.roll(motion, -shift, axis=0)[:20] for shift in range(20)])
    frozen = np.repeat(windows[:, :1], 20, axis=1)
    averaged = metrics.mean_angle_deviation(frozen, windows, SKELETON)
    paired = metrics.paired_mean_angle_deviation(frozen, windows, SKELETON)
    assert paired.mean() > 3 * averaged.mean()
    same = metrics.paired_mean_angle_deviation(windows, windows, SKELETON)
    np.testing.assert_allclose(same, 0.0, atol=1e-9)


def test_frame_index_and_horizons():
    assert [metrics.frame_index(ms, 30) for ms in metrics.HORIZONS_MS] == [1, 4, 9, 11, 16, 29]
    assert metrics.frame_index(80, 25) == 1 and metrics.frame_index(1, 30) == 0
    picked = metrics.at_horizons(np.arange(20.0), 30)
    assert picked[80] == 1.0 and picked[560] == 16.0 and math.isnan(picked[1000])


def test_identical_motions_have_zero_mpjpe_and_offsets_are_in_mm():
    motion = _walk()
    np.testing.assert_array_equal(metrics.mpjpe(motion, motion), 0.0)
    np.testing.assert_allclose(metrics.mpjpe(motion + np.array([0.003, 0.0, 0.004]), motion), 5.0)
    with pytest.raises(ValueError, match='differ in shape'):
        metrics.mpjpe(motion, motion[:, :10])


def test_angle_error_of_a_known_bend():
    motion = np.repeat(POSE[None, None], 3, axis=1)
    bent = motion.copy()
    bent[..., 2, :] = [0, 0, 2.0]
    bent_angle = np.degrees(metrics.joint_angles(POSE, SKELETON))[0]
    np.testing.assert_allclose(metrics.angle_error(bent, motion, SKELETON), bent_angle / 3, rtol=1e-6)


def test_bone_length_error():
    motion = _walk(frames=10)
    reference = np.repeat(POSE[None], 1, axis=0)
    rigid = np.repeat(POSE[None, None], 10, axis=1) @ _rotation_z(1.0).T + 2.0
    assert metrics.bone_length_error(rigid, reference, SKELETON) == pytest.approx(0.0, abs=1e-9)
    grown = np.repeat(1.1 * POSE[None, None], 10, axis=1)
    assert metrics.bone_length_error(grown, reference, SKELETON) == pytest.approx(10.0)
    assert metrics.bone_length_error(motion, reference, SKELETON) > 1.0  # the swing stretches bones
    with pytest.raises(ValueError, match='reference_pose'):
        metrics.bone_length_error(motion, POSE, SKELETON)


def test_zero_velocity_baseline_has_no_blend_discontinuity():
    motion = _walk(frames=60)
    seed = motion[:, :30].astype(np.float32)
    predictor = ZeroVelocityPredictor(SKELETON, ['walk'], 30, 30, 30)
    future = predictor.predict(seed, np.ones((1, 1), np.float32))
    assert metrics.blend_discontinuity(seed, future, motion) == 0.0
    # the real continuation steps as far as real motion does on average: about 1
    assert metrics.blend_discontinuity(motion[:, :30], motion[:, 30:], motion) == pytest.approx(1.0, rel=0.3)
    jumped = motion[:, 30:] + np.array([0.5, 0, 0])
    assert metrics.blend_discontinuity(motion[:, :30], jumped, motion) > 10.0


def test_frozen_pose_has_zero_energy_and_uniform_motion_its_speed():
    frozen = np.repeat(POSE[None, None], 30, axis=1)
    assert metrics.motion_energy(frozen, 30) == 0.0
    sliding = frozen + (np.arange(30)[:, None, None] / 30.0) * np.array([0.6, 0.8, 0.0])  # 1 m/s
    assert metrics.motion_energy(sliding, 30) == pytest.approx(1.0)
    np.testing.assert_allclose(metrics.joint_speed(sliding, 30), 1.0)
    assert metrics.energy_ratio(frozen, sliding, 30) == 0.0
    assert metrics.energy_ratio(sliding, sliding, 30) == pytest.approx(1.0)
    with pytest.raises(ValueError, match='does not move'):
        metrics.energy_ratio(sliding, frozen, 30)


def _sines(frequency, frames=90, features=3, phase=0.0):
    t = np.arange(frames)[None, :, None] / 30.0
    return np.sin(2 * np.pi * frequency * t + phase + np.arange(features)) + 0.5


def test_npss_known_orderings():
    real = _sines(2.0)
    assert metrics.npss(real, real) == pytest.approx(0.0, abs=1e-12)
    assert metrics.npss(_sines(2.0, phase=1.3), real) < 0.05  # phase does not matter, frequency does
    near, far = metrics.npss(_sines(2.4), real), metrics.npss(_sines(6.0), real)
    frozen = np.full_like(real, 0.5)
    assert 0.0 < near < far
    # a frozen joint has all its (zero) power at frequency 0: the slowest motion there is
    assert metrics.npss(frozen, real) == pytest.approx(6.0)  # the real peak sits 6 bins above 0
    # spectra are normalised: amplitude alone does not change NPSS
    assert metrics.npss(3.0 * real, real) == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match='no power'):
        metrics.npss(real, frozen)


def test_npss_against_set_pairs_every_sequence():
    real = np.concatenate([_sines(2.0), _sines(2.0, phase=0.5)])
    assert metrics.npss_against_set(_sines(2.0), real) < 0.05
    assert metrics.npss_against_set(_sines(7.0), real) > metrics.npss_against_set(_sines(2.2), real)


def test_diversity():
    motion = _walk(frames=10)
    assert metrics.diversity(np.stack([motion, motion, motion])) == 0.0
    shifted = motion + np.array([0.0, 0.006, 0.008])  # 10 mm apart
    assert metrics.diversity(np.stack([motion, shifted])) == pytest.approx(10.0)
    # three samples: pairs at 10, 10 and 20 mm
    further = shifted + (shifted - motion)
    assert metrics.diversity(np.stack([motion, shifted, further])) == pytest.approx(40 / 3)
    with pytest.raises(ValueError, match='S >= 2'):
        metrics.diversity(motion[None])


def test_switch_latency():
    assert metrics.switch_latency(np.array([0, 0, 0, 2, 2, 1]), 2) == 4.0
    assert metrics.switch_latency(np.array([2, 0]), 2) == 1.0
    assert math.isnan(metrics.switch_latency(np.array([0, 0, 1]), 2))


def test_bad_shapes_are_named():
    with pytest.raises(ValueError, match=r'positions must be motions \(N, T, J, 3\)'):
        metrics.mean_joint_angle(POSE, SKELETON)
    with pytest.raises(ValueError, match='at least 2 frames'):
        metrics.mean_step(POSE[None, None])
