"""Time-axis operations on clips: resampling, repeating cycles, padding, cutting, endless playback."""
from __future__ import annotations

import math

import numpy as np

from motion_synth_node.data.canonical import heading_frame, to_local, to_world
from motion_synth_node.data.clip import Clip

#: a joint faster than this (m/s) between two frames is a jump (a tracker reset, clips joined without
#: a gap), not motion: the seed buffer restarts there (the node's ``max_joint_speed_m_s`` default),
#: bags are parted into takes there and no ground truth is interpolated across one
MAX_JOINT_SPEED_M_S = 20.0


def jump_steps(times: np.ndarray, frames: np.ndarray, max_speed_m_s: float = MAX_JOINT_SPEED_M_S):
    """Return (F - 1,) bool: the steps of ``frames`` (F, J, 3) metres at ``times`` (F,) s that are jumps.

    A jump: a joint moved faster than ``max_speed_m_s``; a step shorter than the median is judged
    over the median (stamp jitter is not speed).
    """
    steps = np.diff(times)
    if not len(steps):
        return np.zeros(0, bool)
    moved = np.linalg.norm(np.diff(frames, axis=0), axis=-1).max(axis=-1)
    return moved > max_speed_m_s * np.maximum(steps, float(np.median(steps)))


def nominal_fps(fps: float) -> float:
    """Return ``fps`` rounded to a whole number when within 0.1 % of it (files store rounded frame times)."""
    fps = float(fps)
    return float(round(fps)) if round(fps) > 0 and abs(fps - round(fps)) < 1e-3 * fps else fps


def constant_velocity_next(frames):
    """Return the frame after the last of motion (..., T >= 2, J, 3) at constant velocity: (..., J, 3).

    2 x_T - x_{T-1}, for numpy arrays and torch tensors alike: the continuation
    the seam blends of the synthesizer, the velocity-form L_blend and the
    transition windows ease from.
    """
    return 2.0 * frames[..., -1, :, :] - frames[..., -2, :, :]


def interpolate(values: np.ndarray, times: np.ndarray, new_times: np.ndarray, skeleton=None) -> np.ndarray:
    """Sample ``values`` (T, ...) given at increasing ``times`` (T,) at ``new_times`` (T',) -> (T', ...).

    The one interpolation of the package (clip resampling, the node's seed
    buffer, playback at another frame rate). Linear between the two
    neighbouring samples; before the first or after the last sample the end
    sample is held (no extrapolation); one sample is repeated. With
    ``skeleton`` (values (T, ..., J, 3) positions), bones keep their length:
    each bone's interpolated vector is rescaled (root outwards) to the length
    interpolated between the two source frames, i.e. bone directions are
    nlerp-ed, not shortened (a linear blend of a backflip at 16 fps shrinks
    bones by a third). Computed in float64, returned in the floating dtype of
    ``values`` (float64 for integers).
    """
    values = np.asarray(values)
    dtype = values.dtype if np.issubdtype(values.dtype, np.floating) else np.float64
    times, new_times = np.asarray(times, dtype=np.float64), np.asarray(new_times, dtype=np.float64)
    if len(times) != len(values) or len(times) == 0:
        raise ValueError(f'{len(times)} times for {len(values)} samples')
    if len(times) == 1:
        return np.repeat(values, len(new_times), axis=0).astype(dtype)
    index = np.clip(np.searchsorted(times, new_times, side='right') - 1, 0, len(times) - 2)
    span = times[index + 1] - times[index]
    weight = np.divide(new_times - times[index], span, out=np.zeros_like(span), where=span > 0)
    weight = np.clip(weight, 0.0, 1.0)                                    # hold the end samples
    before, after = values[index].astype(np.float64), values[index + 1].astype(np.float64)
    w = weight.reshape((-1,) + (1,) * (values.ndim - 1))
    blended = (1.0 - w) * before + w * after
    if skeleton is None or not skeleton.bones:
        return blended.astype(dtype)
    result = blended.copy()
    w = w[..., 0, :]                                                      # (T', ..., 1) per joint
    for parent, child in skeleton.bones:  # parents precede children
        vector = blended[..., child, :] - blended[..., parent, :]
        length = np.linalg.norm(vector, axis=-1, keepdims=True)
        source_before = before[..., child, :] - before[..., parent, :]
        source_after = after[..., child, :] - after[..., parent, :]
        target = ((1.0 - w) * np.linalg.norm(source_before, axis=-1, keepdims=True)
                  + w * np.linalg.norm(source_after, axis=-1, keepdims=True))
        degenerate = length < 1e-9
        vector = np.where(degenerate, np.where(w < 0.5, source_before, source_after), vector)
        length = np.where(degenerate, np.linalg.norm(vector, axis=-1, keepdims=True), length)
        scale = np.divide(target, length, out=np.zeros_like(target), where=length > 0)
        result[..., child, :] = result[..., parent, :] + vector * scale
    return result.astype(dtype)


def interpolate_frame(values: np.ndarray, position: float) -> np.ndarray:
    """:func:`interpolate` of ``values`` (T, ...) at times 0 .. T - 1, at one ``position``: (...).

    The same numbers (linear, end samples held, float64 inside) without the
    array set-up that dominates for one sample: the node samples every stream's
    timeline once per output frame (100 streams: ~1 ms instead of ~10 ms).
    """
    values = np.asarray(values)
    dtype = values.dtype if values.dtype.kind == 'f' else np.float64
    if len(values) == 1:
        return values[0].astype(dtype)
    index = min(max(math.floor(position), 0), len(values) - 2)
    weight = min(max(float(position) - index, 0.0), 1.0)
    before, after = values[index].astype(np.float64), values[index + 1].astype(np.float64)
    return ((1.0 - weight) * before + weight * after).astype(dtype)


def resample(clip: Clip, fps: float) -> Clip:
    """Return ``clip`` at ``fps`` (any source rate; bone-length preserving interpolation).

    A non-cyclic clip keeps its start and is cut at the last whole frame. A
    cyclic clip is stretched to a whole number of frames per cycle (by at most
    half a frame), so its last frame still starts the next cycle.
    """
    fps = float(fps)
    if abs(clip.fps - fps) < 1e-9 * fps or clip.num_frames < 2:
        return clip.with_positions(clip.positions, fps=fps)
    times = np.arange(clip.num_frames, dtype=np.float64) / clip.fps
    if clip.cyclic:
        count = max(2, int(round(clip.duration * fps)) + 1)
        new_times = np.linspace(0.0, times[-1], count)
    else:
        count = int(np.floor(clip.duration * fps + 1e-6)) + 1
        new_times = np.arange(count, dtype=np.float64) / fps
    positions = interpolate(clip.positions, times, new_times, clip.skeleton)
    return clip.with_positions(positions.astype(np.float32), fps=fps)


def repeat_cycles(clip: Clip, min_frames: int) -> Clip:
    """Return a cyclic clip continued cycle after cycle to at least ``min_frames`` frames.

    Each new cycle is the first one moved rigidly (ground translation and yaw)
    so that its first frame lands on the heading frame of the previous cycle's
    last frame: a walk keeps walking, a turn keeps turning. The result is not
    cyclic. Non-cyclic clips (and clips of one frame) come back unchanged.
    """
    if not clip.cyclic or clip.num_frames < 2 or clip.num_frames >= min_frames:
        return clip
    origin, yaw = heading_frame(clip.positions[0].astype(np.float64), clip.skeleton)
    cycle = to_local(clip.positions.astype(np.float64), origin, yaw)[1:]
    parts = [clip.positions.astype(np.float64)]
    length = clip.num_frames
    while length < min_frames:
        origin, yaw = heading_frame(parts[-1][-1], clip.skeleton)
        parts.append(to_world(cycle, origin, yaw))
        length += len(cycle)
    return clip.with_positions(np.concatenate(parts).astype(np.float32), cyclic=False)


def pad_hold(clip: Clip, min_frames: int) -> Clip:
    """Return a clip of at least ``min_frames`` frames, holding its first and last poses (half each)."""
    missing = min_frames - clip.num_frames
    if missing <= 0:
        return clip
    before = missing // 2
    positions = np.concatenate([np.repeat(clip.positions[:1], before, axis=0), clip.positions,
                                np.repeat(clip.positions[-1:], missing - before, axis=0)])
    return clip.with_positions(positions, cyclic=False)


def cut(clip: Clip, start: int, stop: int) -> Clip:
    """Return frames [start, stop) of ``clip`` as a non-cyclic clip (same take)."""
    return clip.with_positions(clip.positions[start:stop], cyclic=False)


class ClipLoop:
    """Endless frames (J, 3) of a clip; cyclic clips continue cycle after cycle (ROS-free)."""

    def __init__(self, clip, loop: bool = True):
        self.clip = clip
        self.loop = loop
        self._index = 0
        positions = clip.positions.astype(np.float64)
        self._cycle = positions
        if clip.cyclic and clip.num_frames > 1:
            origin, yaw = heading_frame(positions[0], clip.skeleton)
            self._local_cycle = to_local(positions, origin, yaw)   # the first frame at the heading origin
        else:
            self._local_cycle = None
        self.finished = False

    def next(self) -> np.ndarray:
        """Return the next frame (J, 3) metres; after the end of a non-looping clip, its last frame."""
        frames = len(self._cycle)
        if self._index >= frames:
            if not self.loop:
                self.finished = True
                return self._cycle[-1].astype(np.float32)
            if self._local_cycle is not None:
                # the last frame of a cyclic clip is the first pose of the next cycle: start from it
                origin, yaw = heading_frame(self._cycle[-1], self.clip.skeleton)
                self._cycle = to_world(self._local_cycle, origin, yaw)
                self._index = 1
            else:
                self._index = 0
        frame = self._cycle[self._index]
        self._index += 1
        return frame.astype(np.float32)
