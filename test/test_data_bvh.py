"""BVH loader on files the tests write with known joint positions (any skeleton, rate, channel order)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from motion_synth_node.data import load_clips
from motion_synth_node.data.bvh import axes_rotation, bvh_scale_guess, guess_scale, load_bvh
from motion_synth_node.data.canonical import heading_frame, mirror
from motion_synth_node.errors import MotionDataError

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
  JOINT LeftUpLeg
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -40 0
    }
  }
  JOINT RightUpLeg
  {
    OFFSET -10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -40 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.05
0 90 0 0 0 0 0 0 0 0 0 0 0 0 0
100 90 50 0 0 90 90 0 0 0 0 0 0 0 0
"""


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_small_bvh_gives_hand_computed_positions_in_rep103_metres(tmp_path):
    clip = load_bvh(_write(tmp_path, 'walk_01.bvh', SMALL), scale=0.01)
    assert clip.skeleton.joint_names == ('Hips', 'Spine', 'Spine_end', 'LeftUpLeg', 'LeftUpLeg_end',
                                         'RightUpLeg', 'RightUpLeg_end')
    assert clip.skeleton.parents == (-1, 0, 1, 0, 3, 0, 5)
    assert clip.fps == pytest.approx(20.0) and clip.label == 'walk' and clip.take == 'walk_01'

    def rep(x, y, z):  # BVH (x left, y up, z forward) units -> REP-103 metres
        return [z * 0.01, x * 0.01, y * 0.01]

    expected0 = [rep(0, 90, 0), rep(0, 100, 0), rep(0, 105, 0), rep(10, 90, 0), rep(10, 50, 0),
                 rep(-10, 90, 0), rep(-10, 50, 0)]
    np.testing.assert_allclose(clip.positions[0], expected0, atol=1e-6)
    # frame 1: root at (100, 90, 50) turned 90 deg about y; Spine turned 90 deg about z
    expected1 = [rep(100, 90, 50), rep(100, 100, 50), rep(100, 100, 55), rep(100, 90, 40),
                 rep(100, 50, 40), rep(100, 90, 60), rep(100, 50, 60)]
    np.testing.assert_allclose(clip.positions[1], expected1, atol=1e-6)
    names = clip.skeleton.joint_names
    assert {(names[a], names[b]) for a, b in clip.skeleton.mirror_pairs} == {
        ('LeftUpLeg', 'RightUpLeg'), ('LeftUpLeg_end', 'RightUpLeg_end')}
    assert clip.skeleton.heading_joints == (names.index('LeftUpLeg'), names.index('RightUpLeg'))
    _, yaw = heading_frame(clip.positions, clip.skeleton)
    np.testing.assert_allclose(yaw, [0.0, np.pi / 2], atol=1e-6)  # faces +x (BVH +z), then turns left
    twice = mirror(mirror(clip.positions, clip.skeleton), clip.skeleton)
    np.testing.assert_array_equal(twice, clip.positions)
    no_ends = load_bvh(tmp_path / 'walk_01.bvh', scale=0.01, end_sites=False)
    assert no_ends.skeleton.num_joints == 4


def _random_bvh(rng, joints, frames, fps, units):
    """Return (BVH text, joint names, parents, expected positions (F, J, 3) in BVH units)."""
    names = ['Root'] + [f'J{i}' for i in range(1, joints)]
    parents = [-1] + [int(rng.integers(0, i)) for i in range(1, joints)]
    offsets = rng.normal(0, 20 * units, (joints, 3))
    orders = [''.join(rng.permutation(list('XYZ'))) for _ in range(joints)]
    angles = rng.uniform(-90, 90, (frames, joints, 3))
    root_position = rng.normal(0, 50 * units, (frames, 3))
    children = {j: [c for c in range(joints) if parents[c] == j] for j in range(joints)}
    lines = ['HIERARCHY']

    def emit(j, depth):
        pad = '  ' * depth
        lines.append(f'{pad}{"ROOT" if j == 0 else "JOINT"} {names[j]}')
        lines.append(pad + '{')
        lines.append(f'{pad}  OFFSET {" ".join(f"{v:.6f}" for v in offsets[j])}')
        rotation = ' '.join(f'{axis}rotation' for axis in orders[j])
        position = 'Xposition Yposition Zposition ' if j == 0 else ''
        lines.append(f'{pad}  CHANNELS {6 if j == 0 else 3} {position}{rotation}')
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            lines.extend([f'{pad}  End Site', pad + '  {', f'{pad}    OFFSET 0 {5 * units} 0', pad + '  }'])
        lines.append(pad + '}')

    emit(0, 0)
    dfs = []

    def order(j):
        dfs.append(j)
        for c in children[j]:
            order(c)

    order(0)
    lines += ['MOTION', f'Frames: {frames}', f'Frame Time: {1.0 / fps:.8f}']
    for f in range(frames):
        values = []
        for j in dfs:
            if j == 0:
                values += list(root_position[f])
            values += [angles[f, j, 'XYZ'.index(axis)] for axis in orders[j]]
        lines.append(' '.join(f'{v:.6f}' for v in values))
    # independent forward kinematics (scipy, intrinsic Euler in channel order)
    world_rot = [None] * joints
    expected = np.zeros((frames, joints, 3))
    for j in dfs:
        local = Rotation.from_euler(orders[j], [[angles[f, j, 'XYZ'.index(a)] for a in orders[j]]
                                                for f in range(frames)], degrees=True)
        if j == 0:
            expected[:, 0] = root_position
            world_rot[0] = local
        else:
            p = parents[j]
            expected[:, j] = expected[:, p] + world_rot[p].apply(offsets[j])
            world_rot[j] = world_rot[p] * local
    return '\n'.join(lines) + '\n', [names[j] for j in dfs], expected[:, dfs]


@pytest.mark.parametrize(('joints', 'fps', 'units', 'unit_scale'),
                         [(23, 120.0, 1.0, 0.01), (5, 24.0, 0.01, 1.0), (40, 60.0, 10.0, 0.001)])
def test_random_skeletons_any_joint_count_rate_and_units(tmp_path, joints, fps, units, unit_scale):
    rng = np.random.default_rng(joints)
    text, dfs_names, expected = _random_bvh(rng, joints, 12, fps, units * 4.0)
    path = _write(tmp_path, 'take.bvh', text)
    clip = load_bvh(path, scale=unit_scale, end_sites=False)
    assert clip.skeleton.joint_names == tuple(dfs_names) and clip.fps == pytest.approx(fps, rel=1e-6)
    rep = expected @ axes_rotation('y', 'z').T * unit_scale
    np.testing.assert_allclose(clip.positions, rep, atol=2e-5 * max(1.0, np.abs(rep).max()))
    with_ends = load_bvh(path, scale=unit_scale)
    assert with_ends.skeleton.num_joints > joints
    parents = with_ends.skeleton.parents
    assert all(parents[i] < i for i in range(1, len(parents)))


def test_unit_guess_from_skeleton_size(tmp_path):
    assert guess_scale(1.75) == 1.0
    assert guess_scale(172.0) == 0.01
    assert guess_scale(1700.0) == 0.001
    assert guess_scale(68.0) == 0.0254
    human_cm = SMALL.replace('0 -40 0', '0 -80 0').replace('OFFSET 0 5 0', 'OFFSET 0 70 0')
    path = _write(tmp_path, 'cm.bvh', human_cm)
    assert bvh_scale_guess(path) == (0.01, 'cm')
    clip = load_bvh(path)
    assert 1.0 < clip.positions[0, :, 2].max() < 2.0  # metres


def test_load_clips_dispatches_bvh_and_directories(tmp_path):
    folder = tmp_path / 'mocap'
    folder.mkdir()
    _write(folder, 'run_02.bvh', SMALL)
    _write(folder, 'jump.bvh', SMALL)
    clips = load_clips([folder], bvh_scale=0.01)
    assert [c.label for c in clips] == ['jump', 'run']
    assert clips[0].positions.shape == (2, 7, 3)


BAD = {
    'truncated_frames.bvh': (SMALL.rsplit('\n', 2)[0] + '\n', 'truncated: the header says 2 frames'),
    'truncated_hierarchy.bvh': (''.join(SMALL.splitlines(True)[:14]), 'truncated or malformed hierarchy'),
    'no_frames.bvh': (SMALL.split('Frames:')[0] + 'Frames: 0\nFrame Time: 0.05\n', 'no frames'),
    'bad_rate.bvh': (SMALL.replace('Frame Time: 0.05', 'Frame Time: 0'), 'Frame Time must be positive'),
    'short_row.bvh': (SMALL.replace('100 90 50 0 0 90', '100 90 50 0 90'), '14 values'),
    'text_row.bvh': (SMALL.replace('100 90 50', '100 abc 50'), 'non-numeric'),
    'nan_row.bvh': (SMALL.replace('100 90 50', '100 nan 50'), 'NaN'),
    'not_bvh.bvh': ('hello world\n', 'not a BVH file'),
    'bad_channels.bvh': (SMALL.replace('CHANNELS 3 Zrotation Xrotation Yrotation', 'CHANNELS 4 Zrotation', 1),
                         'CHANNELS says 4'),
    'empty.bvh': ('', 'not a BVH file'),
    'odd_channel.bvh': (SMALL.replace('Xrotation Yrotation', 'Xrotation Wrot', 1),
                        "joint 'Hips' has unknown channel 'Wrot'"),
}


@pytest.mark.parametrize('name', sorted(BAD))
def test_bad_bvh_files_raise_errors_naming_file_and_problem(tmp_path, name):
    text, message = BAD[name]
    path = _write(tmp_path, name, text)
    with pytest.raises(MotionDataError, match=message) as caught:
        load_bvh(path, scale=0.01)
    assert name in str(caught.value)
