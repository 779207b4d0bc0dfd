"""A stream's ring buffer of real seed frames with stamps, and the refusal of unusable input (ROS-free).

:class:`SeedBuffer` checks each incoming frame (shape, finite, in range, stamp after the newest) and
restarts its track on an outage, a restarted clock or a jump; :class:`InputRejected` says why a seed
frame, label or control vector was refused, with a short ``reason`` for counters.
"""
from __future__ import annotations

from collections import deque

import numpy as np

from motion_synth_node.data.timeline import MAX_JOINT_SPEED_M_S, interpolate


class InputRejected(ValueError):
    """A seed frame, label or control vector that was refused; ``reason`` is a short key for counters."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


class SeedBuffer:
    """Ring buffer of one stream's real frames (J, 3) with stamps in seconds.

    Frames must come with strictly increasing stamps. A gap longer than
    ``gap_reset_s``, a stamp more than ``gap_reset_s`` before the newest after
    ``gap_reset_s`` without an accepted frame (a restarted clock, or a bogus
    far-future stamp before it), or a jump faster than ``max_joint_speed_m_s``
    (a new track, a tracker reset, a teleport) starts the buffer afresh, so a
    window never interpolates across an outage or a jump; other stamps not
    after the newest are refused (``stamp_backwards``).
    ``track_start`` is the stamp of the first frame of the current track (kept
    while old frames are trimmed).
    """

    def __init__(self, num_joints: int, span_s: float, gap_reset_s: float,
                 max_abs_position_m: float = 100.0, max_joint_speed_m_s: float = MAX_JOINT_SPEED_M_S,
                 capacity: int = 512, min_step_s: float = 1.0 / 30.0):
        self.num_joints = int(num_joints)
        self.span_s = float(span_s)
        self.gap_reset_s = float(gap_reset_s)
        self.max_abs_position_m = float(max_abs_position_m)
        self.max_joint_speed_m_s = float(max_joint_speed_m_s)
        self.min_step_s = float(min_step_s)      # speeds are judged over at least this step (noise)
        self.restarts = 0                         # times a gap or a jump restarted the buffer
        self._stamps: deque[float] = deque(maxlen=capacity)
        self._frames: deque[np.ndarray] = deque(maxlen=capacity)
        self.latest_received: float | None = None
        self.track_start: float | None = None

    def __len__(self) -> int:
        return len(self._frames)

    @property
    def latest_stamp(self) -> float | None:
        """Stamp (s) of the newest frame, or None when empty."""
        return self._stamps[-1] if self._stamps else None

    @property
    def oldest(self) -> np.ndarray | None:
        """Oldest frame kept (J, 3) (the track's first while it is shorter than the span), or None."""
        return self._frames[0] if self._frames else None

    def clear(self):
        """Drop every frame (the next one starts a new track)."""
        self._stamps.clear()
        self._frames.clear()
        self.latest_received = None
        self.track_start = None

    def covers(self, frames: int, fps: float) -> bool:
        """Whether the frames kept span a whole window of ``frames`` at ``fps`` (half a frame of slack).

        The oldest frame kept, not the track's start: input faster than ``capacity`` frames per
        span (about 500 Hz) loses its oldest frames, and a window reaching past them would hold one.
        """
        latest = self.latest_stamp
        if latest is None or self.track_start is None:
            return False
        return latest - self._stamps[0] >= (frames - 1.5) / fps

    def check(self, positions, stamp: float, received: float | None = None) -> np.ndarray:
        """Return ``positions`` as float32 (J, 3); InputRejected says why a frame is unusable.

        A stamp before the newest is refused, unless it is more than ``gap_reset_s`` before it and
        nothing was accepted for ``gap_reset_s`` (by ``received``): then it starts a new track.
        """
        try:
            frame = np.asarray(positions, dtype=np.float32)
        except (TypeError, ValueError):
            raise InputRejected('not_numeric', 'seed frame is not numeric') from None
        if frame.size == 0:
            raise InputRejected('empty', 'seed frame is empty')
        if frame.shape != (self.num_joints, 3):
            joints = frame.shape[0] if frame.ndim >= 1 else 0
            raise InputRejected('joint_count', f'seed frame has shape {frame.shape} ({joints} joints); '
                                              f'expected ({self.num_joints}, 3)')
        if not np.all(np.isfinite(frame)):
            raise InputRejected('not_finite', 'seed frame contains NaN or Inf')
        if np.abs(frame).max() > self.max_abs_position_m:
            raise InputRejected('out_of_range', f'seed frame has a coordinate beyond '
                                               f'{self.max_abs_position_m:g} m')
        if not np.isfinite(stamp):
            raise InputRejected('bad_stamp', f'seed stamp {stamp!r} is not finite')
        latest = self.latest_stamp
        if latest is not None and stamp <= latest and not self._restarts_at(stamp, received):
            raise InputRejected('stamp_backwards', f'seed stamp {stamp:.6f} s is not after the previous '
                                                  f'one ({latest:.6f} s)')
        return frame

    def _restarts_at(self, stamp: float, received: float | None) -> bool:
        """Whether a stamp before the newest starts a new track: a restarted clock, or a bogus newest."""
        return (received is not None and self.latest_received is not None
                and stamp < self.latest_stamp - self.gap_reset_s
                and received - self.latest_received > self.gap_reset_s)

    def push(self, positions, stamp: float, received: float):
        """Append a frame (J, 3) stamped ``stamp`` (s), received at ``received`` (s, local clock)."""
        frame = self.check(positions, float(stamp), received)
        latest = self.latest_stamp
        if latest is not None:
            step = stamp - latest
            jump = float(np.linalg.norm(frame - self._frames[-1], axis=-1).max())
            # step < 0 passed check(): the publisher's clock restarted, or the newest stamp was bogus
            if step > self.gap_reset_s or step < 0 \
                    or jump > self.max_joint_speed_m_s * max(step, self.min_step_s):
                self.clear()
                self.restarts += 1
        if self.track_start is None:
            self.track_start = float(stamp)
        self._stamps.append(float(stamp))
        self._frames.append(frame)
        self.latest_received = float(received)
        while len(self._stamps) > 2 and self._stamps[-1] - self._stamps[1] >= self.span_s:
            self._stamps.popleft()
            self._frames.popleft()

    def window(self, frames: int, fps: float) -> np.ndarray:
        """Return (frames, J, 3): the buffer resampled at ``fps``, ending at the newest frame.

        Times before the oldest frame hold the oldest frame (a short buffer
        seeds a motion that starts at rest).
        """
        if not self._frames:
            raise ValueError('the seed buffer is empty')
        stamps = np.asarray(self._stamps, dtype=np.float64)
        times = stamps[-1] - (frames - 1 - np.arange(frames)) / fps      # (frames,)
        return interpolate(np.stack(self._frames), stamps, times).astype(np.float32)
