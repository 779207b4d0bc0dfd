"""Figures of the report: mean-angle curves (Fig. 2), pose strips (Fig. 1), energy, animations.

matplotlib with the Agg backend (no display needed); GIFs through pillow.
Poses are drawn from the side: x (forward) across, z (up) upwards, each pose
centred on its own root so a strip shows posture, not where the body went.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from motion_synth_node.skeleton import Skeleton

TRUTH_COLOUR = 'black'


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _colours(names):
    plt = _pyplot()
    cycle = plt.rcParams['axes.prop_cycle'].by_key()['color']
    return {name: cycle[i % len(cycle)] for i, name in enumerate(names)}


def mean_angle_figure(path, truth_curve, curves: dict, deviation: dict, paired: dict, fps: float) -> Path:
    """Plot mean joint angle per frame against ground truth (Fig. 2) and its deviations; save a PNG.

    Args:
        path: output PNG.
        truth_curve: (T,) mean angle of the ground truth in degrees.
        curves: model -> (T,) mean angle of its generations.
        deviation: model -> (T,) |curve - truth curve|.
        paired: model -> (T,) per-motion deviation (see metrics.paired_mean_angle_deviation).
        fps: frames per second (for the time axis).

    """
    plt = _pyplot()
    colours = _colours(list(curves))
    figure, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    frames = np.arange(1, len(truth_curve) + 1)
    axes[0].plot(frames, truth_curve, color=TRUTH_COLOUR, linewidth=2.5, label='ground truth')
    for name, curve in curves.items():
        axes[0].plot(frames[:len(curve)], curve, color=colours[name], label=name)
        axes[1].plot(frames[:len(deviation[name])], deviation[name], color=colours[name], label=name)
        axes[2].plot(frames[:len(paired[name])], paired[name], color=colours[name], label=name)
    axes[0].set_title('mean joint angle (Fig. 2)')
    axes[0].set_ylabel('degrees')
    axes[1].set_title('|mean angle - ground truth|')
    axes[2].set_title('per-motion |mean angle - ground truth|')
    for axis in axes:
        axis.set_xlabel(f'generated frame ({fps:g} fps)')
        axis.ticklabel_format(axis='y', useOffset=False)
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    figure.tight_layout()
    return _save(figure, path)


def energy_figure(path, ratios: dict) -> Path:
    """Plot motion energy relative to real motion of the label per second of rollout; save a PNG."""
    plt = _pyplot()
    colours = _colours(list(ratios))
    figure, axis = plt.subplots(figsize=(8, 4))
    axis.axhline(1.0, color=TRUTH_COLOUR, linestyle='--', label='real motion')
    for name, ratio in ratios.items():
        seconds = np.arange(1, len(ratio) + 1)
        axis.plot(seconds, ratio, marker='.', color=colours[name], label=name)
    axis.set_xlabel('second of the autoregressive rollout')
    axis.set_ylabel('mean joint speed / real speed of the label')
    axis.set_title('motion energy over time (0 = collapse to a still pose)')
    axis.set_ylim(bottom=0)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    return _save(figure, path)


def _side_view(pose: np.ndarray) -> np.ndarray:
    """(J, 3) -> (J, 2): x (forward) relative to the root, z (up)."""
    return np.stack([pose[:, 0] - pose[0, 0], pose[:, 2]], axis=-1)


def _draw_pose(axis, pose, skeleton: Skeleton, offset: float, colour, linewidth=1.5):
    points = _side_view(pose) + np.array([offset, 0.0])
    for parent, child in skeleton.bones:
        axis.plot(points[[parent, child], 0], points[[parent, child], 1], color=colour, linewidth=linewidth,
                  solid_capstyle='round')


def pose_strip_figure(path, rows: dict, skeleton: Skeleton, fps: float, seconds: float,
                      poses: int = 10, title: str = '') -> Path:
    """Draw rows of stick figures sampled evenly over ``seconds`` of motion (Fig. 1); save a PNG.

    Args:
        path: output PNG.
        rows: row name -> (T, J, 3) motion; rows shorter than ``seconds`` are
            sampled over their own length (ground truth clips are short).
        skeleton: for the bones.
        fps: frames per second.
        seconds: time span sampled.
        poses: poses per row.
        title: figure title.

    """
    plt = _pyplot()
    colours = _colours([name for name in rows if name != 'ground truth'])
    spacing = 1.0
    size = (poses * spacing + 1.5, 1.6 * len(rows) + 0.6)
    figure, axes = plt.subplots(len(rows), 1, figsize=size, squeeze=False)
    for axis, (name, motion) in zip(axes[:, 0], rows.items(), strict=True):
        frames = min(len(motion), int(round(seconds * fps)))
        picks = np.linspace(0, frames - 1, poses).round().astype(int)
        colour = TRUTH_COLOUR if name == 'ground truth' else colours[name]
        for column, frame in enumerate(picks):
            _draw_pose(axis, motion[frame], skeleton, column * spacing, colour)
            axis.text(column * spacing, -0.12, f'{frame / fps:.1f}s', ha='center', va='top', fontsize=7)
        axis.set_ylabel(name, fontsize=8, rotation=0, ha='right', va='center')
        axis.axhline(0.0, color='lightgrey', linewidth=0.8, zorder=0)  # the ground
        low, high = _height_range(motion[picks])
        axis.set_aspect('equal')
        axis.set_xlim(-0.6, (poses - 1) * spacing + 0.6)
        axis.set_ylim(low - 0.15, high)
        axis.set_xticks([])
        axis.set_yticks([])
        for spine in axis.spines.values():
            spine.set_visible(False)
    if title:
        figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    return _save(figure, path)


def animation_gif(path, motion: np.ndarray, skeleton: Skeleton, fps: float, title: str = '',
                  every: int = 3, truth: np.ndarray | None = None) -> Path:
    """Write an animated GIF of motion (T, J, 3) seen from the side, following the root.

    Every ``every``-th frame is drawn (10 fps for 30 fps motion). With
    ``truth`` (T', J, 3), the real motion loops beside it in grey.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(3.2 if truth is None else 4.8, 3.2), dpi=60)
    frames = list(range(0, len(motion), every))
    low, high = _height_range(motion if truth is None else np.concatenate([motion, truth]))

    def draw(index):
        axis.clear()
        _draw_pose(axis, motion[frames[index]], skeleton, 0.0, 'tab:blue', linewidth=2.5)
        if truth is not None:
            _draw_pose(axis, truth[frames[index] % len(truth)], skeleton, 1.2, 'grey', linewidth=2.5)
        axis.axhline(0.0, color='lightgrey', linewidth=1)
        axis.set_xlim(-0.9, 0.9 if truth is None else 2.1)
        axis.set_ylim(low - 0.1, high)
        axis.set_aspect('equal')
        axis.set_xticks([])
        axis.set_yticks([])
        axis.set_title(f'{title} {frames[index] / fps:4.1f}s', fontsize=9)

    animation = FuncAnimation(figure, draw, frames=len(frames))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    animation.save(str(path), writer=PillowWriter(fps=max(1, int(round(fps / every)))))
    plt.close(figure)
    return path


def _height_range(poses: np.ndarray) -> tuple[float, float]:
    """Return (low, high) z limits covering poses (..., J, 3) and the ground, at least 2 m tall."""
    low = min(0.0, float(np.min(poses[..., 2])))
    high = max(low + 2.0, float(np.max(poses[..., 2])) + 0.1)
    return low, high


def _save(figure, path) -> Path:
    plt = _pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return path


def horizon_error_figure(path, curves: dict, fps: float,
                         title: str = 'MPJPE over the predicted horizon') -> Path:
    """Plot per-frame errors (mm) of predictions, frame i at (i + 1) / fps after the seed; save a PNG.

    ``curves``: name -> (T,) mean error per predicted frame.
    """
    plt = _pyplot()
    colours = _colours(list(curves))
    figure, axis = plt.subplots(figsize=(8, 4))
    for name, curve in curves.items():
        milliseconds = 1000.0 * (np.arange(len(curve)) + 1) / fps
        axis.plot(milliseconds, curve, marker='.', color=colours[name], label=name)
    axis.set_xlabel('time after the last seed frame (ms)')
    axis.set_ylabel('MPJPE (mm)')
    axis.set_title(title)
    axis.set_ylim(bottom=0)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    return _save(figure, path)


def error_timeline_figure(path, series: dict, labels=(), title: str = 'error over the recording') -> Path:
    """Plot errors over recording time; save a PNG.

    ``series``: name -> (times (K,) s, errors (K,) mm); ``labels``: (time s, label) marks.
    """
    plt = _pyplot()
    colours = _colours(list(series))
    figure, axis = plt.subplots(figsize=(10, 3.6))
    for name, (times, values) in series.items():
        times, values = np.asarray(times, dtype=np.float64), np.asarray(values, dtype=np.float64)
        if len(times) > 2:          # no line across a gap (frames without ground truth)
            steps = np.diff(times)
            breaks = np.flatnonzero(steps > 5.0 * np.median(steps)) + 1
            times, values = np.insert(times, breaks, np.nan), np.insert(values, breaks, np.nan)
        axis.plot(times, values, marker='.' if len(times) < 100 else None, linewidth=1.0,
                  color=colours[name], label=name)
    for seconds, label in labels:
        axis.axvline(seconds, color='0.6', linestyle=':', linewidth=1.0)
        axis.text(seconds, axis.get_ylim()[1], f' {label}', fontsize=7, va='top', color='0.35')
    axis.set_xlabel('recording time (s)')
    axis.set_ylabel('MPJPE (mm)')
    axis.set_title(title)
    axis.set_ylim(bottom=0)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    return _save(figure, path)
