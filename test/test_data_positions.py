"""Bring-your-own-data CSV/NPZ + skeleton JSON: round trips, axes/units, bad input."""
import json

import numpy as np
import pytest

from motion_synth_node.data import load_clips
from motion_synth_node.data.positions import load_positions, save_positions
from motion_synth_node.data.prepared import prepare_dataset
from motion_synth_node.errors import MotionDataError
from motion_synth_node.skeleton_messages import coordinate_names


@pytest.fixture(scope='module')
def walk():
    return next(c for c in load_clips(['pybullet']) if c.take == 'humanoid3d_walk')


@pytest.mark.parametrize('suffix', ['.csv', '.npz'])
def test_round_trip_of_a_real_clip(tmp_path, walk, suffix):
    path = save_positions(walk, tmp_path / f'walk_take{suffix}')
    assert (tmp_path / 'walk_take.skeleton.json').is_file()
    clip = load_positions(path)
    np.testing.assert_allclose(clip.positions, walk.positions, atol=1e-6)
    assert clip.skeleton == walk.skeleton and clip.fps == walk.fps
    assert clip.label == 'walk' and clip.cyclic and clip.take == 'walk_take'
    again = load_clips([tmp_path])  # a folder: the skeleton JSON is not taken for a motion file
    assert len(again) == 1 and again[0].skeleton == walk.skeleton


def _skeleton(tmp_path, **extra):
    description = {'joint_names': ['pelvis', 'head', 'l_hip', 'r_hip'], 'parents': [-1, 0, 0, 0], **extra}
    (tmp_path / 'skeleton.json').write_text(json.dumps(description))


def test_csv_in_centimetres_y_up_with_uneven_times(tmp_path):
    _skeleton(tmp_path, scale=0.01, up='y', forward='z', label='stand')
    rows = ['time,pelvis/x,pelvis/y,pelvis/z,head/x,head/y,head/z,'
            'l_hip_x,l_hip_y,l_hip_z,r_hip/x,r_hip/y,r_hip/z']
    for t in (0.0, 0.1, 0.3, 0.4):  # one frame missing: resampled to 0.1 s steps
        rows.append(f'{t},0,90,{100 * t},0,170,{100 * t},10,90,{100 * t},-10,90,{100 * t}')
    (tmp_path / 'session.csv').write_text('\n'.join(rows) + '\n')
    clip = load_positions(tmp_path / 'session.csv')
    assert clip.fps == pytest.approx(10.0) and clip.num_frames == 5 and clip.label == 'stand'
    np.testing.assert_allclose(clip.positions[:, 1], [[0.1 * k, 0, 1.7] for k in range(5)], atol=1e-6)
    np.testing.assert_allclose(clip.positions[0, 2], [0, 0.1, 0.9], atol=1e-6)  # left hip on +y
    names = clip.skeleton.joint_names
    assert [(names[a], names[b]) for a, b in clip.skeleton.mirror_pairs] == [('l_hip', 'r_hip')]
    assert clip.skeleton.heading_joints == (2, 3)


def test_a_folder_of_own_data_prepares_into_windows(tmp_path, walk):
    for k in range(3):
        moved = walk.with_positions(walk.positions + np.float32(k))
        save_positions(moved, tmp_path / 'walk' / f'walk{k}.npz')
    config = {'sources': [str(tmp_path / 'walk')], 'rollout_windows': 1, 'stride': 4,
              'split': {'held_out_takes': {'val': [], 'test': []}}}
    dataset = prepare_dataset(config, progress=False)
    assert dataset.label_names == ['walk']
    assert len(dataset.split('test')) > 0 and len(dataset.split('val')) > 0  # three takes: one each
    assert dataset.split('train').windows.shape[1:] == (60, 15, 3)


BAD_CSV = {
    'unknown_joint.csv': ('pelvis/x,pelvis/y,pelvis/z,tail/x\n0,0,0,0\n', "unknown joint 'tail'"),
    'missing_joint.csv': ('pelvis/x,pelvis/y,pelvis/z\n0,0,0\n', 'no columns for joints'),
    'header_only.csv': ('pelvis/x,pelvis/y,pelvis/z\n', 'no frames'),
    'empty.csv': ('', 'empty file'),
    'truncated.csv': None,
    'nan.csv': None,
    'words.csv': None,
    'bad_column.csv': ('pelvis.x\n0\n', 'not <joint>/x'),
}
FULL_HEADER = ','.join(coordinate_names(['pelvis', 'head', 'l_hip', 'r_hip']))


@pytest.mark.parametrize('name', sorted(BAD_CSV))
def test_bad_csv_files_name_file_and_problem(tmp_path, name):
    _skeleton(tmp_path, fps=30)
    row = ','.join(['0.5'] * 12)
    text, message = BAD_CSV[name] or {
        'truncated.csv': (f'{FULL_HEADER}\n{row}\n{row[:9]}', 'line 3 has'),
        'nan.csv': (f'{FULL_HEADER}\n{row}\n{row.replace("0.5", "nan", 1)}\n', 'NaN'),
        'words.csv': (f'{FULL_HEADER}\n{row.replace("0.5", "abc", 1)}\n', 'non-numeric'),
    }[name]
    (tmp_path / name).write_text(text)
    with pytest.raises(MotionDataError, match=message) as caught:
        load_positions(tmp_path / name)
    assert name in str(caught.value)


def test_bad_npz_and_skeleton_files(tmp_path, walk):
    path = save_positions(walk, tmp_path / 'walk.npz')
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(MotionDataError, match='walk.npz: cannot read NPZ'):
        load_positions(path)
    np.savez(tmp_path / 'walk.npz', positions=walk.positions[:, :14], fps=30.0)
    with pytest.raises(MotionDataError, match='14 joints in the data, 15'):
        load_positions(path)
    np.savez(tmp_path / 'walk.npz', positions=walk.positions, joint_names=np.array(['tail'] * 15))
    with pytest.raises(MotionDataError, match='unknown joints'):
        load_positions(path)
    np.savez(tmp_path / 'walk.npz', positions=np.zeros((0, 15, 3)), fps=30.0)
    with pytest.raises(MotionDataError, match='no frames'):
        load_positions(path)
    np.savez(tmp_path / 'walk.npz', positions=np.array([[[1, 2]]], dtype=object))
    with pytest.raises(MotionDataError, match='walk.npz'):
        load_positions(path)
    np.savez(tmp_path / 'lonely.npz', positions=walk.positions)
    (tmp_path / 'walk.skeleton.json').unlink()
    with pytest.raises(MotionDataError, match='lonely.npz: no skeleton description'):
        load_positions(tmp_path / 'lonely.npz')
    (tmp_path / 'skeleton.json').write_text('{"joint_names": ["a", "b"], "parents": [-1, 5]}')
    with pytest.raises(MotionDataError, match='skeleton.json: bad skeleton'):
        load_positions(tmp_path / 'lonely.npz')
    (tmp_path / 'skeleton.json').write_text(
        '{"joint_names": ["a"], "parents": [-1], "mirror_pairs": [["a", "z"]]}')
    with pytest.raises(MotionDataError, match="unknown joint 'z'"):
        load_positions(tmp_path / 'lonely.npz')
    (tmp_path / 'skeleton.json').write_text('{"joint_names": ["a"], "parents": [-1]}')
    np.savez(tmp_path / 'lonely.npz', positions=np.zeros((3, 1, 3)))
    with pytest.raises(MotionDataError, match='no frame rate'):
        load_positions(tmp_path / 'lonely.npz')


def test_no_mirroring_without_left_right_pairs(tmp_path, walk):
    from motion_synth_node.skeleton import Skeleton
    plain = Skeleton([f'j{i}' for i in range(15)], walk.skeleton.parents)
    for k in range(2):
        save_positions(walk.with_positions(walk.positions, skeleton=plain), tmp_path / f'walk{k}.npz')
    dataset = prepare_dataset({'sources': [str(tmp_path)], 'rollout_windows': 1}, progress=False)
    assert not dataset.split('train').mirrored.any()
    assert 'mirror augmentation skipped' in ' '.join(dataset.meta['split']['notes'])
    # labels that differ only in case stay two classes, and the notes say so
    dataset = prepare_dataset({'sources': [str(tmp_path)], 'rollout_windows': 1,
                               'labels': {'walk0': 'Walk', 'walk1': 'walk'}}, progress=False)
    assert dataset.label_names == ['Walk', 'walk']
    notes = ' '.join(dataset.meta['split']['notes'])
    assert 'labels Walk, walk differ only in case: they are 2 classes' in notes
