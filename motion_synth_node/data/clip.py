"""A motion clip: joint positions over time in metres, REP-103 world frame (ROS-free)."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from motion_synth_node.errors import MotionDataError
from motion_synth_node.skeleton import Skeleton


@dataclass
class Clip:
    """One take of one action.

    Attributes:
        positions: (T, J, 3) float32 metres, world frame with x forward, y left, z up.
            ``positions[:, 0]`` is the root trajectory (see :meth:`root_trajectory`).
        fps: frames per second.
        label: action label.
        skeleton: joint order of ``positions``.
        source: file the clip came from.
        take: take id (unique per recording; splits hold out whole takes).
        cyclic: the motion loops: the last frame is the first pose of the next
            cycle (up to a horizontal move and turn), so windows may wrap.

    """

    positions: np.ndarray
    fps: float
    label: str
    skeleton: Skeleton
    source: str
    take: str
    cyclic: bool = False

    def __post_init__(self):
        self.positions = np.asarray(self.positions, dtype=np.float32)
        self.fps = float(self.fps)
        self.source = str(self.source)
        where = f'{self.source}'
        if self.positions.ndim != 3 or self.positions.shape[2] != 3:
            raise MotionDataError(f'{where}: positions must be (T, J, 3), got {self.positions.shape}')
        if self.positions.shape[0] == 0:
            raise MotionDataError(f'{where}: the clip has no frames')
        if self.positions.shape[1] != self.skeleton.num_joints:
            raise MotionDataError(f'{where}: {self.positions.shape[1]} joints in the data but '
                                  f'{self.skeleton.num_joints} in the skeleton')
        if not np.isfinite(self.positions).all():
            frame = int(np.nonzero(~np.isfinite(self.positions).all(axis=(1, 2)))[0][0])
            raise MotionDataError(f'{where}: NaN or infinite positions (first at frame {frame})')
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise MotionDataError(f'{where}: frame rate must be positive, got {self.fps}')
        if not self.label:
            raise MotionDataError(f'{where}: empty action label')

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.positions.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    def root_trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the per-frame heading frame: origin (T, 3) (root x, y; z = 0) and yaw (T,) radians.

        Windows are canonicalised in this frame; ``canonical.to_world`` with
        a frame's origin and yaw places generated motion back in the world.
        """
        from motion_synth_node.data.canonical import heading_frame
        return heading_frame(self.positions, self.skeleton)

    def with_positions(self, positions: np.ndarray, **changes) -> Clip:
        """Return a copy holding ``positions`` (and any other changed fields)."""
        return replace(self, positions=positions, **changes)
