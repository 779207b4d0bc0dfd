"""motion-synth report: verdicts computed from results, tables, plots and animations."""
import copy

import numpy as np
import pytest
from PIL import Image

from motion_synth_node.cli import main
from motion_synth_node.errors import MotionSynthError
from motion_synth_node.evaluation import evaluate as ev
from motion_synth_node.evaluation import report
from motion_synth_node.evaluation.cli import load_eval_config, obtain_recognizer
from motion_synth_node.predictor import ZeroVelocityPredictor


def _group(runs=3, **metrics):
    return {'runs': [f'r{i}' for i in range(runs)], 'kind': 'gan', 'curves': {},
            'metrics': {k: {'mean': v, 'std': 0.01, 'n': runs} for k, v in metrics.items()}}


def _paper_like():
    """Results in which the paper's claims hold."""
    best = {'angle_deviation_deg': 1.0, 'angle_deviation_paired_deg': 2.0, 'mpjpe_mm@1000ms': 150.0,
            'npss@10s': 0.5, 'npss@30s': 0.6, 'energy_ratio@10s': 0.95, 'energy_ratio@30s': 0.9,
            'bone_error_raw_pct@1s': 0.5, 'bone_error_raw_pct@30s': 1.0, 'blend_discontinuity': 1.1,
            'angle_error_deg@80ms': 2.0}
    worse = {k: v * 2 for k, v in best.items()}
    worse.update({'energy_ratio@10s': 0.5, 'energy_ratio@30s': 0.4, 'blend_discontinuity': 4.0})
    lstm = dict(worse, **{'energy_ratio@30s': 0.05, 'angle_error_deg@80ms': 1.0})
    return {report.PAPER_MODEL: _group(**best), report.NO_ATTENTION: _group(**worse),
            report.NO_SKEL_BLEND: _group(**worse), report.LSTM: _group(**lstm),
            report.ZERO_VELOCITY: _group(runs=1, **worse)}


def test_verdicts_agree_when_the_numbers_say_so():
    verdicts = report.check_claims(_paper_like())
    assert len(verdicts) == 6
    assert all(v.verdict.startswith('agrees') for v in verdicts), [v.verdict for v in verdicts]
    assert verdicts[2].verdict == 'agrees; 5 of 5 differences beyond the seed spread, 5 of them for the claim'
    assert 'energy ratio after 30 s: 0.05' in verdicts[1].markdown()


def test_differences_within_the_seed_spread_are_inconclusive():
    groups = _paper_like()
    for metric in groups[report.NO_ATTENTION]['metrics'].values():
        metric['std'] = 10.0 * abs(metric['mean'])       # huge spread over seeds: nothing is resolved
    attention = next(v for v in report.check_claims(groups) if 'attention' in v.claim)
    assert attention.verdict == ('inconclusive; 0 of 5 differences beyond the seed spread, '
                                 '5 of 5 lean towards the claim')
    assert attention.markdown().startswith('- **INCONCLUSIVE**')


def test_rankings_within_the_seed_spread_are_inconclusive_and_a_frozen_pose_is_named():
    groups = _paper_like()
    groups[report.ZERO_VELOCITY]['metrics']['angle_deviation_paired_deg']['mean'] = 1.5   # beats every model
    for name in (report.NO_ATTENTION, report.NO_SKEL_BLEND, report.LSTM):
        for metric in groups[name]['metrics'].values():
            metric['std'] = 10.0 * abs(metric['mean'])
    verdicts = {v.claim: v for v in report.check_claims(groups)}
    fig2 = next(v for c, v in verdicts.items() if c.startswith('Fig. 2'))
    only = next(v for c, v in verdicts.items() if c.startswith('Only the Attention'))
    assert fig2.verdict == ('inconclusive; 0 of 2 rankings beyond the seed spread, '
                            '2 of 2 lean towards the claim')
    assert only.verdict.startswith('inconclusive; 0 of 4 rankings')
    assert 'per-motion deviation (at or below the best learned model, 2°)' in fig2.markdown()
    assert 'Fig. 2 deviation (above the best learned model' in fig2.markdown()


def test_closest_to_one_is_judged_on_the_log_scale():
    groups = {'a': _group(energy=1.1), 'b': _group(energy=0.9)}      # both 10 % off one, spread 0.01
    wins, clear, _ = report._versus(groups, 'a', 'b', 'energy', 'one')
    assert wins and not clear                                        # |log 1.1| < |log 0.9| by less than 2 %
    groups = {'a': _group(energy=1.02), 'b': _group(energy=0.8)}
    assert report._versus(groups, 'a', 'b', 'energy', 'one')[:2] == (True, True)


def test_verdicts_disagree_when_the_lstm_wins():
    groups = _paper_like()
    groups[report.LSTM] = copy.deepcopy(groups[report.PAPER_MODEL])
    for metric in groups[report.LSTM]['metrics'].values():
        metric['mean'] *= 0.5  # better at everything "lower is better"
    groups[report.LSTM]['metrics']['energy_ratio@30s']['mean'] = 1.0
    verdicts = {v.claim: v for v in report.check_claims(groups)}
    collapse = next(v for c, v in verdicts.items() if 'collapses' in c)
    beats_lstm = next(v for c, v in verdicts.items() if 'outperforms the LSTM' in c)
    fig2 = next(v for c, v in verdicts.items() if c.startswith('Fig. 2'))
    assert collapse.verdict == 'disagrees'
    assert beats_lstm.verdict.startswith('disagrees')
    assert fig2.verdict.startswith('disagrees; 2 of 2 rankings') and 'LSTM baseline 0.5' in fig2.markdown()


def test_missing_models_are_reported_as_not_tested():
    verdicts = report.check_claims({report.ZERO_VELOCITY: _group(runs=1, angle_deviation_deg=0.0)})
    assert {v.verdict for v in verdicts} == {'not tested'}
    assert 'no LSTM baseline in these results' in verdicts[1].markdown()


def test_table_marks_the_best_and_formats_mean_and_std():
    groups = {'a': _group(x=1.0), 'b': _group(runs=1, x=3.0)}
    groups['b']['metrics']['x']['std'] = None
    table = report.markdown_table(groups, [('x', 'X', 'lower')])
    assert '| a | 3 | **1 ± 0.01** |' in table and '| b | 1 | 3 |' in table
    assert report.format_stat(None, None) == '–'


@pytest.fixture(scope='module')
def results_dir(tmp_path_factory):
    """Real evaluation results of a seed-replaying model and the zero-velocity baseline."""

    class Replay(ZeroVelocityPredictor):
        name = 'replay'

        def predict(self, seed, control, generator=None):
            seed, control = self.check_inputs(seed, control)
            return seed[:, -self.future_frames:] + (seed[:, -1:] - seed[:, :1])  # carry on from the last pose

    config = load_eval_config('config/eval/quick.yaml', {'long_seconds': [1, 10]})
    data = ev.load_eval_data(config, data_config='config/data/pybullet.yaml')
    out = tmp_path_factory.mktemp('results')
    recognizer = obtain_recognizer(out / 'recognizer.safetensors', data, config, progress=False)
    references = ev.build_references(data, recognizer, config)
    runs = []
    for group, cls in (('attention_wgan_gp', Replay), ('zero_velocity', ZeroVelocityPredictor)):
        predictor = cls(data.skeleton, data.label_names, data.fps, data.seed_frames, data.step_frames)
        result = ev.evaluate_predictor(predictor, data, recognizer, references, config)
        runs.append({'group': group, 'name': group, 'kind': group, 'source': 'test', **result})
    ev.write_results(out, runs, data, references, config)
    return out


def test_report_command_writes_markdown_plots_and_animations(results_dir, tmp_path, capsys):
    out = tmp_path / 'report'
    assert main(['report', str(results_dir), '--out', str(out), '--note', 'REDUCED: test run']) == 0
    text = (out / 'report.md').read_text()
    assert '> REDUCED: test run' in text
    assert '| Attention WGAN-GP | 1 |' in text and '| zero-velocity baseline | 1 |' in text
    assert "How our numbers compare with the paper's claims" in text
    assert '**NOT TESTED** — The LSTM starts close' in text
    for name in ('mean_angle.png', 'energy.png', 'poses_10s.png'):
        assert f']({name})' in text
        with Image.open(out / name) as image:
            assert image.size[0] > 300
    assert not (out / 'poses_30s.png').exists()  # the rollouts were 10 s long
    for group in ('attention_wgan_gp', 'zero_velocity'):
        with Image.open(out / f'generation_{group}.gif') as gif:
            assert gif.n_frames == 100  # 10 s at 30 fps, every 3rd frame
    # the replaying model moves, the baseline does not: the energy figure's data says so
    document, samples = report.load_results(results_dir)
    energy = document['groups']['attention_wgan_gp']['curves']['energy_ratio_per_second']
    assert len(energy) == 10 and np.min(energy) > 0.3
    assert samples[1]['generated'].shape[0] == 300


def test_report_without_samples_keeps_the_earlier_figures(results_dir, tmp_path):
    """The committed comparison has no samples.safetensors: its report is still remade from results.json."""
    import shutil
    results = tmp_path / 'results'
    shutil.copytree(results_dir, results)
    out = tmp_path / 'report'
    report.write_report(results, out)                             # with the samples: draws the GIFs
    gif = out / 'generation_zero_velocity.gif'
    drawn = gif.read_bytes()
    (results / 'samples.safetensors').unlink()
    (out / 'generation_attention_wgan_gp.gif').unlink()           # one animation lost since
    (out / 'report.md').unlink()
    text = report.write_report(results, out).read_text()
    assert 'samples.safetensors` is absent' in text and '(1 strip, 1 of 2 animations)' in text
    assert '](generation_zero_velocity.gif)' in text and 'generation_attention_wgan_gp.gif' not in text
    assert '](poses_10s.png)' in text and "How our numbers compare with the paper's claims" in text
    assert gif.read_bytes() == drawn                              # kept, not redrawn
    assert f"motion-synth report {results} --out {out} --title 'Motion synthesis evaluation'" in text
    fresh = report.write_report(results, tmp_path / 'fresh', title="Bob's run", notes=['a note']).read_text()
    assert 'no pose strips or animations (none were left in this folder either)' in fresh
    assert '### Animations' not in fresh and '.gif' not in fresh and 'poses_10s.png' not in fresh
    assert "--title 'Bob'\"'\"'s run' --note 'a note'" in fresh              # shell-quoted
    (results / 'samples.safetensors').write_bytes(b'not safetensors')
    with pytest.raises(MotionSynthError, match='cannot read samples'):
        report.load_results(results)


def test_report_of_a_missing_directory_says_what_to_do(tmp_path):
    with pytest.raises(MotionSynthError, match='run `motion-synth evaluate` first'):
        report.load_results(tmp_path)
