"""Bad input in the data layer: clear errors naming the file (or config key) and the problem."""
import json

import numpy as np
import pytest

from motion_synth_node.cli import main
from motion_synth_node.data.config import apply_overrides, load_data_config
from motion_synth_node.data.loaders import load_clips
from motion_synth_node.data.positions import load_positions
from motion_synth_node.errors import ConfigError, MotionDataError
from motion_synth_node.skeleton_messages import coordinate_names

NAMES = ['pelvis', 'head', 'l_hip', 'r_hip']
ROW = '0,0,0.9,0,0,1.7,0,0.1,0.9,0,-0.1,0.9'


def _csv(folder, stem, frames=40, **skeleton):
    """Write ``stem.csv`` (a standing pose, no time column) and ``stem.skeleton.json`` under ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    header = ','.join(coordinate_names(NAMES))
    (folder / f'{stem}.csv').write_text('\n'.join([header] + [ROW] * frames) + '\n')
    description = {'joint_names': NAMES, 'parents': [-1, 0, 0, 0], 'fps': 30, **skeleton}
    (folder / f'{stem}.skeleton.json').write_text(json.dumps(description))
    return folder / f'{stem}.csv'


BAD_SKELETON_FIELDS = [
    ({'fps': 'thirty'}, "fps must be a positive number, got 'thirty'"),
    ({'fps': -30}, 'fps must be a positive number, got -30'),
    ({'fps': float('inf')}, 'fps must be a positive number'),
    ({'fps': True}, 'fps must be a positive number'),
    ({'scale': 'cm'}, "scale must be a positive number, got 'cm'"),
    ({'scale': 0}, 'scale must be a positive number, got 0'),
    ({'up': 'w'}, "up must be x, y or z with an optional sign, got 'w'"),
    ({'forward': 3}, 'forward must be x, y or z'),
    ({'up': 'x'}, "up 'x' and forward 'x' must be different axes"),
    ({'cyclic': 'no'}, "cyclic must be true or false, got 'no'"),
    ({'label': 7}, 'label must be a non-empty string'),
    ({'joint_names': 'pelvis'}, 'joint_names must be a non-empty list of strings'),
    ({'parents': [-1, 0, 0.5, 0]}, 'parents must be a list of joint indices'),
    ({'mirror_pairs': [['l_hip']]}, 'mirror_pairs must be pairs of two joints'),
    ({'mirror_pairs': [['l_hip', None]]}, 'mirror_pairs entries must be joint names or indices'),
    ({'heading_joints': [2, 9]}, 'heading_joints joint index 9 is out of range'),
]


@pytest.mark.parametrize(('fields', 'message'), BAD_SKELETON_FIELDS, ids=lambda v: str(v)[:30])
def test_bad_skeleton_json_fields_name_the_file_and_the_field(tmp_path, fields, message):
    path = _csv(tmp_path, 'badfield', **fields)
    with pytest.raises(MotionDataError, match=message) as caught:
        load_positions(path)
    assert str(caught.value).startswith(f'{tmp_path / "badfield.skeleton.json"}: ')


def test_a_valid_skeleton_json_still_loads(tmp_path):
    clip = load_positions(_csv(tmp_path, 'fine', fps=25, scale=0.5, forward='-x', cyclic=True, label='stand'))
    assert clip.fps == 25.0 and clip.cyclic is True and clip.label == 'stand'
    np.testing.assert_allclose(clip.positions[0, 1], [0, 0, 0.85], atol=1e-6)   # head: 1.7 units of 0.5 m
    np.testing.assert_allclose(clip.positions[0, 2], [0, -0.05, 0.45], atol=1e-6)  # forward -x: y flips
    with pytest.raises(MotionDataError, match='no frame rate'):   # null fps: as if absent
        load_positions(_csv(tmp_path, 'nofps', fps=None))


@pytest.mark.parametrize(('fps', 'message'), [(np.array('thirty'), '"fps" must be one positive number'),
                                              (np.array([30.0, 31.0]), '"fps" must be one positive number'),
                                              (np.float64(-30), '"fps" must be a positive number')])
def test_bad_npz_fps_is_a_clean_error(tmp_path, fps, message):
    (tmp_path / 'skeleton.json').write_text(json.dumps({'joint_names': ['a', 'b'], 'parents': [-1, 0]}))
    np.savez(tmp_path / 'clip.npz', positions=np.zeros((5, 2, 3)), fps=fps)
    with pytest.raises(MotionDataError, match=message) as caught:
        load_positions(tmp_path / 'clip.npz')
    assert 'clip.npz' in str(caught.value)


def test_inspect_reports_the_bad_file_and_goes_on(tmp_path, capsys):
    _csv(tmp_path, 'good')
    _csv(tmp_path, 'badfps', fps='thirty')
    assert main(['data', 'inspect', str(tmp_path)]) == 1
    captured = capsys.readouterr()
    assert 'label: good  take: good' in captured.out and '1 clips' in captured.out
    assert f"{tmp_path / 'badfps.skeleton.json'}: fps must be a positive number, got 'thirty'" in captured.err
    assert '1 of 2 files could not be read' in captured.err and 'Traceback' not in captured.err
    assert main(['data', 'inspect', str(tmp_path), '--json']) == 1
    entries = json.loads(capsys.readouterr().out)
    assert [('error' in entry) for entry in entries] == [True, False]


def test_inspect_goes_on_after_an_unexpected_loader_error(tmp_path, capsys, monkeypatch):
    from motion_synth_node.data import loaders
    _csv(tmp_path, 'good')
    _csv(tmp_path, 'odd')
    real = loaders.load_clip

    def flaky(path, **kwargs):
        if 'odd' in str(path):
            raise ValueError('a loader bug')
        return real(path, **kwargs)

    monkeypatch.setattr(loaders, 'load_clip', flaky)
    assert main(['data', 'inspect', str(tmp_path)]) == 1
    captured = capsys.readouterr()
    assert 'label: good' in captured.out
    assert 'odd.csv: unexpected ValueError: a loader bug' in captured.err


def test_prepare_names_the_bad_file(tmp_path, capsys):
    _csv(tmp_path / 'clips', 'good')
    _csv(tmp_path / 'clips', 'badscale', scale='cm')
    config = tmp_path / 'own.yaml'
    config.write_text('sources: [clips]\nrollout_windows: 1\n')
    assert main(['data', 'prepare', str(config), '--out', str(tmp_path / 'out'), '--no-progress']) == 1
    err = capsys.readouterr().err
    assert f"error: {tmp_path / 'clips' / 'badscale.skeleton.json'}: scale must be a positive number" in err
    assert not (tmp_path / 'out').exists()


BAD_OVERRIDES = [
    ('fps=.nan', 'fps must be a positive number, got nan'),
    ('fps=.inf', 'fps must be a positive number'),
    ('fps=true', 'fps must be a positive number'),
    ('stride=true', 'stride must be a positive integer'),
    ('split=3', 'split: expected a mapping, got 3'),
    ('split.held_out_takes=[a]', 'split.held_out_takes: expected a mapping'),
    ('wrap_cyclic=maybe', "wrap_cyclic: expected true or false, got 'maybe'"),
    ('pad_short=1', 'pad_short: expected true or false, got 1'),
    ('split.seed=abc', "split.seed: expected an integer >= 0, got 'abc'"),
    ('split.seed=1.5', 'split.seed: expected an integer'),
    ('split.val_fraction=abc', 'split.val_fraction must be in'),
    ('split.gap_frames=true', 'split.gap_frames must be a non-negative integer'),
    ('split.held_out_takes.val=[1]', 'split.held_out_takes.val: expected a list of names'),
    ('labels=3', 'labels: expected a mapping'),
    ('labels={walk: 3}', 'labels: expected take id: label'),
    ('mirror_splits=[1]', 'mirror_splits: expected a list of names'),
    ('time_warp=[.nan]', 'time_warp must be a list of positive speed factors'),
    ('bvh_scale=.nan', 'bvh_scale must be a positive number or null'),
    ('rosbag_topic=3', 'rosbag_topic: expected a topic name, a list of them or null'),
    ('rosbag_topic=[]', 'rosbag_topic: a list must name different topics'),
    ('sources=5', 'sources: expected a list'),
]


@pytest.mark.parametrize(('override', 'message'), BAD_OVERRIDES, ids=[o for o, _ in BAD_OVERRIDES])
def test_bad_data_config_values_are_config_errors(override, message):
    config = load_data_config('config/data/pybullet.yaml')
    with pytest.raises(ConfigError, match=message.replace('[', r'\[').replace('(', r'\(')):
        apply_overrides(config, [override])


def test_config_values_that_stay_accepted():
    config = load_data_config('config/data/pybullet.yaml')
    assert apply_overrides(config, ['mirror_splits=train'])['mirror_splits'] == ['train']
    held = apply_overrides(config, ['split.held_out_takes.val=turn_left1'])['split']['held_out_takes']
    assert held == {'val': ['turn_left1'], 'test': ['0walk_forward', 'turn_right1']}
    assert load_data_config({'split': None})['split']['seed'] == 0     # an empty YAML section
    assert load_data_config({'fps': 25.0, 'split': {'held_out_takes': None}})['fps'] == 25.0


def test_prepare_bad_override_is_a_one_line_error(tmp_path, capsys):
    assert main(['data', 'prepare', 'config/data/pybullet.yaml', '--set', 'fps=.nan', '--no-progress',
                 '--out', str(tmp_path / 'out')]) == 1
    err = capsys.readouterr().err
    assert err.strip() == 'motion-synth data: error: data config: fps must be a positive number, got nan'


def test_labels_must_name_takes_in_the_data(tmp_path):
    _csv(tmp_path / 'a', 'walk01')
    _csv(tmp_path / 'a', 'take')
    _csv(tmp_path / 'b', 'take')
    with pytest.raises(ConfigError, match=r"labels names takes that are not in the data: \['nosuchtake'\]; "
                                          'takes: a/take, b/take, walk01'):
        load_clips([tmp_path], labels={'nosuchtake': 'walk', 'walk01': 'run'})
    clips = {clip.take: clip for clip in load_clips([tmp_path], labels={'walk01': 'run', 'b/take': 'jump'})}
    assert clips['walk01'].label == 'run' and clips['b/take'].label == 'jump'
    assert clips['a/take'].label == 'take'


def test_prepare_with_an_unknown_label_take_fails(tmp_path, capsys):
    assert main(['data', 'prepare', 'config/data/pybullet.yaml', '--set', 'labels={nosuchtake: walk}',
                 '--no-progress', '--out', str(tmp_path / 'out')]) == 1
    err = capsys.readouterr().err
    assert "error: labels names takes that are not in the data: ['nosuchtake']" in err
