"""The rclpy side of the skeleton <-> message rules, plus RViz markers.

The rules themselves (joint naming ``<joint>/x|y|z``, order, units,
validation) live in :mod:`motion_synth_node.skeleton_messages` (ROS-free,
also used on rosbags' messages); this module binds them to the rclpy message
classes (:data:`ROS_TYPES`) under the names the node and the seed publisher
use. MarkerArray: joint spheres, bone line list and a label text, stable
namespace and ids so RViz updates them in place.
"""
from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from motion_synth_node import skeleton_messages
from motion_synth_node.skeleton import Skeleton
from motion_synth_node.skeleton_messages import (  # noqa: F401 - the readers, under their historic names here
    AXES,
    MAX_JOINTS,
    check_joint_state_size,
    check_pose_count,
    horizon_positions_velocities,
    joint_state_names,
    joint_state_to_positions,
    named_positions,
    pose_array_to_positions,
    stamp_is_set,
    trajectory_to_frames,
)
from motion_synth_node.skeleton_messages import stamp_to_seconds as time_to_seconds  # noqa: F401

ROS_TYPES = skeleton_messages.MessageTypes(
    time=Time, duration=Duration, header=Header, point=Point, quaternion=Quaternion, pose=Pose,
    pose_array=PoseArray, joint_state=JointState, joint_trajectory=JointTrajectory,
    joint_trajectory_point=JointTrajectoryPoint)

# Marker ids inside a stream's namespace (stable: RViz replaces markers in place).
JOINTS_ID, BONES_ID, LABEL_ID = 0, 1, 2
LEFT_COLOR = ColorRGBA(r=0.2, g=0.5, b=1.0, a=1.0)
RIGHT_COLOR = ColorRGBA(r=1.0, g=0.35, b=0.2, a=1.0)
CENTER_COLOR = ColorRGBA(r=0.9, g=0.9, b=0.9, a=1.0)
BONE_COLOR = ColorRGBA(r=0.2, g=0.9, b=0.4, a=1.0)


def seconds_to_time(seconds: float) -> Time:
    """Return a builtin_interfaces/Time for ``seconds`` >= 0."""
    return skeleton_messages.seconds_to_time(ROS_TYPES, seconds)


def seconds_to_duration(seconds: float) -> Duration:
    """Return a builtin_interfaces/Duration for ``seconds`` >= 0."""
    return skeleton_messages.seconds_to_duration(ROS_TYPES, seconds)


def positions_to_pose_array(positions: np.ndarray, stamp: Time, frame_id: str) -> PoseArray:
    """Return a PoseArray of (J, 3) positions (identity orientations)."""
    return skeleton_messages.build_pose_array(ROS_TYPES, positions, stamp, frame_id)


def positions_to_joint_state(positions: np.ndarray, names: list[str], stamp: Time,
                             frame_id: str) -> JointState:
    """Return a JointState of (J, 3) positions with ``names`` from :func:`joint_state_names`."""
    return skeleton_messages.build_joint_state(ROS_TYPES, positions, names, stamp, frame_id)


def horizon_to_trajectory(frames: np.ndarray, names: list[str], fps: float, stamp: Time,
                          frame_id: str) -> JointTrajectory:
    """Return the horizon (H, J, 3) as a JointTrajectory starting at ``stamp`` (see skeleton_messages)."""
    return skeleton_messages.build_trajectory(ROS_TYPES, frames, names, fps, stamp, frame_id)


# -- MarkerArray -------------------------------------------------------------------------------------
def joint_colors(skeleton: Skeleton) -> list[ColorRGBA]:
    """Return a colour per joint: left (first of each mirror pair) blue, right orange, others grey."""
    left = {pair[0] for pair in skeleton.mirror_pairs}
    right = {pair[1] for pair in skeleton.mirror_pairs}
    return [LEFT_COLOR if i in left else RIGHT_COLOR if i in right else CENTER_COLOR
            for i in range(skeleton.num_joints)]


def skeleton_markers(positions: np.ndarray, skeleton: Skeleton, stamp: Time, frame_id: str,
                     namespace: str = 'motion_synth', text: str = '', joint_diameter: float = 0.06,
                     bone_width: float = 0.025, colors: list[ColorRGBA] | None = None) -> MarkerArray:
    """Return joint spheres (id 0), bones (id 1) and a text above the head (id 2) for (J, 3) positions.

    ``colors``: :func:`joint_colors` of ``skeleton``, if the caller keeps them (computed otherwise).
    """
    positions = np.asarray(positions, dtype=np.float64)
    header = Header(stamp=stamp, frame_id=frame_id)
    points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in positions]
    colors = joint_colors(skeleton) if colors is None else colors

    joints = Marker(header=header, ns=namespace, id=JOINTS_ID, type=Marker.SPHERE_LIST, action=Marker.ADD)
    joints.pose.orientation.w = 1.0
    joints.scale.x = joints.scale.y = joints.scale.z = joint_diameter
    joints.color = CENTER_COLOR
    joints.points, joints.colors = points, colors

    bones = Marker(header=header, ns=namespace, id=BONES_ID, type=Marker.LINE_LIST, action=Marker.ADD)
    bones.pose.orientation.w = 1.0
    bones.scale.x = bone_width
    bones.color = BONE_COLOR
    bones.points = [points[index] for bone in skeleton.bones for index in bone]

    label = Marker(header=header, ns=namespace, id=LABEL_ID, type=Marker.TEXT_VIEW_FACING,
                   action=Marker.ADD, text=text or ' ')
    top = positions[int(np.argmax(positions[:, 2]))]
    label.pose.position = Point(x=float(top[0]), y=float(top[1]), z=float(top[2]) + 0.25)
    label.pose.orientation.w = 1.0
    label.scale.z = 0.15
    label.color = CENTER_COLOR
    return MarkerArray(markers=[joints, bones, label])

