"""ROS message <-> array conversion for skeletons (the wire conventions of DESIGN.md).

- PoseArray: ``poses[i].position`` is joint i, orientation identity.
- JointState / JointTrajectory: names ``<joint>/x``, ``<joint>/y``, ``<joint>/z``.
- MarkerArray: joint spheres, bone line list and a label text, stable
  namespace and ids so RViz updates them in place.

Every ``*_to_positions`` raises ValueError with a message fit for a log line.
No model code here.
"""
from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, PoseArray
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from motion_synth_node.skeleton import Skeleton

AXES = ('x', 'y', 'z')
MAX_JOINTS = 1000   # anything larger is an absurd message, refused before conversion

# Marker ids inside a stream's namespace (stable: RViz replaces markers in place).
JOINTS_ID, BONES_ID, LABEL_ID = 0, 1, 2
LEFT_COLOR = ColorRGBA(r=0.2, g=0.5, b=1.0, a=1.0)
RIGHT_COLOR = ColorRGBA(r=1.0, g=0.35, b=0.2, a=1.0)
CENTER_COLOR = ColorRGBA(r=0.9, g=0.9, b=0.9, a=1.0)
BONE_COLOR = ColorRGBA(r=0.2, g=0.9, b=0.4, a=1.0)


def seconds_to_time(seconds: float) -> Time:
    """Return a builtin_interfaces/Time for ``seconds`` >= 0."""
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def time_to_seconds(stamp: Time) -> float:
    """Return a builtin_interfaces/Time as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_to_duration(seconds: float) -> Duration:
    """Return a builtin_interfaces/Duration for ``seconds`` >= 0."""
    nanoseconds = int(round(seconds * 1e9))
    return Duration(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def joint_state_names(skeleton: Skeleton) -> list[str]:
    """Return the 3J names ``<joint>/x|y|z`` in joint order."""
    return [f'{joint}/{axis}' for joint in skeleton.joint_names for axis in AXES]


# -- PoseArray ---------------------------------------------------------------------------------------
def check_pose_count(count: int, num_joints: int):
    """ValueError unless a PoseArray of ``count`` poses is a skeleton of ``num_joints`` joints."""
    if count == 0:
        raise ValueError('PoseArray is empty')
    if count != num_joints:
        raise ValueError(f'PoseArray has {count} poses; the model expects {num_joints} joints')


def pose_array_to_positions(message: PoseArray, num_joints: int) -> np.ndarray:
    """Return (J, 3) float64 joint positions of a PoseArray; ValueError on a wrong joint count."""
    check_pose_count(len(message.poses), num_joints)
    return np.array([(pose.position.x, pose.position.y, pose.position.z) for pose in message.poses],
                    dtype=np.float64)


def positions_to_pose_array(positions: np.ndarray, stamp: Time, frame_id: str) -> PoseArray:
    """Return a PoseArray of (J, 3) positions (identity orientations)."""
    message = PoseArray(header=Header(stamp=stamp, frame_id=frame_id))
    message.poses = [Pose(position=Point(x=float(x), y=float(y), z=float(z)))
                     for x, y, z in np.asarray(positions, dtype=np.float64)]
    return message


# -- JointState --------------------------------------------------------------------------------------
def joint_state_to_positions(message: JointState, skeleton: Skeleton) -> np.ndarray:
    """Return (J, 3) positions of a JointState named ``<joint>/x|y|z``, in any name order.

    ValueError for missing, unknown or duplicate names, or a length mismatch.
    """
    return named_positions(list(message.name), list(message.position), skeleton)


def check_joint_state_size(count: int):
    """ValueError for a JointState of ``count`` names that no skeleton has (checked before decoding)."""
    if count > 3 * MAX_JOINTS:
        raise ValueError(f'JointState has {count} names: absurd size')


def named_positions(names: list[str], values, skeleton: Skeleton) -> np.ndarray:
    """Return (J, 3) positions from ``names`` ``<joint>/x|y|z`` and their ``values``, in any order.

    The JointState rules: ValueError for missing, unknown or duplicate names or a length mismatch.
    """
    if not names:
        raise ValueError('JointState is empty')
    check_joint_state_size(len(names))
    if len(values) != len(names):
        raise ValueError(f'JointState has {len(names)} names but {len(values)} positions')
    if len(set(names)) != len(names):
        raise ValueError('JointState has duplicate names')
    expected = joint_state_names(skeleton)
    unknown = sorted(set(names) - set(expected))
    if unknown:
        shown = ', '.join(unknown[:5]) + (' ...' if len(unknown) > 5 else '')
        raise ValueError(f'JointState has unknown names ({shown}); expected <joint>/x|y|z for joints '
                         f'{", ".join(skeleton.joint_names)}')
    missing = [name for name in expected if name not in set(names)]
    if missing:
        shown = ', '.join(missing[:5]) + (' ...' if len(missing) > 5 else '')
        raise ValueError(f'JointState lacks {len(missing)} of {len(expected)} names ({shown})')
    lookup = dict(zip(names, values, strict=True))
    return np.array([lookup[name] for name in expected], dtype=np.float64).reshape(skeleton.num_joints, 3)


def positions_to_joint_state(positions: np.ndarray, names: list[str], stamp: Time,
                             frame_id: str) -> JointState:
    """Return a JointState of (J, 3) positions with ``names`` from :func:`joint_state_names`."""
    message = JointState(header=Header(stamp=stamp, frame_id=frame_id), name=list(names))
    message.position = np.asarray(positions, dtype=np.float64).reshape(-1).tolist()
    return message


# -- JointTrajectory ---------------------------------------------------------------------------------
def horizon_to_trajectory(frames: np.ndarray, names: list[str], fps: float, stamp: Time,
                          frame_id: str) -> JointTrajectory:
    """Return the horizon (H, J, 3) as a JointTrajectory starting at ``stamp``.

    Point k has ``time_from_start`` = k / fps, positions of frame k and
    velocities (m/s) by finite differences.
    """
    frames, velocities = horizon_positions_velocities(frames, fps)
    message = JointTrajectory(header=Header(stamp=stamp, frame_id=frame_id), joint_names=list(names))
    message.points = [
        JointTrajectoryPoint(positions=frame.tolist(), velocities=velocity.tolist(),
                             time_from_start=seconds_to_duration(index / fps))
        for index, (frame, velocity) in enumerate(zip(frames, velocities, strict=True))]
    return message


def horizon_positions_velocities(frames: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (H, 3J) positions and (H, 3J) velocities (m/s, finite differences) of (H, J, 3) frames."""
    frames = np.asarray(frames, dtype=np.float64).reshape(len(frames), -1)     # (H, 3J)
    velocities = np.gradient(frames, 1.0 / fps, axis=0) if len(frames) > 1 else np.zeros_like(frames)
    return frames, velocities


def trajectory_to_frames(message: JointTrajectory, skeleton: Skeleton) -> np.ndarray:
    """Return (H, J, 3) positions of a JointTrajectory named ``<joint>/x|y|z``, in joint order."""
    expected = joint_state_names(skeleton)
    names = list(message.joint_names)
    if sorted(names) != sorted(expected):
        raise ValueError('JointTrajectory joint names do not match the skeleton')
    order = [names.index(name) for name in expected]
    data = np.array([list(point.positions) for point in message.points], dtype=np.float64)
    return data[:, order].reshape(len(message.points), skeleton.num_joints, 3)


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


def stamp_is_set(stamp: Time) -> bool:
    """Whether a header stamp was filled in (publishers that leave it zero get the receive time)."""
    return stamp.sec != 0 or stamp.nanosec != 0
