"""Sample rollouts written during training: an NPZ of positions and a PNG strip of stick figures."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def rollout_predictor(predictor, seeds: np.ndarray, control: np.ndarray, num_windows: int,
                      generator=None) -> np.ndarray:
    """Feed a predictor its own output: seeds (B, T_s, J, 3) -> (B, T_s + n T_f, J, 3) metres."""
    motion = np.asarray(seeds, dtype=np.float32)
    for _ in range(num_windows):
        future = predictor.predict(motion[:, -predictor.seed_frames:], control, generator=generator)
        motion = np.concatenate([motion, future], axis=1)
    return motion


def mean_joint_error(prediction: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Return the mean per-joint position error (T,) in millimetres of (B, T, J, 3) metres arrays."""
    return np.linalg.norm(prediction - target, axis=-1).mean(axis=(0, 2)) * 1000.0


def write_sample(path: Path, motion: np.ndarray, labels: list[str], skeleton, seed_frames: int,
                 fps: float) -> tuple[Path, Path]:
    """Write ``path``.npz (positions (B, T, J, 3), labels) and ``path``.png (side views over time)."""
    from motion_synth_node.render import pose_strip

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    npz = path.with_suffix('.npz')
    np.savez_compressed(npz, positions=motion.astype(np.float32), labels=np.array(labels),
                        seed_frames=seed_frames, fps=fps)
    rows = dict(zip(labels[:6], motion[:6], strict=False))
    poses = max(2, int(round(motion.shape[1] / fps * 3)))                      # 3 poses a second
    png = pose_strip(path.with_suffix('.png'), rows, skeleton, fps, poses=poses, seed_frames=seed_frames,
                     title='seed (faded), then generated; side view', dpi=60)
    return npz, png
