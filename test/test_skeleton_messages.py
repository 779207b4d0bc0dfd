"""One set of skeleton <-> message rules for rclpy messages and rosbags' messages alike."""
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from motion_synth_node import ros_convert
from motion_synth_node import skeleton_messages as sm
from motion_synth_node.bag.storage import bag_message_types, typestore
from motion_synth_node.skeleton import Skeleton

SKELETON = Skeleton(['root', 'spine', 'head', 'left_hip', 'right_hip'], [-1, 0, 1, 0, 0],
                    mirror_pairs=[(3, 4)], heading_joints=(3, 4))
POSITIONS = np.arange(15, dtype=np.float64).reshape(5, 3) / 10.0
BINDINGS = {'rclpy': ros_convert.ROS_TYPES, 'rosbags': bag_message_types()}


@pytest.mark.parametrize('binding', BINDINGS)
def test_the_same_rules_build_and_read_both_bindings(binding):
    types = BINDINGS[binding]
    stamp = sm.seconds_to_time(types, 3.5)
    names = sm.joint_state_names(SKELETON)
    poses = sm.build_pose_array(types, POSITIONS, stamp, 'w')
    np.testing.assert_allclose(sm.pose_array_to_positions(poses, 5), POSITIONS)
    state = sm.build_joint_state(types, POSITIONS, names, stamp, 'w')
    np.testing.assert_allclose(sm.joint_state_to_positions(state, SKELETON), POSITIONS)
    horizon = np.stack([POSITIONS + k for k in range(4)])
    trajectory = sm.build_trajectory(types, horizon, names, 30.0, stamp, 'w')
    np.testing.assert_allclose(sm.trajectory_to_frames(trajectory, SKELETON), horizon)
    np.testing.assert_allclose(sm.trajectory_offsets(trajectory), np.arange(4) / 30.0, atol=1e-9)
    assert sm.stamp_to_seconds(state.header.stamp) == 3.5


def test_a_bag_message_is_the_same_message_on_the_wire():
    """CDR of a rosbags-built JointState/JointTrajectory deserialises in rclpy to the rclpy-built one."""
    names = sm.joint_state_names(SKELETON)
    for msgtype, kind, build in ((sm.JOINT_STATE, JointState, sm.build_joint_state),
                                 (sm.JOINT_TRAJECTORY, JointTrajectory, None)):
        if build is None:
            frames = np.stack([POSITIONS, POSITIONS * 2])
            bag_message = sm.build_trajectory(bag_message_types(), frames, names, 30.0,
                                              sm.seconds_to_time(bag_message_types(), 1.0), 'w')
            ros_message = ros_convert.horizon_to_trajectory(frames, names, 30.0,
                                                            ros_convert.seconds_to_time(1.0), 'w')
        else:
            bag_message = build(bag_message_types(), POSITIONS, names,
                                sm.seconds_to_time(bag_message_types(), 1.0), 'w')
            ros_message = ros_convert.positions_to_joint_state(POSITIONS, names,
                                                               ros_convert.seconds_to_time(1.0), 'w')
        raw = bytes(typestore().serialize_cdr(bag_message, msgtype))
        assert deserialize_message(raw, kind) == ros_message


@pytest.mark.parametrize('binding', BINDINGS)
@pytest.mark.parametrize(('mutate', 'reason', 'match'), [
    (lambda n, p: (n[:-1] + [n[0]], p), 'joint_names', 'duplicate'),
    (lambda n, p: (n[:-3], p[:-3]), 'joint_names', 'lacks 3 of 15'),
    (lambda n, p: (n[:-1] + ['tail/z'], p), 'joint_names', r'unknown names \(tail/z\)'),
    (lambda n, p: (n, p[:-1]), 'joint_names', '15 names but 14 positions'),
    (lambda n, p: ([], []), 'empty', 'empty'),
])
def test_bad_joint_states_are_refused_with_a_reason(binding, mutate, reason, match):
    types = BINDINGS[binding]
    names, values = mutate(sm.joint_state_names(SKELETON), POSITIONS.reshape(-1))
    message = types.joint_state(header=types.header(stamp=sm.seconds_to_time(types, 0.0), frame_id=''),
                                name=names, position=types.float_array(values),
                                velocity=types.float_array([]), effort=types.float_array([]))
    with pytest.raises(sm.MessageError, match=match) as error:
        sm.joint_state_to_positions(message, SKELETON)
    assert error.value.reason == reason


def test_nan_is_refused_only_when_asked_and_sizes_are_checked():
    types = bag_message_types()
    bad = POSITIONS.copy()
    bad[2, 1] = np.nan
    message = sm.build_pose_array(types, bad, sm.seconds_to_time(types, 0.0), 'w')
    assert np.isnan(sm.pose_array_to_positions(message, 5)).any()          # the node's seed buffer counts it
    with pytest.raises(sm.MessageError, match='NaN') as error:
        sm.skeleton_positions(message, sm.POSE_ARRAY, SKELETON)
    assert error.value.reason == 'not_finite'
    with pytest.raises(sm.MessageError, match='4 poses; the model expects 5'):
        sm.pose_array_to_positions(sm.build_pose_array(types, POSITIONS[:4], message.header.stamp, 'w'), 5)
    with pytest.raises(sm.MessageError, match='absurd'):
        huge = sm.build_pose_array(types, np.zeros((1001, 3)), message.header.stamp, 'w')
        sm.pose_array_to_positions(huge, None)


def test_coordinate_names_parse_back_to_joints():
    names = sm.coordinate_names(['a', 'b/c'])
    assert names == ['a/x', 'a/y', 'a/z', 'b/c/x', 'b/c/y', 'b/c/z']
    assert sm.joint_names_of(names) == ['a', 'b/c']
    assert sm.split_coordinate_name('l_hip_Y', separators='_') == ('l_hip', 1)
    assert sm.split_coordinate_name('pelvis.x') is None
    with pytest.raises(sm.MessageError, match='duplicate'):
        sm.joint_names_of(names + ['a/x'])
    with pytest.raises(sm.MessageError, match="lacks coordinates of joints \\['a'\\]"):
        sm.joint_names_of(names[1:])
