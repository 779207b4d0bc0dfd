"""pose_match on the real pybullet clips: canonical poses, exact nearest real frames, real windows."""
import time

import numpy as np
import pytest

from motion_synth_node.data import load_clips
from motion_synth_node.data.canonical import mirror
from motion_synth_node.data.timeline import resample
from motion_synth_node.pose_match import PoseBank, align_to, canonical_poses, pose_distance_mm


@pytest.fixture(scope='module')
def clips():
    return {clip.take: resample(clip, 30.0) for clip in load_clips(['pybullet'])}


@pytest.fixture(scope='module')
def bank(clips):
    return PoseBank(list(clips.values()), fps=30.0)


def _turned(frames, yaw, shift):
    cos, sin = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
    return frames @ rotation.T + np.asarray(shift)


def test_canonical_poses_remove_ground_position_and_heading_only(clips):
    walk = clips['humanoid3d_walk'].positions
    skeleton = clips['humanoid3d_walk'].skeleton
    poses = canonical_poses(walk, skeleton)
    assert poses.shape == walk.shape
    np.testing.assert_allclose(poses[:, 0, :2], 0.0, atol=1e-9)            # pelvis over the origin
    np.testing.assert_allclose(poses[:, 0, 2], walk[:, 0, 2], atol=1e-6)   # its height kept
    left, right = skeleton.heading_joints
    assert skeleton.joint_names[left] == 'left_hip' and skeleton.joint_names[right] == 'right_hip'
    across = poses[:, left] - poses[:, right]
    np.testing.assert_allclose(across[:, 0], 0.0, atol=1e-9)               # hip axis along +y
    assert np.all(across[:, 1] > 0)
    # any ground shift and turn of the world gives the same canonical poses; it is idempotent
    np.testing.assert_allclose(canonical_poses(_turned(walk, 2.1, [3.0, -1.0, 0.0]), skeleton), poses,
                               atol=1e-6)
    np.testing.assert_allclose(canonical_poses(poses, skeleton), poses, atol=1e-12)
    # heights are not normalised away: a lifted body is a different pose
    assert pose_distance_mm(canonical_poses(walk + [0, 0, 0.1], skeleton), poses).min() == pytest.approx(100)


def test_nearest_is_the_exact_mean_joint_distance(bank, clips):
    skeleton = bank.skeleton
    rng = np.random.default_rng(0)
    run = clips['humanoid3d_run'].positions
    queries = run + rng.normal(scale=0.03, size=run.shape)                  # noisy real frames
    distance, index = bank.nearest('walk', queries)
    brute = pose_distance_mm(canonical_poses(queries, skeleton)[:, None], bank.poses('walk')[None])
    np.testing.assert_allclose(distance, brute.min(axis=1), atol=1e-6)
    np.testing.assert_array_equal(index, brute.argmin(axis=1))
    # the flattened-L2 nearest is not always the mean-joint nearest: the search must not use it
    flat = np.linalg.norm((canonical_poses(queries, skeleton)[:, None] - bank.poses('walk')[None])
                          .reshape(len(queries), len(bank.poses('walk')), -1), axis=-1).argmin(axis=1)
    assert np.any(flat != index)
    # batch shape is kept
    distance, index = bank.nearest('walk', queries.reshape(5, 5, 15, 3))
    assert distance.shape == index.shape == (5, 5)


def test_real_frames_find_themselves_and_other_takes_are_near(bank, clips):
    own, index = bank.nearest('walk', _turned(clips['humanoid3d_walk'].positions, -0.7, [1.0, 2.0, 0.0]))
    assert own.max() < 1e-3
    source = bank.sources('walk')[index]
    assert {bank.clips[i].take for i in source[:, 0]} == {'humanoid3d_walk'}
    # turn_left has two takes: each take's frames lie near the other's
    other = PoseBank([clips['turn_left0']], fps=30.0)
    distance, _ = other.nearest('turn_left', clips['turn_left1'].positions)
    assert 5.0 < np.median(distance) < 60.0
    # a mirrored frame is in the bank (as in training), unless mirroring is off
    mirrored = mirror(clips['humanoid3d_punch'].positions, bank.skeleton)
    assert bank.nearest('punch', mirrored)[0].max() < 1e-3
    plain = PoseBank([clips['humanoid3d_punch']], fps=30.0, mirrored=False)
    assert plain.nearest('punch', mirrored)[0].max() > 10.0
    with pytest.raises(KeyError, match='labels: '):
        bank.nearest('moonwalk', mirrored)


def test_window_returns_the_real_motion_around_a_match(bank, clips):
    walk = clips['humanoid3d_walk']
    distance, index = bank.nearest('walk', walk.positions[10:11])
    window = bank.window('walk', int(index[0]), -29, 1)
    assert window.shape == (30, 15, 3)
    np.testing.assert_allclose(window[-1], walk.positions[10], atol=1e-6)
    # the cyclic walk continues into its previous cycle: a whole second before frame 10, moving
    assert np.linalg.norm(np.diff(window, axis=0), axis=-1).mean() > 0.005
    np.testing.assert_allclose(window[-11:], walk.positions[:11], atol=1e-6)
    after = bank.window('walk', int(index[0]), 1, 61)          # beyond the cycle's end
    steps = np.linalg.norm(np.diff(after, axis=0), axis=-1).max(axis=1)
    assert steps.max() < 1.5 * np.linalg.norm(np.diff(walk.positions, axis=0), axis=-1).max()
    # a non-cyclic clip holds its ends
    kick = clips['humanoid3d_kick']
    _, kick_index = bank.nearest('kick', kick.positions[-1:])
    tail = bank.window('kick', int(kick_index[0]), 0, 5)
    np.testing.assert_allclose(tail, np.repeat(kick.positions[-1:], 5, axis=0), atol=1e-6)
    # align_to places the window on another stream's pose
    target = _turned(walk.positions[10], 1.0, [5.0, 5.0, 0.0])
    placed = align_to(window, -1, target, bank.skeleton)
    np.testing.assert_allclose(placed[-1], target, atol=1e-5)


def test_nearest_is_fast_for_long_rollouts_of_every_label(bank):
    rng = np.random.default_rng(1)
    labels = bank.labels
    rollout = bank.poses('walk')[rng.integers(0, len(bank.poses('walk')), 1800)]   # 60 s at 30 fps
    start = time.perf_counter()
    for label in labels:
        bank.nearest(label, rollout)
    elapsed = time.perf_counter() - start
    assert len(labels) == 17
    assert elapsed < 10.0, f'{elapsed:.1f} s for 60 s x {len(labels)} labels'
