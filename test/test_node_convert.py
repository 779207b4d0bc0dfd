"""ros_convert: PoseArray / JointState / JointTrajectory / MarkerArray <-> arrays."""
import numpy as np
import pytest
from geometry_msgs.msg import Point, Pose, PoseArray
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker

from motion_synth_node import ros_convert
from motion_synth_node.skeleton import Skeleton

SKELETON = Skeleton(['root', 'spine', 'head', 'left_hip', 'right_hip'], [-1, 0, 1, 0, 0],
                    mirror_pairs=[(3, 4)], heading_joints=(3, 4))
POSITIONS = np.arange(15, dtype=np.float64).reshape(5, 3) / 10.0


def test_time_round_trip():
    stamp = ros_convert.seconds_to_time(12.25)
    assert (stamp.sec, stamp.nanosec) == (12, 250_000_000)
    assert ros_convert.time_to_seconds(stamp) == pytest.approx(12.25)
    assert ros_convert.stamp_is_set(stamp)
    assert not ros_convert.stamp_is_set(ros_convert.seconds_to_time(0.0))
    duration = ros_convert.seconds_to_duration(1.5)
    assert (duration.sec, duration.nanosec) == (1, 500_000_000)


def test_pose_array_round_trip():
    message = ros_convert.positions_to_pose_array(POSITIONS, ros_convert.seconds_to_time(1.0), 'world')
    assert message.header.frame_id == 'world'
    assert len(message.poses) == 5 and message.poses[0].orientation.w == 1.0
    np.testing.assert_allclose(ros_convert.pose_array_to_positions(message, 5), POSITIONS)


def test_pose_array_with_wrong_joint_count_or_empty_is_refused():
    message = PoseArray(poses=[Pose(position=Point(x=1.0)) for _ in range(4)])
    with pytest.raises(ValueError, match='4 poses; the model expects 5'):
        ros_convert.pose_array_to_positions(message, 5)
    with pytest.raises(ValueError, match='empty'):
        ros_convert.pose_array_to_positions(PoseArray(), 5)


def test_joint_state_names_and_round_trip():
    names = ros_convert.joint_state_names(SKELETON)
    assert names[:4] == ['root/x', 'root/y', 'root/z', 'spine/x'] and len(names) == 15
    message = ros_convert.positions_to_joint_state(POSITIONS, names, ros_convert.seconds_to_time(2.0), 'map')
    np.testing.assert_allclose(ros_convert.joint_state_to_positions(message, SKELETON), POSITIONS)


def test_joint_state_accepts_any_name_order():
    names = ros_convert.joint_state_names(SKELETON)
    order = np.random.default_rng(0).permutation(len(names))
    message = JointState(name=[names[i] for i in order], position=POSITIONS.reshape(-1)[order].tolist())
    np.testing.assert_allclose(ros_convert.joint_state_to_positions(message, SKELETON), POSITIONS)


@pytest.mark.parametrize(('mutate', 'match'), [
    (lambda n, p: (n[:-3], p[:-3]), 'lacks 3 of 15'),
    (lambda n, p: (n[:-1] + ['tail/z'], p), 'unknown names \\(tail/z\\)'),
    (lambda n, p: (n, p[:-1]), '15 names but 14 positions'),
    (lambda n, p: (n[:-1] + [n[0]], p), 'duplicate'),
    (lambda n, p: ([], []), 'empty'),
])
def test_joint_state_with_bad_names_is_refused(mutate, match):
    names, values = mutate(ros_convert.joint_state_names(SKELETON), POSITIONS.reshape(-1).tolist())
    with pytest.raises(ValueError, match=match):
        ros_convert.joint_state_to_positions(JointState(name=names, position=values), SKELETON)


def test_trajectory_has_one_point_per_frame_with_time_and_velocity():
    frames = np.stack([POSITIONS + [0.1 * k, 0, 0] for k in range(30)])        # 3 m/s along x at 30 fps
    names = ros_convert.joint_state_names(SKELETON)
    stamp = ros_convert.seconds_to_time(5.0)
    message = ros_convert.horizon_to_trajectory(frames, names, 30.0, stamp, 'world')
    assert message.joint_names == names and len(message.points) == 30
    assert message.header.frame_id == 'world'
    last = message.points[-1].time_from_start
    assert ros_convert.time_to_seconds(last) == pytest.approx(29 / 30)
    assert message.points[3].velocities[0] == pytest.approx(3.0)
    assert message.points[3].velocities[1] == pytest.approx(0.0)
    np.testing.assert_allclose(ros_convert.trajectory_to_frames(message, SKELETON), frames)


def test_markers_are_spheres_bones_and_a_label_with_stable_ids():
    markers = ros_convert.skeleton_markers(POSITIONS, SKELETON, ros_convert.seconds_to_time(1.0), 'world',
                                           text='walk').markers
    assert [(m.ns, m.id) for m in markers] == [('motion_synth', 0), ('motion_synth', 1), ('motion_synth', 2)]
    joints, bones, label = markers
    assert joints.type == Marker.SPHERE_LIST and len(joints.points) == 5 and len(joints.colors) == 5
    assert joints.colors[3] != joints.colors[4]                   # left and right told apart
    assert bones.type == Marker.LINE_LIST and len(bones.points) == 2 * len(SKELETON.bones)
    assert (bones.points[0].x, bones.points[1].x) == (POSITIONS[0, 0], POSITIONS[1, 0])
    assert label.type == Marker.TEXT_VIEW_FACING and label.text == 'walk'
    assert label.pose.position.z > POSITIONS[:, 2].max()
    assert all(m.header.frame_id == 'world' and m.action == Marker.ADD for m in markers)
    assert all(m.pose.orientation.w == 1.0 for m in markers)
