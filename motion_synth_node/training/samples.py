"""Sample rollouts written during training: an NPZ of positions and a small PNG of stick figures."""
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
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    npz = path.with_suffix('.npz')
    np.savez_compressed(npz, positions=motion.astype(np.float32), labels=np.array(labels),
                        seed_frames=seed_frames, fps=fps)
    rows = min(len(motion), 6)
    figure, axes = plt.subplots(rows, 1, figsize=(9, 1.3 * rows), squeeze=False)
    step = max(1, int(round(fps / 3)))
    for row in range(rows):
        axis = axes[row, 0]
        for t in range(0, motion.shape[1], step):
            pose = motion[row, t]
            colour = 'tab:blue' if t < seed_frames else 'tab:red'
            for parent, child in skeleton.bones:
                axis.plot([pose[parent, 0] + 0.6 * t / step, pose[child, 0] + 0.6 * t / step],
                          [pose[parent, 2], pose[child, 2]], color=colour, linewidth=0.8)
        axis.set_ylabel(labels[row], fontsize=7, rotation=0, ha='right')
        axis.set_xticks([])
        axis.set_yticks([])
        axis.set_aspect('equal')
    figure.suptitle('seed (blue) and generated (red), side view, every %.2f s' % (step / fps), fontsize=8)
    png = path.with_suffix('.png')
    figure.savefig(png, dpi=60)
    plt.close(figure)
    return npz, png
