"""Horizons generated at the model's frame rate played out at the output rate, frame by frame (ROS-free)."""
from __future__ import annotations

import threading

import numpy as np

from motion_synth_node.data.timeline import interpolate_frame


class Playback:
    """Frames generated at ``model_fps`` played out at ``output_fps``, one frame per call.

    Each stream has a timeline of its own. Played-horizon mode appends horizons
    to it (:meth:`append`); receding-horizon mode replaces what is queued from
    the next frame on with a new prediction blended in from what is playing
    (:meth:`replace`). :meth:`next_frame` samples every timeline every
    1/output_fps (linear interpolation between model frames). When a timeline
    runs dry its last frame is held and ``underruns`` counts it; playback
    resumes where it stopped once new frames arrive. ``frame_index`` is the index of
    the next output frame (frames played + skipped), read and advanced under
    the same lock as the timelines, so a start index is never stale.
    """

    def __init__(self, model_fps: float, output_fps: float):
        if model_fps <= 0 or output_fps <= 0:
            raise ValueError(f'frame rates must be > 0, got {model_fps} and {output_fps}')
        self.step = float(model_fps) / float(output_fps)   # model frames per output frame
        self.model_fps = float(model_fps)
        self._frames: list[np.ndarray] | None = None       # per stream (F, J, 3)
        self._positions: list[float] = []                  # per stream: index of the next output frame
        self.underruns = 0
        self.frames_out = 0
        self.frame_index = 0
        self._lock = threading.Lock()

    def append(self, frames: np.ndarray) -> list[int]:
        """Append (N, H, J, 3) after each stream's queue; return each one's first output frame index."""
        frames = np.asarray(frames, dtype=np.float32)
        with self._lock:
            if self._frames is None:
                self._frames = [stream.copy() for stream in frames]
                self._positions = [0.0] * len(frames)
                return [self.frame_index] * len(frames)
            starts = []
            for stream, horizon in enumerate(frames):
                starts.append(self.frame_index + self._output_frames_left(stream))
                timeline = self._trimmed(stream)
                self._frames[stream] = np.concatenate([timeline, horizon], axis=0)
            return starts

    @property
    def started(self) -> bool:
        """True once the first horizon was appended (replace needs something to blend from)."""
        return self._frames is not None

    def replace(self, frames: np.ndarray, streams, blend_frames: int = 0, max_blend_m: float = np.inf) -> int:
        """Play (n, F, J, 3) from the next output frame on for ``streams`` (n indices), not their queue.

        The first ``blend_frames`` frames cross-fade from what would have
        played into the new frames (weights (k + 1) / (blend_frames + 1)), so
        the motion stays continuous; a mismatch over ``max_blend_m`` (any joint)
        is a real jump and is not blended. Returns the output frame index at
        which the new frames start.
        """
        frames = np.asarray(frames, dtype=np.float32)
        with self._lock:
            if self._frames is None:
                raise RuntimeError('replace() before the first append()')
            for new, stream in zip(frames, streams, strict=True):
                new = new.copy()
                position = self._positions[stream]
                if blend_frames:
                    # new[k] plays k model frames after the next output frame: so would the old motion
                    old = np.stack([self._sample(stream, position + k)
                                    for k in range(min(blend_frames, len(new)))])
                    if np.linalg.norm(old[0] - new[0], axis=-1).max() <= max_blend_m:
                        weights = (np.arange(len(old), dtype=np.float32) + 1.0) / (blend_frames + 1.0)
                        weights = weights[:, None, None]
                        new[:len(old)] = (1.0 - weights) * old + weights * new[:len(old)]
                timeline = self._frames[stream]
                played = min(int(np.floor(position)), len(timeline))
                past = timeline[max(played - 1, 0):played]            # the frame played last
                self._frames[stream] = np.concatenate([past, new], axis=0)
                self._positions[stream] = float(len(past))
            return self.frame_index

    @property
    def remaining_s(self) -> float:
        """Seconds of queued motion from the next output frame on, of the stream with least (0: empty)."""
        with self._lock:
            if self._frames is None:
                return 0.0
            left = [len(timeline) - position if position <= len(timeline) - 1 + 1e-9 else 0.0
                    for timeline, position in zip(self._frames, self._positions, strict=True)]
            return max(min(left), 0.0) / self.model_fps

    def next_frame(self) -> np.ndarray | None:
        """Return the next (N, J, 3) output frame; None before the first horizon."""
        with self._lock:
            if self._frames is None:
                return None
            frames = []
            underrun = False
            for stream, timeline in enumerate(self._frames):
                position = self._positions[stream]
                if position > len(timeline) - 1 + 1e-9:
                    underrun = True
                    frames.append(timeline[-1])
                else:
                    frames.append(self._sample(stream, position))
                    self._positions[stream] = position + self.step
            self.underruns += underrun
            self.frames_out += 1
            self.frame_index += 1
            return np.stack(frames).astype(np.float32)

    def skip(self, count: int):
        """Skip ``count`` output frames (their time has passed); past the end, the last frame is held."""
        with self._lock:
            if count <= 0:
                return
            self.frame_index += count
            if self._frames is None:
                return
            for stream, timeline in enumerate(self._frames):
                self._positions[stream] = min(self._positions[stream] + count * self.step,
                                              len(timeline) - 1 + self.step)

    def clear(self):
        """Drop every queued frame."""
        with self._lock:
            self._frames, self._positions = None, []

    def _sample(self, stream: int, position: float) -> np.ndarray:
        """Return the (J, 3) frame of ``stream`` at model-frame ``position`` (interpolated; last held)."""
        return interpolate_frame(self._frames[stream], position)

    def _output_frames_left(self, stream: int) -> int:
        timeline, position = self._frames[stream], self._positions[stream]
        if position > len(timeline) - 1 + 1e-9:
            return 0
        return int(round((len(timeline) - position) / self.step))

    def _trimmed(self, stream: int) -> np.ndarray:
        """Return the timeline of ``stream`` without the frames played (the last one kept to interpolate)."""
        drop = max(int(np.floor(self._positions[stream])) - 1, 0)
        self._positions[stream] -= drop
        return self._frames[stream][drop:]
