"""Motion-matching database: real frames per label that travel with a model (ROS-free).

The run-time guards of the :class:`~motion_synth_node.synthesizer.Synthesizer`
search it (Clavet 2016, "motion matching"; Holden et al. 2020): on a label
switch, or when the roll-out drifts away from real motion, the next horizon is
seeded from the nearest real window of the label, placed at the current root
position and heading.

Storage: ``frames`` (F, J, 3) float32 metres (each clip in its own world
frame, clips back to back) and ``segments`` (S, 6) int64 rows ``[label, start,
first, stop, end, cycle]``: a segment's frames are ``frames[start:end]``; the
candidate frames ``first .. stop - 1`` each have a whole seed window before
them and a whole horizon after them in the segment; ``cycle`` frames from
``first`` on are the real clip once (real playback wraps after them: a cyclic
clip's next cycle, or a one-shot action looped; a get-up is stored as the cycle
of its poses forwards and back). In a checkpoint they are the tensors
``motion_db.frames`` / ``motion_db.segments``, with the label names and fps in
the JSON metadata (``motion_db``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion_synth_node.data.canonical import heading_frame, to_local, to_world
from motion_synth_node.evaluation.realism import limb_speed
from motion_synth_node.pose_match import PoseBank, align_to
from motion_synth_node.skeleton import Skeleton

TENSOR_PREFIX = 'motion_db.'
#: weight of the velocity (m/s) against the pose (m) in the matching feature
VELOCITY_WEIGHT_S = 0.1
#: a one-shot clip whose last pose is this far (mean joint distance, m) from its first, such as a get-up
#: (0.9 m; kick and punch: 0.15), loops back and forth instead of cross-fading into its start pose
BACK_AND_FORTH_GAP_M = 0.4


def _features(window: np.ndarray, skeleton: Skeleton, fps: float) -> np.ndarray:
    """Return the matching features (..., 2 J 3) of the last frame of windows (..., T >= 2, J, 3).

    Pose of the last frame and its velocity (last two frames, m/s), both in
    the last frame's heading frame; the velocity weighted by VELOCITY_WEIGHT_S.
    """
    origin, yaw = heading_frame(window[..., -1, :, :], skeleton)
    local = to_local(window[..., -2:, :, :], origin, yaw)
    pose = local[..., -1, :, :]
    velocity = (local[..., -1, :, :] - local[..., -2, :, :]) * fps * VELOCITY_WEIGHT_S
    batch = pose.shape[:-2]
    return np.concatenate([pose.reshape(*batch, -1), velocity.reshape(*batch, -1)], -1).astype(np.float32)


def _loop_fade(clip_frames: int, future_frames: int) -> int:
    """Frames over which a one-shot clip's second performance is cross-faded in from its last pose."""
    return min(max(int(future_frames), 1), int(clip_frames) // 3)


def _pose_gap(positions: np.ndarray, skeleton: Skeleton) -> float:
    """Mean joint distance (m) of the first pose of positions (T, J, 3), placed on the last, to the last."""
    positions = positions.astype(np.float64)
    start = align_to(positions[:1], 0, positions[-1], skeleton)[0]
    return float(np.linalg.norm(start - positions[-1], axis=-1).mean())


def _back_and_forth(clip):
    """Return a one-shot clip played forwards, then backwards to its first frame, as a cyclic clip."""
    return clip.with_positions(np.concatenate([clip.positions, clip.positions[-2::-1]]), cyclic=True)


def _looped(positions: np.ndarray, skeleton: Skeleton, fade: int) -> np.ndarray:
    """Return positions (T, J, 3) again, on their last frame's heading frame, cross-faded in over ``fade``."""
    positions = positions.astype(np.float64)
    again = align_to(positions, 0, positions[-1], skeleton)
    fade = min(fade, len(again))
    weight = (np.arange(1, fade + 1) / (fade + 1))[:, None, None]
    again[:fade] = weight * again[:fade] + (1.0 - weight) * positions[-1]
    return again.astype(np.float32)


@dataclass
class Match:
    """The nearest real frame of a label: its index in ``frames`` and the mean joint distance (m)."""

    index: int
    distance_m: float


class MotionDatabase:
    """Real frames per label with nearest-window search and root-aligned windows.

    Attributes:
        frames: (F, J, 3) float32 metres.
        segments: (S, 6) int64 ``[label, start, first, stop, end, cycle]``.
        label_names: labels indexed by ``segments[:, 0]``.
        skeleton: joint order.
        fps: frame rate of ``frames``.
        seed_frames: frames before a candidate (the seed window :meth:`window` returns).
        future_frames: frames after a candidate (the real continuation :meth:`window` can add).

    """

    def __init__(self, frames, segments, label_names, skeleton: Skeleton, fps: float, seed_frames: int,
                 future_frames: int):
        self.frames = np.ascontiguousarray(frames, dtype=np.float32)
        self.segments = np.asarray(segments, dtype=np.int64).reshape(-1, 6)
        self.label_names = list(label_names)
        self.skeleton = skeleton
        self.fps = float(fps)
        self.seed_frames = int(seed_frames)
        self.future_frames = int(future_frames)
        if self.frames.ndim != 3 or self.frames.shape[1:] != (skeleton.num_joints, 3):
            raise ValueError(f'motion database frames must be (F, {skeleton.num_joints}, 3), '
                             f'got {self.frames.shape}')
        label, start, first, stop, end, _ = self.segments.T if len(self.segments) else [np.zeros(0, int)] * 6
        if len(self.segments) and (label.min() < 0 or label.max() >= len(self.label_names) or start.min() < 0
                                   or end.max() > len(self.frames) or np.any(first - start < seed_frames - 1)
                                   or np.any(first < start + 1) or np.any(stop <= first)
                                   or np.any(end - stop < self.future_frames)):
            raise ValueError('motion database segments are inconsistent with its frames or seed length')
        self._candidates: dict[str, np.ndarray] = {}
        self._features: dict[str, np.ndarray] = {}
        self.speed: dict[str, float] = {}                 # label -> mean limb speed (m/s) of real frames
        self._pose_bank: PoseBank | None = None
        self.pelvis_height: dict[str, float] = {}
        for index, name in enumerate(self.label_names):
            rows = self.segments[self.segments[:, 0] == index]
            if not len(rows):
                continue
            candidates = np.concatenate([np.arange(row[2], row[3]) for row in rows])
            windows = self.frames[np.stack([candidates - 1, candidates], axis=1)]       # (C, 2, J, 3)
            self._candidates[name] = candidates
            self._features[name] = _features(windows, skeleton, self.fps)
            real = self.real_frames(name)
            self.pelvis_height[name] = float(np.median(self.frames[real, 0, 2]))
            self.speed[name] = float(np.mean([limb_speed(self.frames[begin - 1:stop], self.fps)
                                              for begin, stop in map(self._real_range, rows)]))

    @staticmethod
    def _real_range(row) -> tuple[int, int]:
        """Frames [begin, stop) of a segment that are real, once each: one cycle or the one-shot clip."""
        first, cycle = int(row[2]), int(row[5])
        return first, first + cycle

    def real_frames(self, label: str) -> np.ndarray:
        """Return the indices of the label's real frames, each once (no repeated cycle or loop)."""
        rows = self.segments[self.segments[:, 0] == self.label_names.index(label)]
        return np.concatenate([np.arange(*self._real_range(row)) for row in rows])

    def first_clip(self, label: str):
        """Return the label's first stored clip once, as a :class:`~motion_synth_node.data.clip.Clip`.

        A cyclic one (its candidates span the whole cycle) ends on the first frame of its next cycle,
        as cyclic clips do; a one-shot one is the clip as played, without its loop.
        """
        from motion_synth_node.data.clip import Clip

        row = self.segments[self.segments[:, 0] == self.label_names.index(label)][0]
        first, stop, cycle = int(row[2]), int(row[3]), int(row[5])
        cyclic = stop - first == cycle
        return Clip(positions=self.frames[first:first + cycle + int(cyclic)].copy(), fps=self.fps,
                    label=label, skeleton=self.skeleton, source='motion database', take=f'{label}_motion_db',
                    cyclic=cyclic)

    # -- construction and storage -------------------------------------------------------------------
    @classmethod
    def from_clips(cls, clips, label_names, fps: float, seed_frames: int, future_frames: int,
                   min_frames: int = 0) -> MotionDatabase:
        """Build from real clips (any rate) resampled to ``fps``.

        A cyclic clip is continued cycle after cycle, so windows wrap and every
        phase of one cycle is a candidate. A non-cyclic one (a one-shot action)
        is first held at both ends to ``min_frames`` (as training windows pad
        short clips, ``pad_short``). If it ends far from its start pose
        (:data:`BACK_AND_FORTH_GAP_M`; a get-up ends standing), it is played
        forwards and then backwards, as a cycle: the way back to the floor is
        its own poses in reverse, since the data holds no lie-down motion.
        Otherwise it gets ``seed_frames - 1`` copies of its first pose in front
        and is followed by itself again (placed on its last frame's heading
        frame, its first third, at most a horizon, cross-faded from its last
        pose), so an action asked for longer than it lasts starts over; its
        candidates stop half the clip (at most a horizon) before its end.
        """
        from motion_synth_node.data.timeline import pad_hold, repeat_cycles, resample

        clips = list(clips)
        if not clips:
            raise ValueError('no clips for the motion database')
        lead, tail = max(int(seed_frames) - 1, 1), max(int(future_frames), 1)
        parts, segments, total = [], [], 0
        for clip in clips:
            clip = resample(clip, fps)
            if not clip.cyclic and clip.num_frames >= 2:
                clip = pad_hold(clip, min_frames)
                if _pose_gap(clip.positions, clip.skeleton) > BACK_AND_FORTH_GAP_M:
                    clip = _back_and_forth(clip)
            if clip.cyclic and clip.num_frames >= 2:
                frames = repeat_cycles(clip, clip.num_frames + lead + tail).positions
                first, stop = lead, lead + clip.num_frames - 1      # one cycle of candidates
                cycle = clip.num_frames - 1
            else:
                clip = pad_hold(clip, min_frames)          # held above already, unless of one frame
                fade = _loop_fade(clip.num_frames, future_frames)
                again = _looped(clip.positions, clip.skeleton, fade)       # the second performance
                frames = np.concatenate([np.repeat(clip.positions[:1], lead, axis=0), clip.positions, again,
                                         np.repeat(again[-1:], tail, axis=0)])   # held where it ends
                first = lead
                stop = lead + max(clip.num_frames - min(tail, clip.num_frames // 2), 1)
                cycle = clip.num_frames
            parts.append(frames.astype(np.float32))
            segments.append([list(label_names).index(clip.label), total, total + first, total + stop,
                             total + len(frames), cycle])
            total += len(frames)
        return cls(np.concatenate(parts), np.asarray(segments), label_names, clips[0].skeleton, fps,
                   seed_frames, future_frames)

    def to_tensors(self) -> tuple[dict, dict]:
        """Return (tensors {motion_db.frames, motion_db.segments} as torch tensors, JSON metadata)."""
        import torch

        tensors = {TENSOR_PREFIX + 'frames': torch.from_numpy(self.frames.copy()),
                   TENSOR_PREFIX + 'segments': torch.from_numpy(self.segments.copy())}
        return tensors, {'label_names': self.label_names, 'fps': self.fps, 'seed_frames': self.seed_frames,
                         'future_frames': self.future_frames, 'frames': int(len(self.frames)),
                         'segments': int(len(self.segments))}

    @classmethod
    def from_tensors(cls, tensors: dict, meta: dict, skeleton: Skeleton) -> MotionDatabase | None:
        """Inverse of :meth:`to_tensors`; None when ``tensors`` hold no database."""
        if TENSOR_PREFIX + 'frames' not in tensors or not meta:
            return None
        return cls(tensors[TENSOR_PREFIX + 'frames'].numpy(), tensors[TENSOR_PREFIX + 'segments'].numpy(),
                   meta['label_names'], skeleton, meta['fps'], meta['seed_frames'], meta['future_frames'])

    # -- queries ------------------------------------------------------------------------------------
    def has_label(self, label: str | None) -> bool:
        """Whether the database holds real frames of ``label``."""
        return label in self._candidates

    def nearest(self, label: str, recent: np.ndarray) -> Match:
        """Return the real frame of ``label`` whose pose and velocity best match the end of ``recent``.

        Args:
            label: a label the database holds.
            recent: (T >= 2, J, 3) metres, the motion so far (any world frame).

        """
        best = int(self.nearest_indices(label, np.asarray(recent)[None])[0])
        distance = self.pose_distance(label, self.frames[best:best + 1]).item()
        return Match(best, distance)

    def nearest_indices(self, label: str, recent: np.ndarray) -> np.ndarray:
        """Return (n,) the frame index of :meth:`nearest` for each of n motions (n, T >= 2, J, 3), batched."""
        query = _features(np.asarray(recent[:, -2:], dtype=np.float32), self.skeleton, self.fps)    # (n, D)
        features = self._features[label]                                                            # (C, D)
        best = np.empty(len(query), dtype=np.int64)
        block = max(1, (1 << 22) // max(1, features.size))       # exact squared distances, a block at a time
        for start in range(0, len(query), block):
            cost = ((features[None] - query[start:start + block, None]) ** 2).sum(-1)               # (b, C)
            best[start:start + block] = np.argmin(cost, axis=1)
        return self._candidates[label][best]

    def advance(self, index: int, frames: int) -> int:
        """Return the frame ``frames`` after ``index`` in real playback (cycles and looped one-shots wrap)."""
        row = self.segments[(self.segments[:, 1] <= index) & (index < self.segments[:, 4])][0]
        first, stop, cycle = int(row[2]), int(row[3]), int(row[5])
        # a one-shot clip (its candidates stop before its end) is stored twice, the second time
        # cross-faded in from its last pose: play that fade whole before wrapping to the first copy,
        # where the same phase lies unfaded (wrapping earlier jumps to the clip's start pose)
        fade = _loop_fade(cycle, self.future_frames) if stop - first < cycle else 0
        later = index + int(frames)
        while later >= first + cycle + fade:
            later -= cycle
        return later

    @property
    def pose_bank(self) -> PoseBank:
        """The real frames of every label (mirror images included) as a :class:`PoseBank`."""
        if self._pose_bank is None:
            self._pose_bank = PoseBank.from_sequences(
                self.skeleton, self.fps, {label: [self.frames[self.real_frames(label)]]
                                          for label in self._candidates}, mirrored=True)
        return self._pose_bank

    def pose_distance(self, label: str, motion: np.ndarray) -> np.ndarray:
        """Return (T,) the nearest-pose distance (m) of each frame of motion (T, J, 3) to real ones."""
        return self.pose_bank.nearest(label, motion)[0] / 1000.0

    def window(self, index: int, onto: np.ndarray, future: int = 0) -> np.ndarray:
        """Return real frames ``index - seed_frames + 1 .. index + future``, placed onto pose ``onto``.

        (seed_frames + future, J, 3), ``future`` <= future_frames: the seed window
        ending at candidate ``index`` and its real continuation, moved rigidly
        (ground translation and yaw) so that frame ``index`` has the root x, y and
        heading of pose ``onto`` (J, 3); heights stay real.
        """
        return self.windows(np.asarray([index]), np.asarray(onto)[None], future)[0]

    def windows(self, indices: np.ndarray, onto: np.ndarray, future: int = 0) -> np.ndarray:
        """:meth:`window` for n candidates at once: indices (n,), poses onto (n, J, 3) -> (n, T, J, 3)."""
        if not 0 <= future <= self.future_frames:
            raise ValueError(f'future must be in 0..{self.future_frames}, got {future}')
        offsets = np.arange(-self.seed_frames + 1, future + 1)
        frames = self.frames[np.asarray(indices, dtype=np.int64)[:, None] + offsets].astype(np.float64)
        origin, yaw = heading_frame(frames[:, self.seed_frames - 1], self.skeleton)        # (n, 3), (n,)
        target_origin, target_yaw = heading_frame(np.asarray(onto, dtype=np.float64), self.skeleton)
        return to_world(to_local(frames, origin, yaw), target_origin, target_yaw).astype(np.float32)
