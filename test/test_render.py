"""The one stick-figure renderer (demo GIF, report strips and GIFs, training samples)."""
import numpy as np
import pytest
from PIL import Image

from motion_synth_node import render
from motion_synth_node.skeleton import Skeleton

# pelvis, chest, left/right hip and foot: left limbs blue, right orange, spine grey
SKELETON = Skeleton(joint_names=('pelvis', 'chest', 'left_hip', 'left_foot', 'right_hip', 'right_foot'),
                    parents=(-1, 0, 0, 2, 0, 4), mirror_pairs=((2, 4), (3, 5)))


def _walk(frames=12):
    pose = np.array([[0, 0, 0.9], [0, 0, 1.4], [0, 0.1, 0.9], [0.1, 0.1, 0.0], [0, -0.1, 0.9],
                     [-0.1, -0.1, 0.0]])
    motion = np.repeat(pose[None], frames, axis=0).astype(np.float32)
    motion[..., 0] += np.arange(frames)[:, None] * 0.05          # walking forwards
    return motion


def _has_colour(image, colour, tolerance=40):
    rgb = np.asarray(image.convert('RGB')).astype(int)
    target = np.array(Image.new('RGB', (1, 1), colour).getpixel((0, 0)))
    return bool((np.abs(rgb - target).max(axis=-1) < tolerance).sum() > 5)


def test_bones_are_coloured_by_side():
    assert render.bone_colours(SKELETON) == [render.CENTRE_COLOUR, render.LEFT_COLOUR, render.LEFT_COLOUR,
                                             render.RIGHT_COLOUR, render.RIGHT_COLOUR]


def test_pose_strip_draws_every_row_with_both_sides(tmp_path):
    path = render.pose_strip(tmp_path / 'strip.png', {'a': _walk(), 'b': _walk(30)}, SKELETON, fps=10.0,
                             poses=4, title='t', seed_frames=3)
    with Image.open(path) as image:
        assert image.width > 200 and image.height > 200
        assert _has_colour(image, '#1f77b4') and _has_colour(image, '#ff7f0e')   # tab:blue, tab:orange


def test_animation_has_one_frame_per_drawn_pose_and_follows_the_motion(tmp_path):
    motion = _walk(12)
    titles = [f'{k}' for k in range(0, 12, 2)]
    path = render.animate(tmp_path / 'a.gif', motion, SKELETON, titles, every=2, gif_fps=5, ghost=motion[:3])
    with Image.open(path) as gif:
        assert gif.n_frames == 6 and gif.info['duration'] == 200
        frames = []
        for index in range(gif.n_frames):
            gif.seek(index)
            frames.append(np.asarray(gif.convert('RGB')).astype(int))
    # the camera follows the root, so the floor grid slides from frame to frame
    assert all(np.abs(a - b).sum() > 0 for a, b in zip(frames, frames[1:], strict=False))
    with pytest.raises(ValueError, match='titles'):
        render.animate(tmp_path / 'b.gif', motion, SKELETON, titles[:2], every=2)
