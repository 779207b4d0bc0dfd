"""seed_publisher: endless replay of a real clip, and the label schedule, over real DDS."""
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from motion_synth_node import ros_convert
from motion_synth_node.errors import MotionSynthError
from motion_synth_node.seed_publisher import ClipLoop, SeedPublisher, find_clip


@pytest.fixture(scope='module')
def walk():
    return find_clip('', 'walk')


def test_finds_the_pybullet_walk_clip_and_refuses_unknown_labels(walk):
    assert walk.label == 'walk' and walk.cyclic and walk.fps == 30.0
    assert walk.source.endswith('humanoid3d_walk.txt')
    with pytest.raises(MotionSynthError, match='no pybullet clip labelled .moonwalk.; labels: .*walk'):
        find_clip('', 'moonwalk')


def test_a_cyclic_clip_walks_on_without_jumping_back(walk):
    loop = ClipLoop(walk)
    frames = np.stack([loop.next() for _ in range(4 * walk.num_frames)])     # four cycles
    np.testing.assert_allclose(frames[:walk.num_frames], walk.positions, atol=1e-5)
    steps = np.linalg.norm(np.diff(frames[:, 0, :2], axis=0), axis=-1)       # root step per frame
    first_cycle = steps[:walk.num_frames - 1]
    assert steps.max() < 3 * first_cycle.max() + 1e-3, 'a jump at a cycle boundary'
    travelled = np.linalg.norm(frames[-1, 0, :2] - frames[0, 0, :2])
    one_cycle = np.linalg.norm(walk.positions[-1, 0, :2] - walk.positions[0, 0, :2])
    assert travelled > 3.0 * one_cycle                                        # keeps walking
    bones = walk.skeleton.bone_lengths(frames)
    np.testing.assert_allclose(bones, bones[:1].repeat(len(bones), 0), atol=1e-4)   # rigid moves only


def test_a_non_looping_clip_ends(walk):
    loop = ClipLoop(walk, loop=False)
    for _ in range(walk.num_frames):
        loop.next()
    assert not loop.finished
    last = loop.next()
    assert loop.finished
    np.testing.assert_allclose(last, walk.positions[-1])


def test_publishes_the_clip_at_its_rate_and_labels_on_schedule(walk):
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        publisher = SeedPublisher(context=context, parameter_overrides=[
            Parameter('publish_joint_states', value=True),
            Parameter('control_labels', value=['run', 'jump']),
            Parameter('control_period_s', value=0.5)])
        listener = rclpy.create_node('seed_listener', context=context)
        poses, joints, labels = [], [], []
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)   # a sensor-style subscriber
        listener.create_subscription(PoseArray, 'seed/pose_array',
                                     lambda m: poses.append((time.monotonic(), m)), qos)
        listener.create_subscription(JointState, 'seed/joint_states', joints.append, qos)
        listener.create_subscription(String, 'control_label',
                                     lambda m: labels.append((time.monotonic(), m.data)), 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(publisher)
        executor.add_node(listener)
        deadline = time.monotonic() + 10.0
        while not poses and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        start = time.monotonic()
        while time.monotonic() < start + 1.6:
            executor.spin_once(timeout_sec=0.01)
        recent = [m for t, m in poses if t >= start]
        assert 0.8 * 30 * 1.6 <= len(recent) <= 1.2 * 30 * 1.6 + 2
        first = ros_convert.pose_array_to_positions(poses[0][1], walk.skeleton.num_joints)
        np.testing.assert_allclose(first, walk.positions[0], atol=1e-5)
        assert poses[0][1].header.frame_id == 'world'
        stamps = [ros_convert.time_to_seconds(m.header.stamp) for _, m in poses]
        assert np.all(np.diff(stamps) > 0)
        assert list(joints[0].name) == ros_convert.joint_state_names(walk.skeleton)
        assert [label for _, label in labels[:3]] == ['run', 'jump', 'run']
        periods = np.diff([at for at, _ in labels[:3]])                   # control_period_s apart
        assert np.all(np.abs(periods - 0.5) < 0.15), periods
        executor.shutdown()
        publisher.destroy_node()
        listener.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_a_different_rate_resamples_the_clip_keeping_its_speed(walk):
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        publisher = SeedPublisher(context=context, parameter_overrides=[Parameter('fps', value=60.0)])
        assert publisher.clip.fps == 60.0
        assert publisher.clip.num_frames == pytest.approx(2 * walk.num_frames, abs=2)
        duration = (publisher.clip.num_frames - 1) / publisher.clip.fps
        assert duration == pytest.approx((walk.num_frames - 1) / walk.fps, abs=0.02)
        publisher.destroy_node()
    finally:
        rclpy.shutdown(context=context)
