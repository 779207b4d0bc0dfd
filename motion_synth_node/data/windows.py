"""Fixed-length training windows cut from clips, canonicalised on the last seed frame."""
from __future__ import annotations

import numpy as np

from motion_synth_node.data.canonical import canonicalize, mirror
from motion_synth_node.data.clip import Clip
from motion_synth_node.data.timeline import pad_hold, repeat_cycles


def window_starts(clip: Clip, length: int, stride: int, wrap: bool = True) -> np.ndarray:
    """Return the first frames of the windows of ``length`` frames taken every ``stride`` frames.

    A cyclic clip (with ``wrap``) gives one start per stride over one cycle;
    windows run on into the repeated cycles. Otherwise windows lie inside the clip.
    """
    if stride < 1 or length < 1:
        raise ValueError(f'stride and length must be >= 1, got {stride} and {length}')
    if wrap and clip.cyclic and clip.num_frames >= 2:
        return np.arange(0, clip.num_frames - 1, stride)
    return np.arange(0, max(clip.num_frames - length + 1, 0), stride)


def clip_windows(clip: Clip, length: int, stride: int, wrap: bool = True,
                 pad_short: bool = False) -> np.ndarray:
    """Return world-frame windows (N, length, J, 3) of ``clip`` (N may be 0).

    ``wrap``: cyclic clips continue into their next cycles (see
    ``timeline.repeat_cycles``). ``pad_short``: a non-cyclic clip shorter
    than ``length`` is padded by holding its first and last poses.
    """
    if wrap and clip.cyclic:
        starts = window_starts(clip, length, stride, wrap=True)
        clip = repeat_cycles(clip, int(starts[-1]) + length if len(starts) else length)
    elif pad_short:
        clip = pad_hold(clip, length)
        starts = window_starts(clip, length, stride, wrap=False)
    else:
        starts = window_starts(clip, length, stride, wrap=False)
    if not len(starts):
        return np.zeros((0, length, clip.skeleton.num_joints, 3), dtype=np.float32)
    index = starts[:, None] + np.arange(length)[None, :]
    return clip.positions[index]


def canonical_windows(windows: np.ndarray, seed_frames: int, skeleton, with_mirror: bool = False):
    """Canonicalise world windows (N, T, J, 3) on frame ``seed_frames - 1``; optionally add mirrors.

    Returns (windows (N', T, J, 3) float32, mirrored (N',) bool) with N' = 2N
    when ``with_mirror`` (originals first, then their mirror images).
    """
    local, _, _ = canonicalize(windows.astype(np.float64), seed_frames - 1, skeleton)
    local = local.astype(np.float32)
    flags = np.zeros(len(local), dtype=bool)
    if with_mirror:
        local = np.concatenate([local, mirror(local, skeleton)])
        flags = np.concatenate([flags, np.ones(len(flags), dtype=bool)])
    return local, flags
