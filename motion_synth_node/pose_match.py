"""Nearest real poses: canonical poses and a per-label bank of real frames (ROS-free; numpy, torch).

Shared by the realism evaluation (``evaluation/realism.py``) and the
synthesizer's motion-matching guards. Every array is metres, REP-103
(x forward, y left, z up), joints in the skeleton's order.

- :func:`canonical_poses`: each frame on its own, root-relative in the ground
  plane (root x, y subtracted, root height kept) and turned about z so the
  hip axis (left hip - right hip) points along +y (the body faces +x).
- :func:`pose_distance_mm`: mean over joints of the Euclidean distance
  between two canonical poses, in millimetres.
- :class:`PoseBank`: per label, the canonical frames of real clips with where
  each came from; :meth:`PoseBank.nearest` finds, for every generated frame,
  the real frame at the smallest (exact) pose distance, and
  :meth:`PoseBank.window` / :func:`align_to` fetch the real motion around it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion_synth_node.data.canonical import heading_frame, mirror, to_local, to_world
from motion_synth_node.data.clip import Clip
from motion_synth_node.skeleton import Skeleton

#: query frames x bank frames x joints compared per block in :meth:`PoseBank.nearest` (memory ~8 B each)
_BLOCK_ELEMENTS = 1 << 23


def canonical_poses(frames, skeleton: Skeleton) -> np.ndarray:
    """Return frames (..., J, 3) each in its own heading frame, float64 (..., J, 3).

    The root (joint 0, the pelvis) moves to x = y = 0 and keeps its height; the
    pose is turned about z so that ``skeleton.heading_joints`` (the hips where
    the skeleton has them: left - right) points along +y, i.e. the body faces
    +x. A skeleton without heading joints is only translated. Idempotent.
    """
    frames = np.asarray(frames, dtype=np.float64)
    if frames.ndim < 2 or frames.shape[-2:] != (skeleton.num_joints, 3):
        raise ValueError(f'frames must be (..., {skeleton.num_joints}, 3), got {frames.shape}')
    origin, yaw = heading_frame(frames, skeleton)                   # (..., 3), (...)
    return to_local(frames[..., None, :, :], origin, yaw)[..., 0, :, :]


def pose_distance_mm(a, b) -> np.ndarray:
    """Return the mean over joints of |a_j - b_j| in mm of poses (..., J, 3) (broadcast), shape (...)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return 1000.0 * np.linalg.norm(a - b, axis=-1).mean(axis=-1)


def align_to(frames, ref_index: int, pose, skeleton: Skeleton) -> np.ndarray:
    """Move frames (T, J, 3) rigidly (ground shift + turn about z) so frame ``ref_index`` faces like ``pose``.

    After the move, the heading frame (root x, y and hip heading) of
    ``frames[ref_index]`` is that of ``pose`` (J, 3); heights are unchanged.
    Use it to continue a stream with a real window found by
    :meth:`PoseBank.nearest`. Returns float64 (T, J, 3).
    """
    frames = np.asarray(frames, dtype=np.float64)
    origin, yaw = heading_frame(frames[ref_index], skeleton)
    target_origin, target_yaw = heading_frame(np.asarray(pose, dtype=np.float64), skeleton)
    return to_world(to_local(frames, origin, yaw), target_origin, target_yaw)


@dataclass(frozen=True)
class _LabelBank:
    poses: np.ndarray        # (M, J, 3) float64 canonical real frames
    sources: np.ndarray      # (M, 3) int64: clip index (into PoseBank.clips), frame index, mirrored 0/1
    by_joint: object         # torch (J, M, 3) float64: ``poses`` joint-major, for torch.cdist


class PoseBank:
    """Canonical real frames per label, searchable by exact pose distance.

    Attributes:
        skeleton: joint order of every array.
        fps: frame rate of the bank's clips (they are resampled to it).
        clips: the real clips (at ``fps``) the frames come from; ``sources``
            indexes them.
        mirrored: whether every clip's left/right mirror image is in the bank
            too (training uses mirror augmentation, so its real frames include them).

    """

    def __init__(self, clips, fps: float | None = None, mirrored: bool = True):
        """Build from Clips (one skeleton); ``fps`` resamples them (default: the first clip's rate).

        A cyclic clip's last frame (the first pose of its next cycle) is not
        added twice. Mirroring needs the skeleton's left/right pairs; without
        them it is skipped (``self.mirrored`` is then False).
        """
        import torch

        from motion_synth_node.data.timeline import resample

        clips = list(clips)
        if not clips:
            raise ValueError('a PoseBank needs at least one clip')
        self.skeleton = clips[0].skeleton
        for clip in clips[1:]:
            if clip.skeleton.joint_names != self.skeleton.joint_names:
                raise ValueError(f'{clip.source}: skeleton differs from {clips[0].source}')
        self.fps = float(fps if fps is not None else clips[0].fps)
        self.clips = [resample(clip, self.fps) for clip in clips]
        self.mirrored = bool(mirrored and self.skeleton.mirror_pairs)
        parts: dict[str, list] = {}
        for index, clip in enumerate(self.clips):
            count = clip.num_frames - 1 if clip.cyclic and clip.num_frames > 1 else clip.num_frames
            poses = canonical_poses(clip.positions[:count], self.skeleton)
            frames = np.arange(count)
            variants = [(poses, 0)] + ([(mirror(poses, self.skeleton), 1)] if self.mirrored else [])
            for variant, flag in variants:
                sources = np.stack([np.full(count, index), frames, np.full(count, flag)], axis=1)
                parts.setdefault(clip.label, []).append((variant, sources))
        self._banks = {}
        for label, items in parts.items():
            poses = np.concatenate([poses for poses, _ in items])
            self._banks[label] = _LabelBank(
                poses=poses, sources=np.concatenate([s for _, s in items]),
                by_joint=torch.from_numpy(np.ascontiguousarray(poses.transpose(1, 0, 2))))

    @classmethod
    def from_sequences(cls, skeleton: Skeleton, fps: float, sequences: dict, mirrored: bool = True,
                       cyclic: bool = False) -> PoseBank:
        """Build from label -> list of real (T, J, 3) sequences (or one array (T, J, 3)) at ``fps``."""
        clips = []
        for label, items in sequences.items():
            items = [items] if isinstance(items, np.ndarray) and items.ndim == 3 else list(items)
            for number, positions in enumerate(items):
                clips.append(Clip(positions=np.asarray(positions, dtype=np.float32), fps=fps, label=label,
                                  skeleton=skeleton, source=f'{label}[{number}]', take=f'{label}{number}',
                                  cyclic=cyclic))
        return cls(clips, fps=fps, mirrored=mirrored)

    # -- contents -----------------------------------------------------------------------------------
    @property
    def labels(self) -> list[str]:
        """Labels that have real frames, sorted."""
        return sorted(self._banks)

    def _bank(self, label: str) -> _LabelBank:
        try:
            return self._banks[label]
        except KeyError:
            raise KeyError(f'no real frames of label {label!r}; labels: {", ".join(self.labels)}') from None

    def poses(self, label: str) -> np.ndarray:
        """Return the canonical real frames (M, J, 3) of ``label`` (mirrored ones after the originals)."""
        return self._bank(label).poses

    def sources(self, label: str) -> np.ndarray:
        """Return (M, 3) int64 rows (clip index into ``clips``, frame index, mirrored 0/1) of ``poses``."""
        return self._bank(label).sources

    def __len__(self) -> int:
        return sum(len(bank.poses) for bank in self._banks.values())

    # -- search -------------------------------------------------------------------------------------
    def nearest(self, label: str, frames) -> tuple[np.ndarray, np.ndarray]:
        """Return the nearest real frame of ``label`` for every frame of ``frames`` (..., J, 3).

        Frames are canonicalised (:func:`canonical_poses`) first, so any world
        placement and heading may come in. The distance is exact: the mean over
        joints of the Euclidean joint distance (:func:`pose_distance_mm`),
        brute force in float64 with ``torch.cdist`` per joint over blocks of
        frames (one thread: ~0.05 s for 1,800 frames against 150 real ones).

        Returns:
            distance_mm: (...) float64, millimetres.
            index: (...) int64 row into ``poses(label)`` / ``sources(label)``.

        """
        import torch

        bank = self._bank(label)
        queries = canonical_poses(frames, self.skeleton)
        shape = queries.shape[:-2]
        queries = torch.from_numpy(np.ascontiguousarray(
            queries.reshape(-1, *queries.shape[-2:]).transpose(1, 0, 2)))   # (J, Q, 3)
        count, joints = len(bank.poses), self.skeleton.num_joints
        distance = np.empty(queries.shape[1])
        index = np.empty(queries.shape[1], dtype=np.int64)
        block = max(1, _BLOCK_ELEMENTS // max(1, count * joints))
        with torch.inference_mode():
            for start in range(0, queries.shape[1], block):
                # (J, q, M) exact per-joint distances (no |a|^2 + |b|^2 - 2ab shortcut), summed over joints
                total = torch.cdist(queries[:, start:start + block], bank.by_joint,
                                    compute_mode='donot_use_mm_for_euclid_dist').sum(dim=0)
                best = total.min(dim=1)
                distance[start:start + len(best.values)] = best.values.numpy() / joints
                index[start:start + len(best.values)] = best.indices.numpy()
        return 1000.0 * distance.reshape(shape), index.reshape(shape)

    def window(self, label: str, index: int, start: int, stop: int) -> np.ndarray:
        """Return the real frames ``start``..``stop - 1`` (relative to match ``index``) in world metres.

        ``window(label, i, -29, 1)`` is the real second ending at the match
        (a seed window), ``window(label, i, 1, 31)`` the real second after it.
        A cyclic clip continues into its neighbouring cycles (moved rigidly, as
        in training windows); a non-cyclic clip holds its first / last frame
        beyond its ends. A mirrored match gives the mirrored clip. The result
        is in the clip's world frame (the matched frame where it is in the
        clip): :func:`align_to` places it on a stream.
        Returns float64 (stop - start, J, 3).
        """
        from motion_synth_node.data.timeline import repeat_cycles

        if stop <= start:
            raise ValueError(f'window needs start < stop, got {start} and {stop}')
        clip_index, frame, flag = (int(v) for v in self.sources(label)[index])
        clip = self.clips[clip_index]
        if clip.cyclic and clip.num_frames > 1:
            period = clip.num_frames - 1
            shifted = frame + max(0, -(frame + start) + period - 1) // period * period
            extended = repeat_cycles(clip, shifted + max(stop, 1)).positions
            # the extended cycles are rigid moves of the clip: put the match back where it is in the clip
            positions = align_to(extended, shifted, clip.positions[frame], self.skeleton)
            rows = np.arange(shifted + start, shifted + stop)
        else:
            positions = clip.positions
            rows = np.clip(np.arange(frame + start, frame + stop), 0, clip.num_frames - 1)
        window = np.asarray(positions[rows], dtype=np.float64)
        return mirror(window, self.skeleton) if flag else window
