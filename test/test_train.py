"""Training on the real pybullet clips: stage isolation, losses falling, exact resume, CLI and configs."""
import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from motion_synth_node.checkpoint import load_predictor, read_container
from motion_synth_node.cli import main
from motion_synth_node.errors import ConfigError
from motion_synth_node.models import SelfAttention
from motion_synth_node.training.config import load_train_config
from motion_synth_node.training.trainer import Trainer, load_dataset

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / 'config' / 'train' / 'attention_wgan_gp.yaml'
SHIPPED_RECIPE = REPO / 'config' / 'train' / 'default.yaml'       # the shipped default model's
TINY = ['model.generator.hidden=16', 'model.critic.hidden=16', 'model.classifier.hidden=16',
        'model.lstm.hidden=16', 'training.batch_size=8', 'training.num_threads=1', 'training.sample_every=0']


@pytest.fixture(scope='module')
def dataset():
    return load_dataset(str(REPO / 'config' / 'data' / 'pybullet.yaml'), progress=False)


def _snapshot(net):
    return {name: value.detach().clone() for name, value in net.named_parameters()}


def _changed(net, before):
    return {name for name, value in net.named_parameters() if not torch.equal(value, before[name])}


def test_each_stage_moves_only_its_own_network(dataset, tmp_path):
    config = load_train_config(DEFAULT, [*TINY, 'training.warmup_steps=0'])
    trainer = Trainer(config, dataset, tmp_path, progress=False)
    nets = {'generator': trainer.network, 'critic': trainer.critic, 'classifier': trainer.classifier}

    def run(stage, moving):
        for net in nets.values():
            net.zero_grad(set_to_none=True)
        before = {name: _snapshot(net) for name, net in nets.items()}
        stage()
        for name, net in nets.items():
            if name == moving:
                assert _changed(net, before[name]), f'{name} did not move in its own stage'
                assert all(p.requires_grad for p in net.parameters())
            else:
                assert not _changed(net, before[name]), f'{name} moved in the {moving} stage'
                assert all(p.grad is None for p in net.parameters()), f'a gradient reached the frozen {name}'
                assert all(p.requires_grad for p in net.parameters()), f'{name} left frozen'

    run(trainer.critic_stage, 'critic')
    run(trainer.classifier_stage, 'classifier')
    weights = trainer.loss_weights(0)
    assert weights['adversarial'] > 0 and weights['class'] > 0       # the generator stage uses D and C
    run(lambda: trainer.generator_stage(0), 'generator')


def test_warmup_schedule_and_lstm_weights(dataset, tmp_path):
    config = load_train_config(DEFAULT, [*TINY, 'training.warmup_steps=10', 'loss.reconstruction=100',
                                         'loss.reconstruction_final=10',
                                         'loss.reconstruction_decay_steps=10'])
    trainer = Trainer(config, dataset, tmp_path, progress=False)
    assert trainer.loss_weights(0)['adversarial'] == 0 and trainer.loss_weights(0)['reconstruction'] == 100
    assert trainer.loss_weights(15)['reconstruction'] == pytest.approx(55)
    assert trainer.loss_weights(30)['reconstruction'] == 10 and trainer.loss_weights(30)['adversarial'] == 1
    schedule = load_train_config(DEFAULT, [*TINY, 'training.steps=11', 'training.lr_generator=1.0e-3',
                                           'training.lr_generator_final=1.0e-4'])
    trainer = Trainer(schedule, dataset, tmp_path, progress=False)
    assert trainer.generator_lr(0) == 1e-3 and trainer.generator_lr(10) == pytest.approx(1e-4)
    trainer.generator_stage(5)
    assert trainer.optimizers['network'].param_groups[0]['lr'] == pytest.approx(5.5e-4)
    lstm_config = load_train_config(REPO / 'config/train/lstm.yaml', TINY)
    lstm = Trainer(lstm_config, dataset, tmp_path, progress=False)
    assert lstm.critic is None and lstm.loss_weights(10_000)['adversarial'] == 0


def _sets(*items):
    return [part for item in items for part in ('--set', item)]


def _rows(path):
    with open(path, newline='') as stream:
        return list(csv.DictReader(stream))


def test_short_real_training_lowers_blend_and_skeleton_losses(tmp_path):
    # a generator that starts from poses (not residual) must learn continuity and bone lengths
    out = tmp_path / 'run'
    code = main(['train', str(DEFAULT), '--out', str(out), '--no-progress',
                 *_sets('training.steps=60', 'training.warmup_steps=20', 'model.generator.residual=false',
                        'model.generator.prior=last', 'model.generator.travel_input=true',
                        'model.generator.travel_gain=1.0',
                        'loss.skeleton=1000.0', 'loss.blend=100.0', 'loss.reconstruction=0.0',
                        'loss.reconstruction_final=0.0', 'training.lr_generator=2.0e-3',
                        *[item for item in TINY if 'sample_every' not in item], 'training.sample_every=30')])
    assert code == 0
    rows = _rows(out / 'losses.csv')
    assert [int(r['step']) for r in rows] == list(range(1, 61))
    assert {r['stage'] for r in rows[:20]} == {'warmup'}
    assert {r['stage'] for r in rows[20:]} == {'adversarial'}
    for term, factor in (('blend', 0.7), ('skeleton', 0.5)):
        first = np.mean([float(r[term]) for r in rows[:5]])
        last = np.mean([float(r[term]) for r in rows[-10:]])
        assert last < factor * first, f'{term} did not fall: {first} -> {last}'
    assert all(r['wasserstein'] for r in rows[20:]) and all(r['gradient_penalty'] for r in rows[20:])
    # gamma of every attention layer moved away from 0 in real training
    tensors, meta = read_container(out / 'model.safetensors')
    gammas = [value.item() for name, value in tensors.items() if name.endswith('gamma')]
    assert gammas and all(g != 0 for g in gammas)
    # logs: TensorBoard events with the loss tags, sample rollouts, a loadable model
    _assert_events_match_csv(out)
    samples = {p.name for p in (out / 'samples').iterdir()}
    assert samples >= {'step_0000030.png', 'step_0000030.npz', 'final.png'}
    sample = np.load(out / 'samples' / 'final.npz')
    assert sample['positions'].shape[1:] == (30 + 4 * 30, 15, 3)
    predictor = load_predictor(out / 'model.safetensors')
    label = predictor.label_names[0]
    future = predictor.predict(predictor.seed_windows[label][None], predictor.label_vector(label)[None])
    assert future.shape == (1, 30, 15, 3) and np.isfinite(future).all()
    assert meta['extra']['step'] == 60 and 'val_mm_mean' in meta['extra']['eval']


def _event_scalars(folder) -> dict:
    """Read DIR/events back with TensorBoard's own reader: tag -> [(step, value)]."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    accumulator = EventAccumulator(str(folder), size_guidance={'scalars': 0})
    accumulator.Reload()
    return {tag: [(event.step, event.value) for event in accumulator.Scalars(tag)]
            for tag in accumulator.Tags()['scalars']}


def _assert_events_match_csv(out):
    """Every float column of losses.csv is a TensorBoard scalar loss/<column>, step for step, once."""
    rows = _rows(out / 'losses.csv')
    scalars = _event_scalars(out / 'events')
    logged = {key for key, value in rows[-1].items() if value and key not in ('step', 'stage', 'wall_s')}
    assert {'blend', 'skeleton', 'wasserstein'} <= logged
    assert {f'loss/{key}' for key in logged} <= set(scalars)
    for key in logged:
        expected = [(int(r['step']), float(r[key])) for r in rows if r[key]]
        steps, values = zip(*scalars[f'loss/{key}'], strict=True)
        assert list(steps) == [step for step, _ in expected], key
        np.testing.assert_allclose(values, [value for _, value in expected], rtol=1e-6, err_msg=key)


def _train(out, steps, *extra):
    return main(['train', str(DEFAULT), '--out', str(out), '--no-progress',
                 *_sets(f'training.steps={steps}', 'training.warmup_steps=2', 'training.checkpoint_every=3',
                        *TINY), *extra])


def test_resume_continues_exactly_like_an_uninterrupted_run(tmp_path, monkeypatch):
    assert _train(tmp_path / 'straight', 6) == 0
    # a run killed during step 5 (last checkpoint at step 3, rows 4 already logged)
    original = Trainer.train_step

    def dying(self):
        if self.step == 4:
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(Trainer, 'train_step', dying)
    assert _train(tmp_path / 'killed', 6) == 130
    monkeypatch.setattr(Trainer, 'train_step', original)
    assert len(_rows(tmp_path / 'killed' / 'losses.csv')) == 4
    assert _train(tmp_path / 'killed', 6, '--resume') == 0
    a = load_file(str(tmp_path / 'straight' / 'train_state.safetensors'))
    b = load_file(str(tmp_path / 'killed' / 'train_state.safetensors'))
    assert a.keys() == b.keys() and any(k.startswith('optimizer.critic.state') for k in a)
    for key in a:
        assert torch.equal(a[key], b[key]), f'{key} differs after resume'
    assert read_container(tmp_path / 'killed' / 'train_state.safetensors')[1]['step'] == 6
    straight, resumed = _rows(tmp_path / 'straight' / 'losses.csv'), _rows(tmp_path / 'killed' / 'losses.csv')
    assert [r['step'] for r in resumed] == [str(s) for s in range(1, 7)]
    for x, y in zip(straight, resumed, strict=True):
        assert {k: v for k, v in x.items() if k != 'wall_s'} == {k: v for k, v in y.items() if k != 'wall_s'}
    # TensorBoard sees each step once: the resumed file purges the killed run's steps 4-5
    assert len(list((tmp_path / 'killed' / 'events').glob('events.out.tfevents.*'))) == 2
    _assert_events_match_csv(tmp_path / 'killed')
    # resuming a finished run keeps its losses in the model and the summary
    losses = read_container(tmp_path / 'killed' / 'model.safetensors')[1]['extra']['losses']
    assert losses['step'] == 6 and losses['reconstruction'] > 0
    assert _train(tmp_path / 'killed', 6, '--resume') == 0
    assert read_container(tmp_path / 'killed' / 'model.safetensors')[1]['extra']['losses'] == losses
    assert json.loads((tmp_path / 'killed' / 'summary.json').read_text())['losses'] == losses
    # resuming with a changed model is refused
    dataset = load_dataset(str(REPO / 'config/data/pybullet.yaml'), progress=False)
    with pytest.raises(ConfigError, match='model.generator.hidden'):
        Trainer(load_train_config(DEFAULT, [*TINY, 'model.generator.hidden=32']), dataset,
                tmp_path / 'killed', progress=False).run(resume=True)
    # ... and so is resuming on other training data (one train label changed), with the same config
    config = load_train_config(DEFAULT, ['training.steps=6', 'training.warmup_steps=2',
                                         'training.checkpoint_every=3', *TINY])
    dataset.split('train').labels[0] = (dataset.split('train').labels[0] + 1) % len(dataset.label_names)
    with pytest.raises(ConfigError, match='the training data changed since the run started'):
        Trainer(config, dataset, tmp_path / 'killed', progress=False).run(resume=True)


@pytest.mark.parametrize('name', ['lstm', 'wgan_gp_no_attention', 'attention_wgan_gp_no_skel_blend'])
def test_ablation_and_lstm_configs_train_with_the_same_command(tmp_path, name):
    config = REPO / 'config' / 'train' / f'{name}.yaml'
    out = tmp_path / name
    code = main(['train', str(config), '--out', str(out), '--no-progress', '--set', 'training.steps=3',
                 '--set', 'training.warmup_steps=1', *_sets(*TINY)])
    assert code == 0
    predictor = load_predictor(out / 'model.safetensors')
    resolved = load_train_config(config)
    if name == 'lstm':
        assert predictor.kind == 'lstm' and predictor.name == 'lstm'
    else:
        assert predictor.kind == 'gan'
        has_attention = any(isinstance(m, SelfAttention) for m in predictor.network.modules())
        assert has_attention == resolved['model']['generator']['attention']
    if name != 'lstm':                  # an ablation is the default recipe less one part: same schedule
        assert resolved['training'] == load_train_config(DEFAULT)['training']
    if name == 'attention_wgan_gp_no_skel_blend':
        assert resolved['loss']['skeleton'] == 0 and resolved['loss']['blend'] == 0
        last = _rows(out / 'losses.csv')[-1]
        assert not last['skeleton'] and not last['blend']


def test_bad_configs_are_refused_with_the_key_named(tmp_path, capsys):
    with pytest.raises(ConfigError, match='unknown key .stepz.'):
        load_train_config(DEFAULT, ['training.stepz=3'])
    with pytest.raises(ConfigError, match='training.steps: expected an integer'):
        load_train_config(DEFAULT, ['training.steps=many'])
    with pytest.raises(ConfigError, match='KEY=VALUE'):
        load_train_config(DEFAULT, ['training.steps'])
    with pytest.raises(ConfigError, match='model.generator.travel_gain'):
        load_train_config(DEFAULT, ['model.generator.travel_gain=0.5', 'model.generator.prior=last'])
    with pytest.raises(ConfigError, match='model.generator.travel_input false needs residual'):
        load_train_config(DEFAULT, ['model.generator.travel_input=false', 'model.generator.residual=false',
                                    'model.generator.prior=last'])
    bad = tmp_path / 'bad.yaml'
    bad.write_text('model: {kind: diffusion}\n')
    with pytest.raises(ConfigError, match='model.kind'):
        load_train_config(bad)
    assert main(['train', str(bad)]) == 1
    assert 'model.kind' in capsys.readouterr().err
    assert main(['train', str(DEFAULT), '--out', str(tmp_path / 'none'), '--resume', '--no-progress',
                 *_sets(*TINY)]) == 1
    assert 'no ' in capsys.readouterr().err


def test_label_swapping_changes_labels_and_drops_their_reconstruction():
    from motion_synth_node.training.objectives import swap_labels

    torch.manual_seed(0)
    control = torch.eye(5)[torch.randint(0, 5, (400,))]
    swapped_control, swapped = swap_labels(control, 0.25)
    assert 0.15 < swapped.float().mean() < 0.35
    assert (swapped_control[swapped].argmax(1) != control[swapped].argmax(1)).all()
    assert torch.equal(swapped_control[~swapped], control[~swapped])
    assert torch.equal(swapped_control.sum(1), torch.ones(400))


@pytest.mark.parametrize('term', ['speed', 'floor'])
def test_extra_term_is_trained_and_logged(dataset, tmp_path, term):
    """loss.speed (lever L) and loss.floor (lever M) join the generator loss at their weight, each with
    its own losses.csv column."""
    config = load_train_config(DEFAULT, [*TINY, 'training.warmup_steps=5', f'loss.{term}=1000'])
    trainer = Trainer(config, dataset, tmp_path, progress=False)
    assert trainer.loss_weights(0)[term] == 1000 and trainer.loss_weights(10)[term] == 1000
    torch.manual_seed(0)
    terms = trainer.generator_stage(0)
    assert terms[term] > 0
    weights = trainer.loss_weights(0)
    total = sum(weights[name] * terms[name] for name in ('skeleton', 'blend', 'reconstruction', 'velocity',
                                                          term))
    assert terms['generator_total'] == pytest.approx(total, rel=1e-5)
    off = Trainer(load_train_config(DEFAULT, TINY), dataset, tmp_path / 'off', progress=False)
    assert term not in off.generator_stage(0)                         # weight 0: not computed
    assert main(['train', str(DEFAULT), '--out', str(tmp_path / 'run'), '--no-progress',
                 *_sets('training.steps=2', 'training.warmup_steps=1', f'loss.{term}=1000', *TINY)]) == 0
    rows = _rows(tmp_path / 'run' / 'losses.csv')
    assert all(float(row[term]) > 0 for row in rows if row['stage'] != 'critic')


@pytest.mark.slow
def test_default_config_reproduces_the_shipped_model(tmp_path):
    """The issue's 'done when': the default command on a fresh checkout (about 15 min on 2 cores)."""
    from motion_synth_node.checkpoint import default_checkpoint_path

    out = tmp_path / 'default'
    code = main(['train', str(SHIPPED_RECIPE), '--out', str(out), '--set', 'training.sample_every=0'])
    assert code == 0
    shipped = read_container(default_checkpoint_path())[1]['extra']
    ours = read_container(out / 'model.safetensors')[1]['extra']
    assert ours['step'] == shipped['step']
    for key in ('val_mm_mean', 'test_mm_mean'):
        assert ours['eval'][key] == pytest.approx(shipped['eval'][key], rel=0.2), key
    rows = _rows(out / 'losses.csv')[-100:]
    reconstruction = np.mean([float(r['reconstruction']) for r in rows])
    assert reconstruction < 2 * shipped['losses']['reconstruction'] + 1e-3


def test_training_reads_a_prepared_dataset_directory(dataset, tmp_path):
    prepared = tmp_path / 'prepared'
    dataset.save(prepared)
    out = tmp_path / 'run'
    assert main(['train', str(DEFAULT), '--out', str(out), '--no-progress',
                 *_sets(f'data={prepared}', 'training.steps=2', 'training.warmup_steps=1', *TINY)]) == 0
    meta = read_container(out / 'model.safetensors')[1]
    expected = {name: len(dataset.split(name)) for name in ('train', 'val', 'test')}
    assert meta['data_summary']['windows'] == expected
    with pytest.raises(ConfigError, match='neither a data config'):
        load_dataset(str(tmp_path / 'missing'))
