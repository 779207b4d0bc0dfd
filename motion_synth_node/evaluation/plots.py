"""Figures of the report: mean-angle curves (Fig. 2) and energy; stick figures are in ``render``.

matplotlib with the Agg backend (no display needed).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from motion_synth_node.render import pyplot as _pyplot
from motion_synth_node.render import save_figure as _save

TRUTH_COLOUR = 'black'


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
    return _save_error_figure(figure, axis, path, 'time after the last seed frame (ms)', title)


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
    return _save_error_figure(figure, axis, path, 'recording time (s)', title)


def _save_error_figure(figure, axis, path, xlabel: str, title: str) -> Path:
    """Label an MPJPE-over-time axis (mm from 0, grid, legend) and save its figure as a PNG."""
    axis.set_xlabel(xlabel)
    axis.set_ylabel('MPJPE (mm)')
    axis.set_title(title)
    axis.set_ylim(bottom=0)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    return _save(figure, path)
