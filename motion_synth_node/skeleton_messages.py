"""Skeleton <-> message rules (ROS-free): the one place for the wire conventions of DESIGN.md.

- PoseArray: ``poses[i].position`` is joint i in the skeleton's joint order,
  metres (REP-103), orientation identity.
- JointState / JointTrajectory: names ``<joint>/x``, ``<joint>/y``,
  ``<joint>/z`` (any order on input, joint order then x, y, z on output);
  positions in metres.

Reading works on anything with the message attributes (duck typing): rclpy
messages, rosbags' deserialised dataclasses, test doubles. Building takes a
:class:`MessageTypes` set of constructors, so the same rules make rclpy
messages (``ros_convert.ROS_TYPES``) and rosbags messages
(``bag.storage.bag_message_types``). Every reader raises :class:`MessageError`
(a ValueError with a ``reason`` key for counters) with a message fit for a log line.
"""
from __future__ import annotations

import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

AXES = ('x', 'y', 'z')
MAX_JOINTS = 1000          # anything larger is an absurd message, refused before conversion
SEPARATOR = '/'

POSE_ARRAY = 'geometry_msgs/msg/PoseArray'
JOINT_STATE = 'sensor_msgs/msg/JointState'
JOINT_TRAJECTORY = 'trajectory_msgs/msg/JointTrajectory'
STRING = 'std_msgs/msg/String'
FLOAT32_MULTI_ARRAY = 'std_msgs/msg/Float32MultiArray'
SKELETON_TYPES = (POSE_ARRAY, JOINT_STATE)


class MessageError(ValueError):
    """A message that does not hold a skeleton by the wire conventions; ``reason`` is a short key."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


# -- names -------------------------------------------------------------------------------------------
def coordinate_names(joint_names: Sequence[str]) -> list[str]:
    """Return the 3J names ``<joint>/x|y|z`` in joint order."""
    return [f'{joint}{SEPARATOR}{axis}' for joint in joint_names for axis in AXES]


def joint_state_names(skeleton) -> list[str]:
    """Return the 3J JointState names of a Skeleton (``<joint>/x|y|z`` in joint order)."""
    return coordinate_names(skeleton.joint_names)


def split_coordinate_name(name: str, separators: str = SEPARATOR) -> tuple[str, int] | None:
    """Return (joint, axis index 0..2) of ``<joint>/x|y|z``, or None if ``name`` is not one.

    ``separators``: accepted separators, tried in order (CSV columns also take ``_``).
    """
    for separator in separators:
        joint, found, axis = name.rpartition(separator)
        if found and joint and axis.lower() in AXES:
            return joint, AXES.index(axis.lower())
    return None


def joint_names_of(names: Sequence[str]) -> list[str]:
    """Return the joints of coordinate names (first appearance order); MessageError unless complete.

    Each joint needs exactly its x, y and z; duplicates or other names are refused.
    """
    names = list(names)
    if len(set(names)) != len(names):
        raise MessageError('joint_names', 'JointState has duplicate names')
    joints: dict[str, set[int]] = {}
    for name in names:
        parsed = split_coordinate_name(name)
        if parsed is None:
            raise MessageError('joint_names', f'JointState name {name!r} is not <joint>/x|y|z')
        joints.setdefault(parsed[0], set()).add(parsed[1])
    partial = [joint for joint, axes in joints.items() if len(axes) != 3]
    if partial:
        raise MessageError('joint_names', f'JointState lacks coordinates of joints {partial[:5]}')
    return list(joints)


# -- time --------------------------------------------------------------------------------------------
def stamp_to_seconds(stamp) -> float:
    """Return a builtin_interfaces Time or Duration (``sec``, ``nanosec``) as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_is_set(stamp) -> bool:
    """Whether a header stamp was filled in (publishers that leave it zero get the receive time)."""
    return stamp.sec != 0 or stamp.nanosec != 0


def _split_ns(seconds: float) -> tuple[int, int]:
    nanoseconds = int(round(seconds * 1e9))
    return nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000


# -- reading -----------------------------------------------------------------------------------------
def _finite(positions: np.ndarray, kind: str) -> np.ndarray:
    if not np.all(np.isfinite(positions)):
        raise MessageError('not_finite', f'{kind} contains NaN or Inf')
    return positions


def check_pose_count(count: int, num_joints: int | None):
    """MessageError unless ``count`` poses make a skeleton of ``num_joints`` joints (None: any count)."""
    if count == 0:
        raise MessageError('empty', 'PoseArray is empty')
    if count > MAX_JOINTS:
        raise MessageError('joint_count', f'PoseArray has {count} poses: absurd size')
    if num_joints is not None and count != num_joints:
        raise MessageError('joint_count',
                           f'PoseArray has {count} poses; the model expects {num_joints} joints')


def check_joint_state_size(count: int):
    """MessageError for a JointState of ``count`` names that no skeleton has (checkable before decoding)."""
    if count > 3 * MAX_JOINTS:
        raise MessageError('joint_names', f'JointState has {count} names: absurd size')


def pose_array_to_positions(message, num_joints: int | None, finite: bool = False) -> np.ndarray:
    """Return (J, 3) float64 joint positions of a PoseArray; MessageError on a wrong joint count.

    ``num_joints`` None takes any count. ``finite``: also refuse NaN/Inf (the node
    leaves that to its seed buffer, which counts it apart).
    """
    check_pose_count(len(message.poses), num_joints)
    positions = np.array([(pose.position.x, pose.position.y, pose.position.z) for pose in message.poses],
                         dtype=np.float64)
    return _finite(positions, 'PoseArray') if finite else positions


def joint_state_to_positions(message, skeleton, finite: bool = False) -> np.ndarray:
    """Return (J, 3) positions of a JointState named ``<joint>/x|y|z``, in any name order.

    ``skeleton``: a Skeleton or a list of joint names. MessageError for missing,
    unknown or duplicate names, a length mismatch (or NaN/Inf with ``finite``).
    """
    positions = named_positions(list(message.name), message.position, skeleton)
    return _finite(positions, 'JointState') if finite else positions


def named_positions(names: list[str], values, skeleton) -> np.ndarray:
    """Return (J, 3) positions from coordinate ``names`` (``<joint>/x|y|z``, any order) and their ``values``.

    The JointState rules, for decoders that have names and values already:
    MessageError for missing, unknown or duplicate names or a length mismatch.
    """
    joint_names = list(getattr(skeleton, 'joint_names', skeleton))
    values = np.asarray(values, dtype=np.float64)
    if not names:
        raise MessageError('empty', 'JointState is empty')
    check_joint_state_size(len(names))
    if len(values) != len(names):
        raise MessageError('joint_names', f'JointState has {len(names)} names but {len(values)} positions')
    if len(set(names)) != len(names):
        raise MessageError('joint_names', 'JointState has duplicate names')
    expected = coordinate_names(joint_names)
    unknown = sorted(set(names) - set(expected))
    if unknown:
        shown = ', '.join(unknown[:5]) + (' ...' if len(unknown) > 5 else '')
        raise MessageError('joint_names', f'JointState has unknown names ({shown}); expected <joint>/x|y|z '
                                          f'for joints {", ".join(joint_names)}')
    if len(names) != len(expected):
        present = set(names)
        missing = [name for name in expected if name not in present]
        shown = ', '.join(missing[:5]) + (' ...' if len(missing) > 5 else '')
        raise MessageError('joint_names',
                           f'JointState lacks {len(missing)} of {len(expected)} names ({shown})')
    if names == expected:
        ordered = values
    else:
        lookup = dict(zip(names, range(len(names)), strict=True))
        ordered = values[[lookup[name] for name in expected]]
    return ordered.reshape(len(joint_names), 3)


def trajectory_to_frames(message, skeleton) -> np.ndarray:
    """Return (H, J, 3) positions of a JointTrajectory named ``<joint>/x|y|z``, in joint order."""
    joint_names = list(getattr(skeleton, 'joint_names', skeleton))
    expected = coordinate_names(joint_names)
    names = list(message.joint_names)
    if len(set(names)) != len(names) or sorted(names) != sorted(expected):
        raise MessageError('joint_names', 'JointTrajectory joint names do not match the skeleton')
    if not message.points:
        raise MessageError('empty', 'JointTrajectory has no points')
    lookup = dict(zip(names, range(len(names)), strict=True))
    order = [lookup[name] for name in expected]
    rows = [np.asarray(point.positions, dtype=np.float64) for point in message.points]
    if any(len(row) != len(names) for row in rows):
        raise MessageError('joint_names', f'JointTrajectory points must have {len(names)} positions each')
    return np.stack(rows)[:, order].reshape(len(rows), len(joint_names), 3)


def trajectory_offsets(message) -> np.ndarray:
    """Return (H,) ``time_from_start`` of each JointTrajectory point in seconds."""
    return np.array([stamp_to_seconds(point.time_from_start) for point in message.points], dtype=np.float64)


def skeleton_positions(message, msgtype: str, skeleton, finite: bool = True) -> np.ndarray:
    """Return (J, 3) positions of a PoseArray or JointState message (``msgtype`` its ROS 2 type name)."""
    if msgtype == POSE_ARRAY:
        return pose_array_to_positions(message, len(getattr(skeleton, 'joint_names', skeleton)), finite)
    if msgtype == JOINT_STATE:
        return joint_state_to_positions(message, skeleton, finite)
    raise MessageError('type', f'{msgtype} does not carry a skeleton (PoseArray or JointState)')


# -- building ----------------------------------------------------------------------------------------
def _array_d(values) -> array.array:
    return array.array('d', np.ascontiguousarray(values, dtype=np.float64).tobytes())


@dataclass(frozen=True)
class MessageTypes:
    """The message constructors one ROS binding provides (rclpy classes, rosbags dataclasses, ...).

    Every constructor is called with all of its fields as keywords (rosbags' have
    no defaults). ``float_array`` turns a float64 vector into what the binding
    takes for ``float64[]`` (rclpy: array.array('d'), rosbags: numpy).
    """

    time: Callable
    duration: Callable
    header: Callable
    point: Callable
    quaternion: Callable
    pose: Callable
    pose_array: Callable
    joint_state: Callable
    joint_trajectory: Callable
    joint_trajectory_point: Callable
    float_array: Callable = _array_d

    @classmethod
    def from_lookup(cls, lookup: Callable[[str], Callable], float_array: Callable = _array_d) -> MessageTypes:
        """Build the set from ``lookup('geometry_msgs/msg/PoseArray')`` -> constructor."""
        return cls(time=lookup('builtin_interfaces/msg/Time'),
                   duration=lookup('builtin_interfaces/msg/Duration'),
                   header=lookup('std_msgs/msg/Header'), point=lookup('geometry_msgs/msg/Point'),
                   quaternion=lookup('geometry_msgs/msg/Quaternion'), pose=lookup('geometry_msgs/msg/Pose'),
                   pose_array=lookup(POSE_ARRAY), joint_state=lookup(JOINT_STATE),
                   joint_trajectory=lookup(JOINT_TRAJECTORY),
                   joint_trajectory_point=lookup('trajectory_msgs/msg/JointTrajectoryPoint'),
                   float_array=float_array)


def seconds_to_time(types: MessageTypes, seconds: float):
    """Return a builtin_interfaces/Time for ``seconds`` >= 0."""
    sec, nanosec = _split_ns(seconds)
    return types.time(sec=sec, nanosec=nanosec)


def seconds_to_duration(types: MessageTypes, seconds: float):
    """Return a builtin_interfaces/Duration for ``seconds`` >= 0."""
    sec, nanosec = _split_ns(seconds)
    return types.duration(sec=sec, nanosec=nanosec)


def build_pose_array(types: MessageTypes, positions: np.ndarray, stamp, frame_id: str):
    """Return a PoseArray of (J, 3) positions (identity orientations); ``stamp`` a Time of ``types``."""
    poses = [types.pose(position=types.point(x=float(x), y=float(y), z=float(z)),
                        orientation=types.quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
             for x, y, z in np.asarray(positions, dtype=np.float64)]
    return types.pose_array(header=types.header(stamp=stamp, frame_id=frame_id), poses=poses)


def build_joint_state(types: MessageTypes, positions: np.ndarray, names: list[str], stamp, frame_id: str):
    """Return a JointState of (J, 3) positions with ``names`` from :func:`joint_state_names`."""
    empty = types.float_array(np.zeros(0))
    return types.joint_state(header=types.header(stamp=stamp, frame_id=frame_id), name=list(names),
                             position=types.float_array(np.asarray(positions, np.float64).reshape(-1)),
                             velocity=empty, effort=types.float_array(np.zeros(0)))


def horizon_positions_velocities(frames: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (H, 3J) positions and (H, 3J) velocities (m/s, finite differences) of (H, J, 3) frames."""
    frames = np.asarray(frames, dtype=np.float64).reshape(len(frames), -1)     # (H, 3J)
    velocities = np.gradient(frames, 1.0 / fps, axis=0) if len(frames) > 1 else np.zeros_like(frames)
    return frames, velocities


def build_trajectory(types: MessageTypes, frames: np.ndarray, names: list[str], fps: float, stamp,
                     frame_id: str):
    """Return the horizon (H, J, 3) as a JointTrajectory starting at ``stamp``.

    Point k has ``time_from_start`` = k / fps, positions of frame k and
    velocities (m/s) by finite differences.
    """
    frames, velocities = horizon_positions_velocities(frames, fps)
    points = [types.joint_trajectory_point(positions=types.float_array(frame),
                                           velocities=types.float_array(velocity),
                                           accelerations=types.float_array(np.zeros(0)),
                                           effort=types.float_array(np.zeros(0)),
                                           time_from_start=seconds_to_duration(types, index / fps))
              for index, (frame, velocity) in enumerate(zip(frames, velocities, strict=True))]
    return types.joint_trajectory(header=types.header(stamp=stamp, frame_id=frame_id),
                                  joint_names=list(names), points=points)
