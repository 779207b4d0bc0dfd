"""numpy codec of the skeleton messages' serialized CDR payload (no rclpy; no Python object per pose).

The node subscribes its seeds raw (serialized bytes, ``raw=True``) so that a
message is size-checked before anything is decoded and a 2 MB PoseArray costs a
bounds check, not 37,000 Python objects. Decoders read the XCDR1 payload
(encapsulation CDR_LE or CDR_BE, the one Fast DDS and Cyclone DDS use for ROS
messages) of geometry_msgs/PoseArray and sensor_msgs/JointState and apply the
joint rules of :mod:`motion_synth_node.skeleton_messages`. Any malformed payload
(truncated, lengths out of bounds, another encapsulation) is a CdrError (a ValueError).

Encoders keep one serialized message per output (preallocated: header,
frame_id, names and orientations written once) and only overwrite the stamp and
the positions per frame; ``Publisher.publish`` takes the bytes as they are.
"""
from __future__ import annotations

import struct

import numpy as np

from motion_synth_node import skeleton_messages
from motion_synth_node.skeleton import Skeleton

HEADER_BYTES = 4                                   # encapsulation id (2 bytes) + options (2 bytes)
ENDIANNESS = {b'\x00\x00': '>', b'\x00\x01': '<'}  # CDR_BE, CDR_LE (XCDR1: 8-byte alignment of float64)
MAX_FRAME_ID_BYTES = 256                           # longer frame ids are refused unread
POSE_DOUBLES = 7                                   # position x, y, z + orientation x, y, z, w


class CdrError(ValueError):
    """A payload that is not a well-formed serialized message of the expected type."""


class CdrReader:
    """Sequential reader of one XCDR1 payload; alignment counts from the end of the encapsulation."""

    def __init__(self, data: bytes):
        if len(data) < HEADER_BYTES:
            raise CdrError(f'serialized message of {len(data)} bytes has no CDR header')
        endian = ENDIANNESS.get(bytes(data[:2]))
        if endian is None:
            raise CdrError(f'unsupported CDR encapsulation 0x{bytes(data[:2]).hex()} (expected XCDR1)')
        self.data = data
        self.endian = endian
        self.offset = HEADER_BYTES

    def _align(self, size: int):
        self.offset = HEADER_BYTES + -(-(self.offset - HEADER_BYTES) // size) * size

    def _need(self, size: int):
        if size < 0 or self.offset + size > len(self.data):
            raise CdrError(f'truncated message: {size} bytes needed at offset {self.offset}, '
                             f'{len(self.data)} in all')

    def uint32(self) -> int:
        """Read an (aligned) uint32."""
        self._align(4)
        self._need(4)
        (value,) = struct.unpack_from(self.endian + 'I', self.data, self.offset)
        self.offset += 4
        return value

    def string(self, max_bytes: int) -> str:
        """Read a CDR string (length with its NUL, then bytes); ValueError if longer than ``max_bytes``."""
        length = self.uint32()
        if length > max_bytes + 1:
            raise CdrError(f'string of {length - 1} bytes is longer than {max_bytes}')
        self._need(length)
        raw = bytes(self.data[self.offset:self.offset + max(length - 1, 0)])
        self.offset += length
        return raw.decode('utf-8', errors='replace')

    def float64s(self, count: int) -> np.ndarray:
        """Read ``count`` float64 as a read-only view of the payload."""
        if count:
            self._align(8)
        self._need(8 * count)
        values = np.frombuffer(self.data, dtype=self.endian + 'f8', count=count, offset=self.offset)
        self.offset += 8 * count
        return values

    def header(self) -> tuple[int, int, str]:
        """Read a std_msgs/Header: (sec, nanosec, frame_id)."""
        self._align(4)
        self._need(8)
        sec, nanosec = struct.unpack_from(self.endian + 'iI', self.data, self.offset)
        self.offset += 8
        return sec, nanosec, self.string(MAX_FRAME_ID_BYTES)


def decode_pose_array(data: bytes, num_joints: int) -> tuple[tuple[int, int, str], np.ndarray]:
    """Return ((sec, nanosec, frame_id), (J, 3) float64 positions) of a serialized PoseArray.

    The pose count is checked (skeleton_messages' rule) before any pose is read.
    """
    reader = CdrReader(data)
    header = reader.header()
    count = reader.uint32()
    skeleton_messages.check_pose_count(count, num_joints)
    poses = reader.float64s(POSE_DOUBLES * count).reshape(count, POSE_DOUBLES)
    return header, poses[:, :3].astype(np.float64)


def decode_joint_state(data: bytes, skeleton: Skeleton) -> tuple[tuple[int, int, str], np.ndarray]:
    """Return ((sec, nanosec, frame_id), (J, 3) positions) of a serialized JointState ``<joint>/x|y|z``."""
    reader = CdrReader(data)
    header = reader.header()
    count = reader.uint32()
    skeleton_messages.check_joint_state_size(count)
    longest = max(len(name) for name in skeleton.joint_names) + 2
    names = [reader.string(4 * longest) for _ in range(count)]
    values = reader.float64s(reader.uint32())
    return header, skeleton_messages.named_positions(names, values, skeleton)


class _Encoder:
    """A preallocated serialized message: stamp at byte 4, positions behind a numpy view."""

    def __init__(self, payload: bytearray):
        self._payload = payload

    def _stamp(self, sec: int, nanosec: int):
        struct.pack_into('<iI', self._payload, HEADER_BYTES, sec, nanosec)


def _header_bytes(frame_id: str) -> bytearray:
    name = frame_id.encode() + b'\x00'
    payload = bytearray(b'\x00\x01\x00\x00') + struct.pack('<iiI', 0, 0, len(name)) + name
    return payload


def _pad(payload: bytearray, size: int):
    payload += b'\x00' * ((-(len(payload) - HEADER_BYTES)) % size)


def _append_strings(payload: bytearray, names: list[str]):
    """Append a CDR sequence<string> of ``names``."""
    _pad(payload, 4)
    payload += struct.pack('<I', len(names))
    for name in names:
        _pad(payload, 4)
        encoded = name.encode() + b'\x00'
        payload += struct.pack('<I', len(encoded)) + encoded


class PoseArrayEncoder(_Encoder):
    """Serialized PoseArray of J joints (identity orientations): ``encode(sec, nanosec, (J, 3))`` -> bytes."""

    def __init__(self, num_joints: int, frame_id: str):
        payload = _header_bytes(frame_id)
        _pad(payload, 4)
        payload += struct.pack('<I', num_joints)
        _pad(payload, 8)
        start = len(payload)
        poses = np.zeros((num_joints, POSE_DOUBLES), '<f8')
        poses[:, 6] = 1.0
        payload += poses.tobytes()
        super().__init__(payload)
        self._positions = np.frombuffer(self._payload, '<f8', num_joints * POSE_DOUBLES, start).reshape(
            num_joints, POSE_DOUBLES)[:, :3]

    def encode(self, sec: int, nanosec: int, positions: np.ndarray) -> bytes:
        """Return the message stamped (sec, nanosec) with (J, 3) ``positions``."""
        self._stamp(sec, nanosec)
        self._positions[...] = positions
        return bytes(self._payload)


class JointStateEncoder(_Encoder):
    """Serialized JointState with fixed ``names`` (3J) and no velocities/efforts."""

    def __init__(self, names: list[str], frame_id: str):
        payload = _header_bytes(frame_id)
        _append_strings(payload, names)
        _pad(payload, 4)
        payload += struct.pack('<I', len(names))
        _pad(payload, 8)
        start = len(payload)
        payload += b'\x00' * (8 * len(names)) + b'\x00' * 8      # positions, then 0 velocities, 0 efforts
        super().__init__(payload)
        self._positions = np.frombuffer(self._payload, '<f8', len(names), start)

    def encode(self, sec: int, nanosec: int, positions: np.ndarray) -> bytes:
        """Return the message stamped (sec, nanosec) with (J, 3) ``positions`` in name order."""
        self._stamp(sec, nanosec)
        self._positions[...] = np.asarray(positions).reshape(-1)
        return bytes(self._payload)


class JointTrajectoryEncoder:
    """Serialized JointTrajectory of fixed ``names`` (3J): ``encode(sec, nanosec, (H, J, 3))`` -> bytes.

    What ros_convert.horizon_to_trajectory builds: point k has the positions
    of frame k, finite-difference velocities and ``time_from_start`` k / fps.
    One preallocated message per horizon length H (names, durations and
    padding written once); encode writes only the stamp and the numbers.
    """

    def __init__(self, names: list[str], frame_id: str, fps: float):
        self.names, self.frame_id, self.fps = list(names), frame_id, float(fps)
        self._templates: dict[int, tuple[bytearray, np.ndarray]] = {}

    def _template(self, points: int) -> tuple[bytearray, np.ndarray]:
        """Return the H-point message and the (2, H, 3J) float64 indices of its positions, velocities."""
        if points not in self._templates:
            values = len(self.names)
            payload = _header_bytes(self.frame_id)
            _append_strings(payload, self.names)
            _pad(payload, 4)
            payload += struct.pack('<I', points)
            starts = np.zeros((2, points), dtype=np.int64)   # float64 index of each point's numbers
            for index in range(points):
                for column in range(2):                      # positions, velocities
                    _pad(payload, 4)
                    payload += struct.pack('<I', values)
                    _pad(payload, 8)
                    starts[column, index] = (len(payload) - HEADER_BYTES) // 8
                    payload += b'\x00' * (8 * values)
                _pad(payload, 4)
                payload += struct.pack('<II', 0, 0)          # no accelerations, no effort
                payload += struct.pack('<iI', *divmod(int(round(index / self.fps * 1e9)), 1_000_000_000))
            self._templates[points] = (payload, starts[..., None] + np.arange(values))
        return self._templates[points]

    def encode(self, sec: int, nanosec: int, frames: np.ndarray) -> bytes:
        """Return the message stamped (sec, nanosec) for the (H, J, 3) ``frames``."""
        positions, velocities = skeleton_messages.horizon_positions_velocities(frames, self.fps)
        payload, indices = self._template(len(positions))
        struct.pack_into('<iI', payload, HEADER_BYTES, sec, nanosec)
        words = np.frombuffer(payload, '<f8', (len(payload) - HEADER_BYTES) // 8, HEADER_BYTES)
        words[indices[0]] = positions
        words[indices[1]] = velocities
        return bytes(payload)
