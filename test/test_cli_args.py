"""The command line refuses bad arguments at once with argparse's one-line error (exit 2), before any work."""
import pytest

from motion_synth_node.cli import main


@pytest.mark.parametrize('argv, message', [
    (['demo', '--gif-fps', '0'], 'argument --gif-fps: 0 must be a finite number > 0'),
    (['data', 'inspect', 'pybullet', '--bvh-scale', '-1'], 'argument --bvh-scale: -1 must be a finite'),
    (['demo', '--label-seconds', 'abc'], "argument --label-seconds: 'abc' is not a number"),
    (['bag', 'eval', 'some.bag', '--stride', '-1'], 'argument --stride: -1 must be a finite number > 0'),
    (['bag', 'eval', 'some.bag', '--blend-s', 'nan'], 'argument --blend-s: nan must be a finite number >= 0'),
    (['bag', 'record', 'out', '--topics', 'a', '--duration', '0'], 'argument --duration: 0 must be'),
    (['bag', 'play', 'some.bag', '--min-subscribers', '0'], 'argument --min-subscribers: 0 must be'),
    (['evaluate', '--out', 'x', '--threads', '0'], 'argument --threads: 0 must be a finite number >= 1'),
])
def test_bad_numbers_are_refused_before_any_work(argv, message, capsys):
    with pytest.raises(SystemExit) as ended:
        main(argv)
    assert ended.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize('command', [['demo'], ['data', 'prepare', 'config/data/pybullet.yaml'],
                                     ['train', 'config/train/lstm.yaml'], ['report', 'results'],
                                     ['evaluate', '--baseline', 'zero_velocity'], ['bag', 'eval', 'some.bag'],
                                     ['compare', 'config/eval/compare.yaml']])
def test_an_output_folder_that_is_a_file_is_refused_at_once(command, tmp_path, capsys):
    in_the_way = tmp_path / 'results.txt'
    in_the_way.write_text('not a folder')
    with pytest.raises(SystemExit) as ended:
        main([*command, '--out', str(in_the_way)])
    assert ended.value.code == 2
    assert f'argument --out: {in_the_way} is a file, not a folder' in capsys.readouterr().err


def test_named_overrides_group_settings_by_name_and_refuse_a_missing_name():
    from motion_synth_node.config_file import parse_named_overrides
    from motion_synth_node.errors import ConfigError

    named = parse_named_overrides(['bare:motion_matching=false', 'pose60:max_pose_distance_m=0.06',
                                   'bare:seam_blend=true'])
    assert named == {'bare': {'motion_matching': False, 'seam_blend': True},
                     'pose60': {'max_pose_distance_m': 0.06}}
    with pytest.raises(ConfigError, match="'max_pose_distance_m=0.06': expected NAME:KEY=VALUE"):
        parse_named_overrides(['max_pose_distance_m=0.06'])
    with pytest.raises(ConfigError, match='expected KEY=VALUE'):
        parse_named_overrides(['bare:motion_matching'])
