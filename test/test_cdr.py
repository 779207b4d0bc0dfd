"""The CDR codec against rclpy's own serialization (real messages, both directions)."""
import numpy as np
import pytest
from geometry_msgs.msg import PoseArray
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from motion_synth_node import cdr, ros_convert
from motion_synth_node.skeleton import Skeleton

SKELETON = Skeleton(['root', 'spine', 'head', 'left_hip', 'right_hip'], [-1, 0, 1, 0, 0],
                    mirror_pairs=[(3, 4)], heading_joints=(3, 4))
J = SKELETON.num_joints
NAMES = ros_convert.joint_state_names(SKELETON)
STAMP = ros_convert.seconds_to_time(12.25)


def frame(seed=0):
    return np.random.default_rng(seed).normal(size=(J, 3))


@pytest.mark.parametrize('frame_id', ['', 'w', 'world', 'a_longer_frame'])
def test_pose_array_decodes_as_rclpy_serialized_it(frame_id):
    positions = frame()
    data = serialize_message(ros_convert.positions_to_pose_array(positions, STAMP, frame_id))
    (sec, nanosec, decoded_frame), decoded = cdr.decode_pose_array(data, J)
    assert (sec, nanosec, decoded_frame) == (12, 250_000_000, frame_id)
    np.testing.assert_array_equal(decoded, positions)


def test_joint_state_decodes_in_any_name_order_with_ros_convert_rules():
    positions = frame(1)
    order = np.random.default_rng(0).permutation(len(NAMES))
    message = JointState(name=[NAMES[i] for i in order], position=positions.reshape(-1)[order].tolist())
    message.header.frame_id = 'world'
    header, decoded = cdr.decode_joint_state(serialize_message(message), SKELETON)
    assert header[2] == 'world'
    np.testing.assert_array_equal(decoded, positions)
    for bad, reason in [(JointState(name=NAMES[:-3], position=[0.0] * (len(NAMES) - 3)), 'lacks'),
                        (JointState(name=NAMES, position=[0.0]), 'positions'),
                        (JointState(name=['x'] * 4000, position=[0.0] * 4000), 'absurd'),
                        (JointState(), 'empty')]:
        with pytest.raises(ValueError, match=reason):
            cdr.decode_joint_state(serialize_message(bad), SKELETON)


def test_hostile_payloads_are_value_errors_never_crashes():
    good = serialize_message(ros_convert.positions_to_pose_array(frame(), STAMP, 'world'))
    with pytest.raises(ValueError, match='empty'):
        cdr.decode_pose_array(serialize_message(PoseArray()), J)
    with pytest.raises(ValueError, match='poses'):
        short = ros_convert.positions_to_pose_array(frame()[:3], STAMP, 'w')
        cdr.decode_pose_array(serialize_message(short), J)
    for cut in (0, 3, 10, 30, len(good) - 1):
        with pytest.raises(ValueError):
            cdr.decode_pose_array(good[:cut], J)
    with pytest.raises(ValueError, match='encapsulation'):
        cdr.decode_pose_array(b'\x00\x07' + good[2:], J)
    lying = bytearray(good)
    lying[12:16] = (2**31).to_bytes(4, 'little')              # frame_id length far beyond the payload
    with pytest.raises(ValueError):
        cdr.decode_pose_array(bytes(lying), J)
    rng = np.random.default_rng(3)
    for _ in range(200):                                      # random bytes: ValueError or a clean decode
        size = int(rng.integers(0, 2000))
        noise = bytes([0, 1, 0, 0]) + rng.integers(0, 256, size).astype(np.uint8).tobytes()
        try:
            cdr.decode_joint_state(noise, SKELETON)
        except ValueError:
            pass


def test_encoders_write_what_rclpy_reads():
    positions = frame(2)
    pose_array = deserialize_message(cdr.PoseArrayEncoder(J, 'world').encode(12, 250_000_000, positions),
                                      PoseArray)
    assert pose_array.header.frame_id == 'world' and pose_array.header.stamp == STAMP
    np.testing.assert_array_equal(ros_convert.pose_array_to_positions(pose_array, J), positions)
    assert all(pose.orientation.w == 1.0 for pose in pose_array.poses)
    encoder = cdr.JointStateEncoder(NAMES, 'world')
    encoder.encode(1, 2, frame(5))                            # reused: the second frame overwrites the first
    joint_state = deserialize_message(encoder.encode(12, 250_000_000, positions), JointState)
    assert list(joint_state.name) == NAMES and joint_state.header.stamp == STAMP
    np.testing.assert_array_equal(ros_convert.joint_state_to_positions(joint_state, SKELETON), positions)
    assert not joint_state.velocity and not joint_state.effort


def test_the_trajectory_encoder_writes_what_horizon_to_trajectory_builds():
    from trajectory_msgs.msg import JointTrajectory

    encoder = cdr.JointTrajectoryEncoder(NAMES, 'world', 30.0)
    for points, seed in ((7, 4), (1, 5), (30, 6), (7, 7)):     # horizon lengths change; a template is reused
        frames = np.random.default_rng(seed).normal(size=(points, J, 3))
        expected = ros_convert.horizon_to_trajectory(frames, NAMES, 30.0, STAMP, 'world')
        data = encoder.encode(12, 250_000_000, frames)
        assert deserialize_message(data, JointTrajectory) == expected
