"""The training config refuses bad values when it is loaded, naming the key; the output folder is checked.

Audit defects: network sizes, kernel sizes and learning rates that PyTorch rejected only deep inside a
run (a RuntimeError / ValueError traceback); an unknown ``--set`` key whose message ran the value into
the key path; a run into a folder holding an earlier run (silently overwritten, TensorBoard event files
piling up); ``--out`` under a file (a FileExistsError / NotADirectoryError traceback).
"""
import json
import re
from pathlib import Path

import pytest

from motion_synth_node.cli import main
from motion_synth_node.errors import ConfigError
from motion_synth_node.training.config import flatten_config, load_train_config

REPO = Path(__file__).resolve().parents[1]
TRAIN = REPO / 'config' / 'train'
DEFAULT = TRAIN / 'attention_wgan_gp.yaml'
LSTM = TRAIN / 'lstm.yaml'
SIMLPE = TRAIN / 'simlpe.yaml'
TINY = ['training.steps=2', 'training.warmup_steps=1', 'training.sample_every=0', 'training.batch_size=8',
        'training.num_threads=1', 'model.generator.hidden=16', 'model.critic.hidden=16',
        'model.classifier.hidden=16', 'model.lstm.hidden=16']


KERNEL_SIZES = 'model.generator.kernel_sizes must list 5 odd integers'


def _sets(items):
    return [part for item in items for part in ('--set', item)]


def test_every_shipped_training_config_loads():
    """The new range checks accept every value the shipped recipes use."""
    paths = sorted(TRAIN.glob('*.yaml'))
    assert len(paths) >= 8
    for path in paths:
        config = load_train_config(path)
        assert all(isinstance(beta, float) for beta in config['training']['betas']), path


@pytest.mark.parametrize('config, item, message', [
    (DEFAULT, 'model.generator.hidden=0', 'model.generator.hidden must be >= 1, got 0'),
    (DEFAULT, 'model.generator.kernel_size=0', 'model.generator.kernel_size must be odd and >= 1, got 0'),
    (DEFAULT, 'model.generator.kernel_size=4', 'model.generator.kernel_size must be odd and >= 1, got 4'),
    (DEFAULT, "model.generator.kernel_sizes=['3', 1, 1, 1, 3]", KERNEL_SIZES),
    (DEFAULT, 'model.generator.kernel_sizes=[3.0, 1, 1, 1, 3]', KERNEL_SIZES),
    (DEFAULT, 'model.generator.kernel_sizes=[true, 1, 1, 1, 3]', KERNEL_SIZES),
    (DEFAULT, 'model.generator.kernel_sizes=[3, 1, 1, 1, 3, 3]', KERNEL_SIZES),
    (DEFAULT, 'model.generator.layers=-1', 'model.generator.layers must be >= 1, got -1'),
    (DEFAULT, 'model.generator.layers=0', 'model.generator.layers must be >= 1, got 0'),
    (DEFAULT, 'model.generator.noise_dim=-2', 'model.generator.noise_dim must be >= 0, got -2'),
    (DEFAULT, 'model.generator.frames_per_token=0', 'model.generator.frames_per_token must be >= 1, got 0'),
    (DEFAULT, 'model.critic.hidden=0', 'model.critic.hidden must be >= 1, got 0'),
    (DEFAULT, 'model.critic.layers=-1', 'model.critic.layers must be >= 0, got -1'),
    (DEFAULT, 'model.critic.kernel_size=-3', 'model.critic.kernel_size must be odd and >= 1, got -3'),
    (DEFAULT, 'model.classifier.hidden=0', 'model.classifier.hidden must be >= 1, got 0'),
    (DEFAULT, 'model.classifier.kernel_size=2', 'model.classifier.kernel_size must be odd and >= 1, got 2'),
    (LSTM, 'model.lstm.hidden=0', 'model.lstm.hidden must be >= 1, got 0'),
    (SIMLPE, 'model.simlpe.chunk_frames=-1', 'model.simlpe.chunk_frames must be >= 0, got -1'),
    (SIMLPE, 'model.simlpe.init_gain=-1', 'model.simlpe.init_gain must be >= 0, got -1.0'),
    (SIMLPE, 'model.simlpe.init_gain=.nan', 'model.simlpe.init_gain must be a finite number, got nan'),
    (DEFAULT, 'training.lr_generator=-1', 'training.lr_generator must be > 0, got -1.0'),
    (DEFAULT, 'training.lr_generator=.nan', 'training.lr_generator must be a finite number, got nan'),
    (DEFAULT, 'training.lr_critic=0', 'training.lr_critic must be > 0, got 0.0'),
    (DEFAULT, 'training.lr_classifier=.inf', 'training.lr_classifier must be a finite number, got inf'),
    (DEFAULT, 'training.lr_generator_final=-1.0e-4', 'training.lr_generator_final must be >= 0'),
    (DEFAULT, 'training.betas=[0.5, 1.0]', r'training.betas must be two numbers in \[0, 1\)'),
    (DEFAULT, 'training.betas=[a, b]', r'training.betas must be two numbers in \[0, 1\)'),
    (DEFAULT, 'training.seed=-1', 'training.seed must be in'),
    (DEFAULT, 'training.sample_windows=0', 'training.sample_windows must be >= 1, got 0'),
    (DEFAULT, 'loss.blend=.nan', 'loss.blend must be a finite number, got nan'),
    (DEFAULT, 'loss.reconstruction_decay_steps=-1', 'loss.reconstruction_decay_steps must be >= 0'),
])
def test_bad_sizes_and_rates_are_refused_when_loaded(config, item, message):
    with pytest.raises(ConfigError, match=f'^{re.escape(str(config))}: {message}'):
        load_train_config(config, [item])


def test_the_train_command_refuses_a_bad_size_before_any_data_or_model_work(tmp_path, capsys):
    out = tmp_path / 'run'
    for config, item in ((DEFAULT, 'model.generator.hidden=0'), (DEFAULT, 'model.critic.kernel_size=0'),
                         (DEFAULT, 'training.lr_generator=.nan'), (LSTM, 'model.lstm.hidden=0')):
        assert main(['train', str(config), '--out', str(out), '--no-progress', *_sets([*TINY, item])]) == 1
        assert capsys.readouterr().err.strip() == (
            f'motion-synth train: error: {config}: {item.split("=")[0]} must be '
            + {'model.generator.hidden=0': '>= 1, got 0', 'model.critic.kernel_size=0': 'odd and >= 1, got 0',
               'training.lr_generator=.nan': 'a finite number, got nan',
               'model.lstm.hidden=0': '>= 1, got 0'}[item])
    assert not out.exists()


def test_the_smallest_accepted_values_train(tmp_path):
    """Values at the edge of every new range build networks that train (nothing valid is refused)."""
    from motion_synth_node.training.trainer import Trainer, load_dataset

    edge = ['model.generator.layers=1', 'model.generator.kernel_size=1', 'model.generator.noise_dim=0',
            'model.critic.layers=0', 'model.critic.kernel_size=1', 'model.classifier.layers=0',
            'model.classifier.kernel_size=1', 'model.generator.hidden=1', 'model.critic.hidden=1',
            'model.classifier.hidden=1', 'training.lr_generator_final=0', 'training.betas=[0, 0]',
            'training.seed=2147483647', 'training.sample_windows=1', 'loss.reconstruction_decay_steps=0']
    config = load_train_config(DEFAULT, [*TINY, *edge])
    assert config['training']['betas'] == [0.0, 0.0] and all(isinstance(b, float)
                                                             for b in config['training']['betas'])
    trainer = Trainer(config, load_dataset(config['data'], progress=False), tmp_path / 'run', progress=False)
    summary = trainer.run()
    assert summary['step'] == 2 and (tmp_path / 'run' / 'model.safetensors').is_file()
    simlpe = load_train_config(SIMLPE, [*TINY, 'model.simlpe.layers=0', 'model.simlpe.init_gain=0',
                                        'model.simlpe.chunk_frames=0'])
    assert simlpe['model']['simlpe']['layers'] == 0


def test_an_unknown_key_is_named_apart_from_the_value(tmp_path):
    with pytest.raises(ConfigError) as error:
        load_train_config(DEFAULT, ['training.stpes=2'])
    assert str(error.value).startswith("--set training.stpes=2: unknown key 'stpes' in training "
                                       '(known: steps, warmup_steps, batch_size,')
    assert str(error.value).endswith(', device)')
    with pytest.raises(ConfigError, match=r"^--set trainig.steps=2: unknown key 'trainig' "
                                          r'\(known: data, model, loss, training, predictor\)$'):
        load_train_config(DEFAULT, ['trainig.steps=2'])
    with pytest.raises(ConfigError, match=r'^--set model.generator=3: model.generator: expected a mapping'):
        load_train_config(DEFAULT, ['model.generator=3'])
    with pytest.raises(ConfigError, match=r"^--set training.steps=many: training.steps: expected an integer, "
                                          r"got 'many'$"):
        load_train_config(DEFAULT, ['training.steps=many'])
    bad = tmp_path / 'bad.yaml'
    bad.write_text('model: {generator: {hiden: 3}}\n')
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(bad))}: unknown key 'hiden' in model.generator "
                                          r'\(known: hidden, layers,'):
        load_train_config(bad)


# ---- the output folder --------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def finished_run(tmp_path_factory):
    """A finished tiny LSTM run (the cheapest kind): its folder as the trainer leaves it."""
    out = tmp_path_factory.mktemp('finished') / 'run'
    assert main(['train', str(LSTM), '--out', str(out), '--no-progress', *_sets(TINY)]) == 0
    return out


def _copy(run, to):
    import shutil

    shutil.copytree(run, to)
    return to


def test_a_folder_holding_a_run_is_refused_unless_resumed_or_overwritten(finished_run, tmp_path):
    from motion_synth_node.training.trainer import RUN_FILES, check_out_dir

    written = {path.name for path in finished_run.iterdir()}
    assert {'model.safetensors', 'summary.json', 'train_state.safetensors', 'events'} <= written
    assert written <= set(RUN_FILES)               # everything a run writes marks the folder as taken
    with pytest.raises(ConfigError, match=r'already holds a training run \(model.safetensors, '
                                          r'train_state.safetensors, summary.json.*--resume.*--overwrite'):
        check_out_dir(finished_run)
    assert check_out_dir(finished_run, resume=True) == []
    replaced = {path.name for path in check_out_dir(finished_run, overwrite=True)}
    assert replaced == written
    started = tmp_path / 'started'                 # killed before its first checkpoint: logs only
    started.mkdir()
    (started / 'losses.csv').write_text('step\n')
    with pytest.raises(ConfigError, match=r'already holds a training run \(losses.csv\)'):
        check_out_dir(started)
    fresh = tmp_path / 'fresh'                     # what compare --jobs N leaves before training: a log
    fresh.mkdir()
    (fresh / 'train.log').write_text('')
    assert check_out_dir(fresh) == [] and check_out_dir(tmp_path / 'missing') == []


def test_trainer_refuses_an_earlier_run_and_keeps_it(finished_run, tmp_path):
    from motion_synth_node.training.trainer import Trainer, load_dataset

    out = _copy(finished_run, tmp_path / 'run')
    before = {path.name: path.read_bytes() for path in out.iterdir() if path.is_file()}
    config = load_train_config(LSTM, [*TINY, 'training.seed=5'])
    trainer = Trainer(config, load_dataset(config['data'], progress=False), out, progress=False)
    with pytest.raises(ConfigError, match='already holds a training run'):
        trainer.run(overwrite=False)
    assert {path.name: path.read_bytes() for path in out.iterdir() if path.is_file()} == before


def test_overwriting_replaces_the_earlier_run_and_its_event_files(finished_run, tmp_path, capsys):
    from motion_synth_node.training.trainer import Trainer, load_dataset

    out = _copy(finished_run, tmp_path / 'run')
    (out / 'samples').mkdir()
    (out / 'samples' / 'step_0000500.npz').write_bytes(b'an earlier run')
    (out / 'train.log').write_text('kept')         # not the trainer's: left alone
    assert len(list((out / 'events').iterdir())) == 1
    config = load_train_config(LSTM, [*TINY, 'training.seed=5'])
    trainer = Trainer(config, load_dataset(config['data'], progress=False), out, progress=False)
    summary = trainer.run(overwrite=True)
    assert 'warning: --out' in capsys.readouterr().err
    assert len(list((out / 'events').iterdir())) == 1          # TensorBoard shows one run
    assert not (out / 'samples').exists() and (out / 'train.log').read_text() == 'kept'
    assert json.loads((out / 'summary.json').read_text())['step'] == summary['step'] == 2
    assert flatten_config(json.loads((out / 'config.json').read_text()))['training.seed'] == 5
    assert len((out / 'losses.csv').read_text().splitlines()) == 3   # header + this run's 2 steps


def test_out_under_a_file_is_a_clear_error(tmp_path, capsys, monkeypatch):
    afile = tmp_path / 'afile'
    afile.write_text('not a folder')
    assert main(['train', str(LSTM), '--out', str(afile / 'sub'), '--no-progress', *_sets(TINY)]) == 1
    assert capsys.readouterr().err.strip() == (f'motion-synth train: error: --out {afile / "sub"}: {afile} '
                                               'is a file, not a folder')
    monkeypatch.chdir(tmp_path)                    # the default --out, runs/<config name>, is a file
    (tmp_path / 'runs').mkdir()
    (tmp_path / 'runs' / 'lstm').write_text('not a folder')
    assert main(['train', str(LSTM), '--no-progress', *_sets(TINY)]) == 1
    assert capsys.readouterr().err.strip() == ('motion-synth train: error: --out runs/lstm: runs/lstm is a '
                                               'file, not a folder')
    assert afile.read_text() == 'not a folder'


def test_the_default_data_is_the_packages_and_a_given_path_is_the_files(tmp_path):
    # a config outside the package that names no data trains on the pybullet clips (the default), not on
    # a data/pybullet.yaml next to the user's file; a data path the file gives is relative to that file
    empty = tmp_path / 'mine.yaml'
    empty.write_text('')
    assert Path(load_train_config(empty)['data']) == REPO / 'config' / 'data' / 'pybullet.yaml'
    (tmp_path / 'prepared').mkdir()
    given = tmp_path / 'given.yaml'
    given.write_text('data: prepared\n')
    assert Path(load_train_config(given)['data']) == tmp_path / 'prepared'
    assert Path(load_train_config(empty, ['data=prepared'])['data']) == tmp_path / 'prepared'


def test_a_network_option_the_data_cannot_hold_is_a_config_error(tmp_path, capsys):
    # siMLPe's chunk is known to fit only once the data's future frames are: still one line, no traceback
    assert main(['train', str(TRAIN / 'simlpe.yaml'), '--out', str(tmp_path / 'run'), '--no-progress',
                 '--set', 'model.simlpe.chunk_frames=45', '--set', 'training.steps=1',
                 '--set', 'training.sample_every=0']) == 1
    assert ('model.simlpe: siMLPe chunk_frames must be in [0, future_frames], got 45 (this data: 30 seed '
            'frames, 30 future frames)') in capsys.readouterr().err
    assert main(['train', str(TRAIN / 'attention_wgan_gp.yaml'), '--out', str(tmp_path / 'tokens'),
                 '--no-progress', '--set', 'model.generator.frames_per_token=4', '--set', 'training.steps=1',
                 '--set', 'training.sample_every=0']) == 1
    assert ('model.generator: generator frames_per_token must be >= 1 and divide the seed and future frame '
            'counts (30, 30), got 4 (this data: 30 seed frames') in capsys.readouterr().err
    assert main(['train', str(TRAIN / 'attention_wgan_gp.yaml'), '--out', str(tmp_path / 'kernels'),
                 '--no-progress', '--set', 'model.generator.kernel_sizes=[3, 1, 3]',
                 '--set', 'training.steps=1', '--set', 'training.sample_every=0']) == 1
    assert ('model.generator.kernel_sizes must list 5 odd integers >= 1 (the encoder, decoder and head '
            'convolutions of layers 2), or be [] for kernel_size; got [3, 1, 3]') in capsys.readouterr().err
