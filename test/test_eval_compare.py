"""motion-synth compare: one command trains each kind per seed, evaluates and reports."""
import json

import pytest
import yaml

from motion_synth_node.cli import main
from motion_synth_node.errors import ConfigError
from motion_synth_node.evaluation.compare import load_compare_config, train_commands


def test_shipped_comparison_configs_train_every_kind_of_the_paper(tmp_path):
    config = load_compare_config('config/eval/compare.yaml')
    kinds = {'attention_wgan_gp', 'wgan_gp', 'attention_wgan_gp_no_skel_blend', 'lstm', 'simlpe',
             'simlpe_wgan_gp'}
    assert set(config['models']) == kinds
    assert config['baselines'] == ['zero_velocity'] and len(config['seeds']) >= 3
    commands = train_commands(config, tmp_path)
    assert len(commands) == len(kinds) * len(config['seeds'])
    backbone = [run for run in commands if run.name == 'simlpe_wgan_gp'][0]
    assert 'model.generator.backbone="simlpe"' in backbone.command
    run = commands[1]
    command = run.command
    assert (run.name, run.seed) == ('attention_wgan_gp', 1)
    assert run.checkpoint == tmp_path / 'runs' / 'attention_wgan_gp_seed1' / 'model.safetensors'
    assert run.stale_reason() == 'no checkpoint'
    assert command[2:5] == ['motion_synth_node.cli', 'train', 'config/train/attention_wgan_gp.yaml']
    assert 'training.seed=1' in command and 'training.steps=2250' in command
    assert load_compare_config('config/eval/compare_reduced.yaml')['out'] == 'results/reduced'
    attention = load_compare_config('config/eval/compare_attention.yaml')
    assert list(attention['models']) == ['attention_wgan_gp']
    assert attention['models']['attention_wgan_gp'] == config['models']['attention_wgan_gp']


def test_bad_comparison_configs_are_named(tmp_path):
    path = tmp_path / 'c.yaml'
    path.write_text(yaml.safe_dump({'modles': {}}))
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['modles'\]"):
        load_compare_config(path)
    path.write_text(yaml.safe_dump({'models': {'x': {'config': 'config/train/nope.yaml'}}}))
    with pytest.raises(ConfigError, match='models.x.config config/train/nope.yaml does not exist'):
        load_compare_config(path)
    path.write_text(yaml.safe_dump({'seeds': [], 'baselines': ['zero_velocity']}))
    with pytest.raises(ConfigError, match='seeds must be a non-empty list'):
        load_compare_config(path)


@pytest.mark.parametrize('change, message', [
    ({'models': {'lstm': {'config': 'config/train/lstm.yaml', 'set': {'training.stpes': 2}}}},
     "model 'lstm' (seed 0): --set training.stpes=2: unknown key 'stpes'"),
    ({'evaluation': {'config': 'config/eval/quick.yaml', 'set': {'max_windws': 3}}},
     "unknown key(s) ['max_windws']"),
    ({'checkpoints': ['old=missing.safetensors']}, 'missing.safetensors: no such checkpoint'),
])
def test_what_would_fail_after_the_trainings_fails_first_also_in_a_dry_run(change, message, tmp_path, capsys):
    config = {'out': str(tmp_path / 'cmp'), 'baselines': ['zero_velocity'],
              'models': {'lstm': {'config': 'config/train/lstm.yaml', 'set': {'training.steps': 2}}},
              'evaluation': {'config': 'config/eval/quick.yaml'}, **change}
    path = tmp_path / 'compare.yaml'
    path.write_text(yaml.safe_dump(config))
    for dry_run in (['--dry-run'], []):
        assert main(['compare', str(path), *dry_run]) == 1
        assert message in capsys.readouterr().err
    assert not (tmp_path / 'cmp').exists()                 # nothing trained, nothing written


def test_one_command_trains_evaluates_and_reports(tmp_path, capsys):
    out = tmp_path / 'cmp'
    config = {
        'out': str(out), 'data': 'config/data/pybullet.yaml', 'seeds': [0, 1],
        'train_set': {'training.num_threads': 1, 'training.sample_every': 0,
                      'training.checkpoint_every': 100},
        'models': {'lstm': {'config': 'config/train/lstm.yaml', 'set': {'training.steps': 2}}},
        'baselines': ['zero_velocity'],
        'evaluation': {'config': 'config/eval/quick.yaml'},
        'report': {'title': 'tiny', 'notes': ['REDUCED']},
    }
    path = tmp_path / 'compare.yaml'
    path.write_text(yaml.safe_dump(config))
    assert main(['compare', str(path), '--jobs', '2']) == 0
    document = json.loads((out / 'results' / 'results.json').read_text())
    assert document['groups']['lstm']['runs'] == ['lstm_seed0', 'lstm_seed1']
    assert document['groups']['lstm']['metrics']['mpjpe_mm@80ms']['n'] == 2
    report = (out / 'report' / 'report.md').read_text()
    assert report.startswith('# tiny') and '> REDUCED' in report and '| LSTM baseline | 2 |' in report
    log = json.loads((out / 'compare.json').read_text())
    assert log['jobs'] == 2 and (out / 'runs' / 'lstm_seed1' / 'train.log').is_file()
    assert sorted(step['what'] for step in log['steps'][:2]) == ['train lstm seed 0', 'train lstm seed 1']
    assert [step['what'] for step in log['steps'][2:]] == ['evaluate', 'report']
    # a second call with --skip-existing only evaluates and reports
    assert main(['compare', str(path), '--skip-existing']) == 0
    assert 'lstm seed 0: ' in capsys.readouterr().out
    steps = json.loads((out / 'compare.json').read_text())['steps']
    assert sorted(step['what'] for step in steps) == sorted(step['what'] for step in log['steps'])
    assert [step.get('reused', False) for step in steps] == [True, True, False, False]
    measured = {step['what']: step['seconds'] for step in log['steps']}
    assert steps[0]['seconds'] == measured[steps[0]['what']]  # the measured training time is kept
    reused_log = json.loads((out / 'compare.json').read_text())
    assert reused_log['training_wall_seconds'] == log['training_wall_seconds']
    # a run whose data changed under the same config (a re-prepared dataset, new code) is not reused
    run = train_commands(load_compare_config(path), out)[0]
    assert run.stale_reason() is None
    summary = json.loads((run.run_dir / 'summary.json').read_text())
    assert len(summary['data_sha256']) == 64
    (run.run_dir / 'summary.json').write_text(json.dumps({**summary, 'data_sha256': '0' * 64}))
    assert run.stale_reason() == (f'trained on other data under the same config (sha256 000000000000 -> '
                                  f'{summary["data_sha256"][:12]})')
    (run.run_dir / 'summary.json').write_text(json.dumps(summary))
    # a run trained with another config, or one that did not finish, is retrained and says why
    config['models']['lstm']['set']['model.lstm.hidden'] = 16
    path.write_text(yaml.safe_dump(config))
    (out / 'runs' / 'lstm_seed1' / 'summary.json').unlink()
    assert main(['compare', str(path), '--skip-existing']) == 0
    printed = capsys.readouterr().out
    assert 'lstm seed 0: trained with a different config: model.lstm.hidden' in printed
    assert 'lstm seed 1: unfinished or unreadable run' in printed
    steps = json.loads((out / 'compare.json').read_text())['steps']
    assert [step.get('reused', False) for step in steps] == [False, False, False, False]
    assert all(step['returncode'] == 0 for step in steps)
