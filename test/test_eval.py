"""motion-synth evaluate on the real pybullet clips: an oracle, the zero-velocity baseline, a model."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from motion_synth_node.checkpoint import default_checkpoint_path
from motion_synth_node.cli import main
from motion_synth_node.evaluation import evaluate as ev
from motion_synth_node.evaluation.cli import kind_of, load_eval_config, obtain_recognizer
from motion_synth_node.evaluation.recognizer import ActionRecognizer
from motion_synth_node.evaluation.rollout import rollout
from motion_synth_node.predictor import MotionPredictor, ZeroVelocityPredictor

DATA = 'config/data/pybullet.yaml'
QUICK = 'config/eval/quick.yaml'


class OraclePredictor(MotionPredictor):
    """Cheats: finds each seed inside a known real window and returns what really came next."""

    name = 'oracle'

    def __init__(self, data):
        super().__init__(data.skeleton, data.label_names, data.fps, data.seed_frames, data.step_frames)
        self.lookup = {}
        for windows in (data.windows, data.reference_windows):
            for window in windows:
                for start in range(0, window.shape[0] - self.seed_frames - self.future_frames + 1):
                    key = window[start:start + self.seed_frames].tobytes()
                    self.lookup.setdefault(key, window[start + self.seed_frames:
                                                       start + self.seed_frames + self.future_frames])

    def predict(self, seed, control, generator=None):
        seed, control = self.check_inputs(seed, control)
        frozen = np.repeat(seed[:, -1:], self.future_frames, 1)
        return np.stack([self.lookup.get(s.tobytes(), f) for s, f in zip(seed, frozen, strict=True)])


@pytest.fixture(scope='module')
def setting(tmp_path_factory):
    config = load_eval_config(QUICK)
    data = ev.load_eval_data(config, data_config=DATA)
    recognizer = obtain_recognizer(tmp_path_factory.mktemp('rec') / 'recognizer.safetensors', data, config,
                                   progress=False)
    return config, data, recognizer, ev.build_references(data, recognizer, config)


def test_held_out_windows_come_from_held_out_takes(setting):
    config, data, _, references = setting
    assert data.summary['takes'] == ['0walk_forward', 'turn_right1']
    assert data.windows.shape[1] == data.seed_frames + 3 * data.step_frames  # rollout_windows 3: 90 >= 70
    assert len(data.windows) <= config.max_windows
    # both held-out takes' labels are in the subsample; the labels with no held-out take are named
    assert set(data.summary['windows_per_label']) == {'walk', 'turn_right'}
    assert set(data.summary['labels_without_windows']) == set(data.label_names) - {'walk', 'turn_right'}
    # every label has real reference windows, the held-out ones from their held-out take
    assert set(data.reference_split) == set(data.label_names)
    assert data.reference_split['walk'] == 'test' and data.reference_split['turn_left'] == 'val'
    assert all(energy > 0 for energy in references.energy.values())


def test_oracle_scores_perfectly_where_it_has_ground_truth(setting):
    config, data, recognizer, references = setting
    result = ev.evaluate_predictor(OraclePredictor(data), data, recognizer, references, config)
    m = result['metrics']
    for ms in config.horizons_ms:
        assert m[f'mpjpe_mm@{ms}ms'] == pytest.approx(0.0, abs=1e-3)
        assert m[f'angle_error_deg@{ms}ms'] == pytest.approx(0.0, abs=1e-3)
    assert m['angle_deviation_deg'] == pytest.approx(0.0, abs=1e-4)
    assert m['angle_deviation_paired_deg'] == pytest.approx(0.0, abs=1e-4)
    # real motion continues at its own pace: about one real step, and real energy in the first second
    assert 0.5 < m['blend_discontinuity'] < 2.0
    assert m['energy_ratio@1s'] == pytest.approx(1.0, rel=0.35)
    assert m['diversity_mm'] == 0.0


def test_zero_velocity_baseline(setting):
    config, data, recognizer, references = setting
    predictor = ZeroVelocityPredictor(data.skeleton, data.label_names, data.fps, data.seed_frames,
                                      data.step_frames)
    result = ev.evaluate_predictor(predictor, data, recognizer, references, config)
    m = result['metrics']
    assert m['blend_discontinuity'] == 0.0
    assert m['energy_ratio@1s'] == 0.0 and m['energy_ratio@3s'] == 0.0
    assert m['diversity_mm'] == 0.0
    assert m['bone_error_pct@3s'] < 0.5  # the seed's own frames are real: bones barely change
    assert 20.0 < m['mpjpe_mm@80ms'] < m['mpjpe_mm@400ms'] < m['mpjpe_mm@1000ms']
    assert math.isfinite(m['npss@3s']) and m['npss@3s'] > 0
    assert m['switch_success'] <= 0.2  # a frozen pose mostly reads as "still", not as the new label
    # the curves the report draws
    assert len(result['curves']['mean_angle_truth']) == config.angle_curve_frames
    assert len(result['curves']['energy_ratio_per_second']) == 3
    assert result['sample']['generated'].shape == (90, data.skeleton.num_joints, 3)


def test_rollout_feeds_predictions_back_and_switches_controls(setting):
    _, data, _, _ = setting

    class Recorder(ZeroVelocityPredictor):
        def predict(self, seed, control, generator=None):
            self.seen.append((seed.copy(), control.copy()))
            return np.asarray(seed)[:, -self.future_frames:] + 1.0  # replay the seed one metre higher

    predictor = Recorder(data.skeleton, data.label_names, data.fps, 30, 30)
    predictor.seen = []
    seed = data.windows[:2, :30]
    controls = np.stack([np.eye(len(data.label_names))[[0, 0]], np.eye(len(data.label_names))[[1, 1]]])
    out = rollout(predictor, seed, controls, 45)
    assert out.shape == (2, 45, data.skeleton.num_joints, 3)
    np.testing.assert_allclose(out[:, 30:45], seed[:, :15] + 2.0, atol=1e-5)  # second step saw the first
    assert [c.argmax(1).tolist() for _, c in predictor.seen] == [[0, 0], [1, 1]]
    with pytest.raises(ValueError, match='controls must be'):
        rollout(predictor, seed, controls, 90)


def test_aggregate_is_mean_and_sample_std_per_group():
    runs = [{'group': 'a', 'name': f'a{i}', 'kind': 'gan', 'metrics': {'x': v, 'y': float('nan')},
             'curves': {'c': [v, v]}} for i, v in enumerate([1.0, 3.0])]
    runs.append({'group': 'b', 'name': 'b0', 'kind': 'lstm', 'metrics': {'x': 5.0, 'y': 1.0},
                 'curves': {'c': [0.0, 1.0, 2.0]}})
    groups = ev.aggregate(runs)
    assert groups['a']['metrics']['x'] == {'mean': 2.0, 'std': pytest.approx(math.sqrt(2.0)), 'n': 2}
    assert groups['a']['metrics']['y'] == {'mean': None, 'std': None, 'n': 0}
    assert groups['b']['metrics']['x'] == {'mean': 5.0, 'std': None, 'n': 1}
    assert groups['a']['curves']['c'] == [2.0, 2.0] and groups['a']['runs'] == ['a0', 'a1']


def test_config_errors_name_the_problem():
    with pytest.raises(Exception, match="unknown key\\(s\\) \\['max_window'\\]"):
        load_eval_config(None, {'max_window': 3})
    with pytest.raises(Exception, match='diversity_samples must be at least 2'):
        load_eval_config(None, {'diversity_samples': 1})


def test_kind_of_reads_the_paper_variant_from_checkpoint_metadata():
    class Fake:
        def __init__(self, meta):
            self.metadata = meta
    gan = {'kind': 'gan', 'network_config': {'attention': True}, 'train_config': {'loss': {'skeleton': 10}}}
    assert kind_of(Fake(gan), 'x') == 'attention_wgan_gp'
    assert kind_of(Fake({**gan, 'network_config': {'attention': False}}), 'x') == 'wgan_gp'
    no_losses = {**gan, 'train_config': {'loss': {'skeleton': 0, 'blend': 0}}}
    assert kind_of(Fake(no_losses), 'x') == 'attention_wgan_gp_no_skel_blend'
    assert kind_of(Fake({'kind': 'lstm'}), 'x') == 'lstm'
    assert kind_of(Fake({'kind': 'simlpe'}), 'x') == 'simlpe'
    assert kind_of(Fake({**gan, 'network_config': {'backbone': 'simlpe'}}), 'x') == 'simlpe_wgan_gp'
    assert kind_of(Fake({**gan, 'extra': {'variant': 'mine'}}), 'x') == 'mine'
    assert kind_of(object(), 'x') == 'x'                  # no metadata, no name: the caller's fallback


def test_the_predictor_name_and_the_evaluation_group_follow_one_rule(tmp_path):
    """A loaded checkpoint is named what the evaluation groups it under (model_variant), network-only too."""
    from motion_synth_node.checkpoint import load_predictor
    from motion_synth_node.models import Generator, GeneratorConfig
    from motion_synth_node.predictor import NetworkPredictor

    shipped = load_predictor(None, num_threads=1)
    assert shipped.name == kind_of(shipped, 'x') == 'wgan_gp'        # the fast default has no attention
    config = GeneratorConfig(**{**shipped.metadata['network_config'], 'attention': True})
    bare = NetworkPredictor(Generator(config), kind='gan', skeleton=shipped.skeleton,
                            normalizer=shipped.normalizer, label_names=shipped.label_names, fps=30.0,
                            seed_frames=30, future_frames=30)
    assert bare.name == 'attention_wgan_gp' and kind_of(bare, 'x') == 'attention_wgan_gp'


@pytest.fixture(scope='module')
def trained_checkpoint(tmp_path_factory):
    """A really trained (if briefly) Attention WGAN-GP checkpoint from `motion-synth train`."""
    out = tmp_path_factory.mktemp('train')
    subprocess.run([sys.executable, '-m', 'motion_synth_node.cli', 'train',
                    'config/train/attention_wgan_gp.yaml',
                    '--set', 'training.steps=4', '--set', 'training.warmup_steps=2',
                    '--set', 'training.num_threads=1', '--set', 'training.sample_every=0',
                    '--set', 'training.checkpoint_every=100', '--out', str(out), '--no-progress'],
                   check=True, capture_output=True, text=True)
    return out / 'model.safetensors'


def test_evaluate_command_writes_results_and_reuses_the_recognizer(tmp_path, trained_checkpoint, capsys):
    out = tmp_path / 'results'
    argv = ['evaluate', '--checkpoint', f'attention_wgan_gp={trained_checkpoint}',
            '--baseline', 'zero_velocity', '--data', DATA, '--config', QUICK, '--out', str(out),
            '--no-progress']
    assert main(argv) == 0
    document = json.loads((out / 'results.json').read_text())  # strict JSON: NaN became null
    assert set(document['groups']) == {'attention_wgan_gp', 'zero_velocity'}
    assert document['data']['takes'] == ['0walk_forward', 'turn_right1']
    assert document['runs'][0]['source'] == str(trained_checkpoint)
    model = document['groups']['attention_wgan_gp']['metrics']
    assert model['energy_ratio@1s']['mean'] > 0.0  # it moves (a little, after 4 steps), unlike the baseline
    assert model['mpjpe_mm@1000ms']['mean'] > 0
    # served bones are re-projected onto the seed's lengths; the network's own output (4 steps) is not
    assert model['bone_error_pct@1s']['mean'] < 0.01 < model['bone_error_raw_pct@1s']['mean']
    zero = document['groups']['zero_velocity']['metrics']
    assert zero['bone_error_raw_pct@1s']['mean'] == zero['bone_error_pct@1s']['mean']   # nothing to undo
    rows = (out / 'results.csv').read_text().splitlines()
    assert rows[0].startswith('group,n,angle_deviation_deg_mean,angle_deviation_deg_std')
    assert len(rows) == 3 and len((out / 'runs.csv').read_text().splitlines()) == 3
    recognizer = out / 'recognizer.safetensors'
    stamp = recognizer.stat().st_mtime_ns
    assert main(['evaluate', '--baseline', 'zero_velocity', '--data', DATA, '--config', QUICK,
                 '--out', str(out), '--no-progress']) == 0
    assert recognizer.stat().st_mtime_ns == stamp  # loaded, not retrained
    capsys.readouterr()
    # asked for other recogniser settings, the stored file is stale: trained again, and said so
    assert main(['evaluate', '--baseline', 'zero_velocity', '--data', DATA, '--config', QUICK,
                 '--set', 'recognizer={steps: 20, ensemble: 1, seed: 3}', '--out', str(out),
                 '--no-progress']) == 0
    assert 'trained with another recognizer config; training it again' in capsys.readouterr().err
    assert recognizer.stat().st_mtime_ns != stamp
    assert ActionRecognizer.load(recognizer).config.seed == 3


def test_evaluate_command_refuses_bad_input_clearly(tmp_path, capsys):
    assert main(['evaluate', '--checkpoint', str(tmp_path / 'missing.safetensors'), '--data', DATA,
                 '--config', QUICK, '--out', str(tmp_path / 'r'), '--no-progress']) == 1
    assert 'missing.safetensors: no such checkpoint' in capsys.readouterr().err
    truncated = tmp_path / 'truncated.safetensors'
    truncated.write_bytes(default_checkpoint_path().read_bytes()[:100])
    assert main(['evaluate', '--baseline', 'zero_velocity', '--checkpoint', str(truncated), '--data', DATA,
                 '--config', QUICK, '--out', str(tmp_path / 'r'), '--no-progress']) == 1
    assert 'truncated.safetensors: not a readable safetensors file' in capsys.readouterr().err
    assert not (tmp_path / 'r').exists()          # refused before the data and the recogniser were made
    assert main(['evaluate', '--data', DATA, '--out', str(tmp_path / 'r')]) == 1
    assert 'nothing to evaluate' in capsys.readouterr().err
    bad = tmp_path / 'bad.yaml'
    bad.write_text('max_windows: -1\n')
    assert main(['evaluate', '--baseline', 'zero_velocity', '--data', DATA, '--config', str(bad),
                 '--out', str(tmp_path / 'r')]) == 1
    assert 'max_windows must be a positive integer' in capsys.readouterr().err


def test_evaluate_reads_a_prepared_dataset_directory(tmp_path):
    from motion_synth_node.data.prepared import prepare_dataset
    prepare_dataset(DATA, progress=False).save(tmp_path / 'prepared')  # K = 2: 60 future frames
    out = tmp_path / 'results'
    assert main(['evaluate', '--baseline', 'zero_velocity', '--dataset', str(tmp_path / 'prepared'),
                 '--config', QUICK, '--out', str(out), '--no-progress']) == 0
    document = json.loads((out / 'results.json').read_text())
    assert document['data']['window_frames'] == 90
    # the Fig. 2 curve stops where the ground truth does
    assert len(document['groups']['zero_velocity']['curves']['mean_angle_truth']) == 60


def test_a_subsample_keeps_a_window_of_every_held_out_label():
    labels = np.array([0] * 500 + [1])                      # label 1: one window in 501
    pool = np.arange(501)
    rng = np.random.default_rng(0)
    chosen = ev._cover_labels(np.sort(rng.choice(pool[:500], 32, replace=False)), pool, labels, rng)
    assert len(chosen) == 32 and len(set(chosen)) == 32 and 500 in chosen
    untouched = np.arange(10, 42)
    covered = ev._cover_labels(untouched, np.arange(50), np.zeros(50, int), rng)
    np.testing.assert_array_equal(covered, untouched)                  # one label: nothing swapped


def test_the_shipped_model_is_its_own_group_without_a_name(tmp_path):
    """`--checkpoint default` is the group `default` (the report's "shipped default model"), not its kind."""
    out = tmp_path / 'results'
    argv = ['evaluate', '--checkpoint', 'default', '--data', DATA, '--config', QUICK, '--out', str(out),
            '--no-progress', '--set', 'realism={enabled: false}']
    assert main(argv) == 0
    document = json.loads((out / 'results.json').read_text())
    assert set(document['groups']) == {'default'}
    assert document['runs'][0]['kind'] == 'wgan_gp'        # what its metadata describes: no attention
