"""Stick figures of motion: the one renderer of the demo GIF, the report and the training samples.

Motion is (T, J, 3) metres, REP-103 (x forward, y left, z up, floor at z = 0).
Bones of left limbs are blue, right limbs orange, the rest dark grey (from
``Skeleton.mirror_pairs``), in every view. Two views:

- :func:`pose_strip`: rows of poses seen from the side (x across, z up), each
  pose centred on its own root, time under each pose, a floor line, one fixed
  height range for all rows (a strip shows posture, not where the body went);
- :func:`animate`: a 3D GIF whose 2 m view box follows the root, with a floor
  grid fixed to the world (it slides when the body moves), the root's trail on
  the floor over the last 3 s, a per-frame title, optionally the real motion
  beside it in grey.

matplotlib with the Agg backend (no display needed); GIFs through pillow.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

LEFT_COLOUR, RIGHT_COLOUR, CENTRE_COLOUR, GHOST_COLOUR = 'tab:blue', 'tab:orange', '0.25', '0.65'
FLOOR_COLOUR = '0.8'


def pyplot():
    """Return ``matplotlib.pyplot`` on the Agg backend."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def bone_colours(skeleton) -> list[str]:
    """Return one colour per bone of ``skeleton.bones``: left limbs, right limbs, the rest."""
    left = {pair[0] for pair in skeleton.mirror_pairs}
    right = {pair[1] for pair in skeleton.mirror_pairs}
    return [LEFT_COLOUR if child in left else RIGHT_COLOUR if child in right else CENTRE_COLOUR
            for _, child in skeleton.bones]


def height_range(poses: np.ndarray) -> tuple[float, float]:
    """Return (low, high) z limits covering poses (..., J, 3) and the floor, at least 2 m tall."""
    low = min(0.0, float(np.min(poses[..., 2])))
    high = max(low + 2.0, float(np.max(poses[..., 2])) + 0.1)
    return low, high


def _legend(figure, top: bool = True):
    """Name the bone colours in the figure's upper (or lower) left corner (plain text: cheap to redraw)."""
    inch = 1.0 / figure.get_figwidth()
    for offset, (name, colour) in enumerate((('left', LEFT_COLOUR), ('right', RIGHT_COLOUR))):
        figure.text((0.08 + 0.4 * offset) * inch, 0.99 if top else 0.01, name, color=colour, fontsize=8,
                    fontweight='bold', ha='left', va='top' if top else 'bottom')


def draw_side_view(axis, pose: np.ndarray, skeleton, offset: float = 0.0, linewidth: float = 1.5,
                   alpha: float = 1.0, colours: list[str] | None = None):
    """Draw one pose (J, 3) from the side on a 2-D axis: x relative to the root (+ ``offset``), z up."""
    points = np.stack([pose[:, 0] - pose[0, 0] + offset, pose[:, 2]], axis=-1)
    for (parent, child), colour in zip(skeleton.bones, colours or bone_colours(skeleton), strict=True):
        axis.plot(points[[parent, child], 0], points[[parent, child], 1], color=colour,
                  linewidth=linewidth, alpha=alpha, solid_capstyle='round')


def pose_strip(path, rows: dict, skeleton, fps: float, seconds: float | None = None, poses: int = 10,
               title: str = '', seed_frames: int = 0, dpi: int = 90) -> Path:
    """Draw rows of side-view poses sampled evenly over ``seconds`` of motion; save a PNG.

    Args:
        path: output PNG.
        rows: row name -> (T, J, 3) motion; a row shorter than ``seconds`` (or
            any row when ``seconds`` is None) is sampled over its own length.
        skeleton: for the bones and their left/right colours.
        fps: frames per second (time under each pose).
        seconds: time span sampled.
        poses: poses per row.
        title: figure title.
        seed_frames: poses of the first ``seed_frames`` frames are drawn faded and
            a dashed line marks where generation starts.
        dpi: resolution.

    """
    plt = pyplot()
    spacing, row_inches = 1.0, 1.4
    picks = {}
    for name, motion in rows.items():
        frames = len(motion) if seconds is None else min(len(motion), int(round(seconds * fps)))
        picks[name] = np.linspace(0, frames - 1, poses).round().astype(int)
    low, high = height_range(np.concatenate([rows[name][frames] for name, frames in picks.items()]))
    width = row_inches * ((poses - 1) * spacing + 1.2) / (high - low + 0.2)   # equal x and z scales
    figure, axes = plt.subplots(len(rows), 1, figsize=(width + 0.6, (row_inches + 0.25) * len(rows) + 0.8),
                                squeeze=False)
    colours = bone_colours(skeleton)
    for axis, (name, motion) in zip(axes[:, 0], rows.items(), strict=True):
        below = min(0.0, float(motion[picks[name]][..., 2].min())) - 0.03     # time under the row's poses
        for column, frame in enumerate(picks[name]):
            draw_side_view(axis, motion[frame], skeleton, column * spacing,
                           alpha=0.4 if frame < seed_frames else 1.0, colours=colours)
            axis.text(column * spacing, below, f'{frame / fps:.1f}s', ha='center', va='top', fontsize=7)
        generated = np.flatnonzero(picks[name] >= seed_frames)
        if seed_frames and 0 < len(generated) and generated[0] > 0:
            axis.axvline((generated[0] - 0.5) * spacing, color='0.5', linestyle='--', linewidth=0.8)
        axis.set_title(name, loc='left', fontsize=8)
        axis.axhline(0.0, color=FLOOR_COLOUR, linewidth=0.8, zorder=0)
        axis.set_aspect('equal')
        axis.set_xlim(-0.6, (poses - 1) * spacing + 0.6)
        axis.set_ylim(low - 0.2, high)
        axis.set_xticks([])
        axis.set_yticks([])
        for spine in axis.spines.values():
            spine.set_visible(False)
    if title:
        figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    _legend(figure)
    return save_figure(figure, path, dpi)


def animate(path, motion: np.ndarray, skeleton, titles, every: int = 1, gif_fps: float = 10.0,
            ghost: np.ndarray | None = None, dpi: int = 72) -> Path:
    """Write an animated GIF of ``motion`` (T, J, 3) as a 3D stick figure, the camera following the root.

    Args:
        path: output GIF.
        motion: (T, J, 3) metres.
        skeleton: bones and left/right colours.
        titles: one title per drawn frame (``len(range(0, T, every))`` strings).
        every: draw every ``every``-th frame.
        gif_fps: frame rate of the GIF.
        ghost: optional (T', J, 3) real motion, looped, drawn in grey 1.2 m to
            the figure's right, following it (its own ground position removed).
        dpi: resolution.

    """
    from mpl_toolkits.mplot3d.art3d import Line3DCollection
    from PIL import Image

    plt = pyplot()
    frames = list(range(0, len(motion), every))
    if len(titles) != len(frames):
        raise ValueError(f'{len(titles)} titles for {len(frames)} drawn frames')
    side = 1.2 if ghost is not None else 0.0            # the ghost stands at y - side
    figure = plt.figure(figsize=(4.0 + 1.5 * (side > 0), 4.0), dpi=dpi)
    axes = figure.add_subplot(projection='3d')
    figure.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.92)
    low, high = height_range(motion if ghost is None else np.concatenate([motion, ghost]))
    axes.set_box_aspect((2.0, 2.0 + side, high - low), zoom=1.25)
    axes.set_axis_off()            # no ticks or panes (they cost most of the drawing time)
    axes.view_init(elev=15, azim=-60)
    # one collection per kind of line: drawing cost grows with artists, not segments
    floor = axes.add_collection3d(Line3DCollection([], colors=FLOOR_COLOUR, linewidths=0.8), autolim=False)
    trail, = axes.plot([], [], [], color='0.6', linewidth=1.0)
    ghost_bones = axes.add_collection3d(Line3DCollection([], colors=GHOST_COLOUR, linewidths=2.5),
                                      autolim=False)
    bones = axes.add_collection3d(Line3DCollection([], colors=bone_colours(skeleton), linewidths=2.5),
                                autolim=False)
    title = axes.set_title('', fontsize=10)
    _legend(figure, top=False)                        # a long frame title spans the top
    pairs = np.array(skeleton.bones, dtype=int).reshape(-1, 2)
    roots = motion[frames, 0]
    history = int(round(3.0 * gif_fps))
    images = []
    for index, frame in enumerate(frames):
        positions = motion[frame]
        centre = positions[0]
        x_range = (centre[0] - 1.0, centre[0] + 1.0)
        y_range = (centre[1] - 1.0 - side, centre[1] + 1.0)
        axes.set_xlim(*x_range)
        axes.set_ylim(*y_range)
        axes.set_zlim(low, high)
        floor.set_segments([[(x, y_range[0], 0.0), (x, y_range[1], 0.0)] for x in _grid(x_range)]
                           + [[(x_range[0], y, 0.0), (x_range[1], y, 0.0)] for y in _grid(y_range)])
        bones.set_segments(positions[pairs])
        if ghost is not None:
            pose = ghost[frame % len(ghost)]
            shift = np.array([pose[0, 0] - centre[0], pose[0, 1] - centre[1] + side, 0.0])
            ghost_bones.set_segments((pose - shift)[pairs])
        path_so_far = roots[max(0, index - history):index + 1]
        inside = ((np.abs(path_so_far[:, 0] - centre[0]) <= 1.0) & (path_so_far[:, 1] >= y_range[0])
                  & (path_so_far[:, 1] <= y_range[1]))
        trail.set_data_3d(path_so_far[inside, 0], path_so_far[inside, 1], np.zeros(int(inside.sum())))
        title.set_text(titles[index])
        figure.canvas.draw()
        images.append(Image.fromarray(np.asarray(figure.canvas.buffer_rgba())).convert('RGB'))
    plt.close(figure)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / gif_fps)), loop=0)
    return path


def _grid(limits: tuple[float, float], step: float = 0.5) -> np.ndarray:
    """Return the multiples of ``step`` strictly inside ``limits`` (floor grid lines)."""
    return np.arange(np.floor(limits[0] / step) + 1, np.ceil(limits[1] / step)) * step


def save_figure(figure, path, dpi: int = 90) -> Path:
    """Save ``figure`` as ``path`` (parents created) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=dpi)
    pyplot().close(figure)
    return path
