"""Issue 9 training levers on the real pybullet data: seam term forms, transition windows, body scaling,
time warping, long rollouts with a long-window critic, recovery windows, drift seeds."""
from pathlib import Path

import numpy as np
import pytest
import torch

from motion_synth_node.checkpoint import load_predictor
from motion_synth_node.cli import main
from motion_synth_node.data.config import load_data_config
from motion_synth_node.data.prepared import prepare_dataset
from motion_synth_node.errors import ConfigError
from motion_synth_node.losses import blend_loss
from motion_synth_node.models.bones import bone_lengths
from motion_synth_node.training.config import load_train_config
from motion_synth_node.training.levers import (
    TRANSITION_BLEND_FRAMES,
    DriftSeeds,
    matching_features,
    recovery_windows,
    scale_bodies,
    transition_windows,
)
from motion_synth_node.training.trainer import load_dataset

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / 'config' / 'train' / 'attention_wgan_gp.yaml'
DATA = REPO / 'config' / 'data'
TINY = ['model.generator.hidden=16', 'model.critic.hidden=16', 'model.classifier.hidden=16',
        'training.batch_size=8', 'training.num_threads=1', 'training.sample_every=0']


@pytest.fixture(scope='module')
def dataset():
    return load_dataset(str(DATA / 'pybullet.yaml'), progress=False)


def test_seam_term_forms_aim_at_the_last_pose_or_its_constant_velocity_continuation(dataset):
    windows = torch.from_numpy(dataset.split('train').windows[:4])
    seed = windows[:, :30]
    held = seed[:, -1:].repeat(1, 30, 1, 1)                                 # z_0 = x_T
    moving = (seed[:, -1:] + torch.arange(1, 31)[None, :, None, None] * (seed[:, -1:] - seed[:, -2:-1]))
    assert blend_loss(seed, held, 'pose') == 0
    assert blend_loss(seed, moving, 'velocity') < 1e-10
    assert blend_loss(seed, held, 'velocity') > 0 and blend_loss(seed, moving, 'pose') > 0
    with pytest.raises(ValueError, match='blend loss form'):
        blend_loss(seed, held, 'nearest')


def test_transition_windows_join_a_real_seed_to_another_labels_real_future(dataset):
    split = dataset.split('train')
    generator = torch.Generator().manual_seed(0)
    index = torch.randint(len(split), (64,), generator=generator)
    windows = torch.from_numpy(split.windows[index.numpy()])
    labels = torch.from_numpy(split.labels[index.numpy()])
    mixed, new_labels = transition_windows(windows, labels, 0.5, 30, generator)
    changed = torch.nonzero(new_labels != labels).flatten()
    assert 16 <= len(changed) <= 48
    assert torch.equal(mixed[:, :30], windows[:, :30])                      # seeds stay real
    for row in changed.tolist():
        tail = 30 + TRANSITION_BLEND_FRAMES
        partners = [j for j in range(64) if labels[j] == new_labels[row]
                    and torch.equal(mixed[row, tail:], windows[j, tail:])]
        assert partners                                                    # the future is another real clip's
        expected = 2 * windows[row, 29] - windows[row, 28]                 # eased in at constant velocity
        torch.testing.assert_close(mixed[row, 30], expected, atol=1e-5, rtol=0)
    untouched = new_labels == labels
    assert torch.equal(mixed[untouched], windows[untouched])


def test_body_scaling_scales_every_bone_within_the_range(dataset):
    windows = torch.from_numpy(dataset.split('train').windows[:32])
    scaled = scale_bodies(windows, 0.15, torch.Generator().manual_seed(1))
    ratio = bone_lengths(scaled, dataset.skeleton) / bone_lengths(windows, dataset.skeleton)
    per_window = ratio.flatten(1)
    assert torch.allclose(per_window, per_window[:, :1], atol=1e-4)         # one factor per window
    assert per_window.min() >= 0.85 - 1e-6 and per_window.max() <= 1.15 + 1e-6
    assert per_window.std() > 0.02
    assert scale_bodies(windows, 0.0) is windows


def test_recovery_seeds_tilt_rigidly_about_the_root_and_their_future_straightens_up(dataset):
    windows = torch.from_numpy(dataset.split('train').windows[:64]).float()      # (B, 30 + 2 x 30, J, 3)
    tilted = recovery_windows(windows, 20.0, 0.0, 0.5, 30, 30, torch.Generator().manual_seed(2))
    moved = (tilted - windows).norm(dim=-1).amax(dim=(1, 2)) > 1e-4
    assert 16 < moved.sum() < 48                                                   # about half the rows
    torch.testing.assert_close(tilted[~moved], windows[~moved])
    torch.testing.assert_close(tilted[:, 29, 0], windows[:, 29, 0])               # the pivot: last seed root
    torch.testing.assert_close(tilted[:, 59:], windows[:, 59:], atol=1e-5, rtol=0)  # upright again after T_f
    lengths = bone_lengths(windows, dataset.skeleton)
    torch.testing.assert_close(bone_lengths(tilted, dataset.skeleton), lengths, atol=1e-5, rtol=0)  # rigid

    def up_angle(w):                               # degrees between the last seed frame's root->neck and z
        spine = w[:, 29, 1:].mean(1) - w[:, 29, 0]
        return torch.rad2deg(torch.acos(spine[:, 2] / spine.norm(dim=-1)))

    change = (up_angle(tilted) - up_angle(windows))[moved].abs()
    assert change.max() <= 20.0 + 1e-3 and change.max() > 5.0
    halfway = (tilted[:, 44] - windows[:, 44]).norm(dim=-1).mean()                # eased: half the tilt
    assert 0 < halfway < (tilted[:, 29] - windows[:, 29]).norm(dim=-1).mean()
    assert recovery_windows(windows, 20.0, 0.3, 0.0, 30, 30) is windows
    lifted = recovery_windows(windows, 0.0, 0.3, 1.0, 30, 30, torch.Generator().manual_seed(3))
    rise = (lifted - windows)[..., 2]                                             # (B, T, J): z only
    assert (lifted - windows)[..., :2].abs().max() < 1e-6
    assert rise[:, :30].std(dim=(1, 2)).max() < 1e-5                              # one lift per seed
    assert rise[:, 29, 0].abs().max() <= 0.3 + 1e-6 and rise[:, 29, 0].abs().max() > 0.1
    torch.testing.assert_close(rise[:, 44], rise[:, 29] / 2, atol=1e-5, rtol=0)   # eased out linearly
    torch.testing.assert_close(rise[:, 59:], torch.zeros_like(rise[:, 59:]))


def test_time_warp_adds_faster_and_slower_train_windows(dataset):
    warped = prepare_dataset(DATA / 'pybullet_augment.yaml', progress=False)
    assert len(warped.split('train')) > 2.5 * len(dataset.split('train'))
    assert len(warped.split('val')) == len(dataset.split('val'))         # held-out data stays real
    assert len(warped.split('test')) == len(dataset.split('test'))
    walk = warped.label_names.index('walk')

    def speed(windows):
        return np.linalg.norm(np.diff(windows[:, :, 0, :2], axis=1), axis=-1).mean(1)   # root m/frame

    plain = speed(dataset.split('train').windows[dataset.split('train').labels == walk])
    mixed = speed(warped.split('train').windows[warped.split('train').labels == walk])
    assert mixed.max() > 1.15 * plain.max() and mixed.min() < 0.85 * plain.min()
    with pytest.raises(ConfigError, match='time_warp'):
        load_data_config({'sources': ['pybullet'], 'time_warp': [0.0]})


def test_every_lever_trains_on_real_data_and_the_model_keeps_its_motion_database(tmp_path):
    out = tmp_path / 'levers'
    sets = [*TINY, 'training.steps=3', 'training.warmup_steps=1', f'data={DATA / "pybullet_long.yaml"}',
            'training.rollout_windows=4', 'training.critic_long=true', 'training.transition_fraction=0.5',
            'training.body_scale=0.15', 'loss.blend_form=velocity', 'training.control_swap_fraction=0.25',
            'training.seed_noise_m=0.02', 'training.recovery_fraction=0.5',
            'training.recovery_lift_m=0.2', 'training.drift_fraction=0.5', 'training.drift_horizons=2',
            'training.adversarial_real_seeds_only=true',            # with the long critic: one score per row
            'training.variety_samples=2']
    assert main(['train', str(DEFAULT), '--out', str(out), '--no-progress',
                 *[part for item in sets for part in ('--set', item)]]) == 0
    predictor = load_predictor(out / 'model.safetensors')
    assert predictor.metadata['train_config']['training']['critic_long'] is True
    assert predictor.metadata['train_config']['training']['seed_noise_m'] == 0.02
    assert predictor.motion_db is not None and predictor.motion_db.has_label('run')
    with pytest.raises(ConfigError, match='blend_form'):
        load_train_config(DEFAULT, ['loss.blend_form=nearest'])
    with pytest.raises(ConfigError, match='transition_fraction'):
        load_train_config(DEFAULT, ['training.transition_fraction=2'])
    with pytest.raises(ConfigError, match='seed_noise_m'):
        load_train_config(DEFAULT, ['training.seed_noise_m=-0.1'])
    with pytest.raises(ConfigError, match='recovery_tilt_degrees'):
        load_train_config(DEFAULT, ['training.recovery_tilt_degrees=120'])
    with pytest.raises(ConfigError, match='drift_horizons'):
        load_train_config(DEFAULT, ['training.drift_horizons=0.5'])
    with pytest.raises(ConfigError, match='variety_samples'):
        load_train_config(DEFAULT, ['training.variety_samples=0'])


def test_adversarial_term_can_skip_the_rows_whose_seed_the_trainer_made(dataset, tmp_path):
    """training.adversarial_real_seeds_only (lever N): drift and recovery rows are marked and left out of
    the adversarial term; a transition row keeps its real seed and stays in."""
    from motion_synth_node.training.trainer import Trainer

    def trainer(*sets):
        config = load_train_config(DEFAULT, [*TINY, 'training.warmup_steps=0', 'training.batch_size=32',
                                             *sets])
        return Trainer(config, dataset, tmp_path / '_'.join(sets), progress=False)

    plain = trainer('training.transition_fraction=1', 'training.recovery_fraction=0')   # the default has J
    _, _, made_seed = plain.sample_generator_batch(transitions=True)
    assert not made_seed.any()                                     # real seeds (transitions keep theirs)
    mixed = trainer('training.recovery_fraction=0.5', 'training.recovery_lift_m=0.2',
                    'training.drift_fraction=0.25')
    windows, _, made_seed = mixed.sample_generator_batch(transitions=True)
    assert 0 < made_seed.sum() < len(made_seed) == len(windows)
    only_made = trainer('training.recovery_fraction=1', 'training.recovery_lift_m=0.2',
                        'training.adversarial_real_seeds_only=true')
    torch.manual_seed(0)
    assert only_made.generator_stage(0)['adversarial'] == 0.0       # every row made: nothing left to score
    kept = trainer('training.recovery_fraction=1', 'training.recovery_lift_m=0.2',
                   'training.adversarial_real_seeds_only=false')
    torch.manual_seed(0)
    assert kept.generator_stage(0)['adversarial'] != 0.0


def test_seed_noise_moves_the_seed_and_leaves_the_real_windows(dataset):
    """training.seed_noise_m: the rollout starts from the perturbed pose; the real windows stay real."""
    from motion_synth_node.training.rollout import rollout

    seed_frames, future_frames = dataset.seed_frames, dataset.future_frames
    windows = torch.from_numpy(dataset.split('train').windows[:4]).float()          # canonical, metres
    control = torch.eye(len(dataset.label_names))[torch.from_numpy(dataset.split('train').labels[:4])]

    def hold(seed, control):                           # the network holds the last seed pose still
        return seed[:, -1:].expand(-1, future_frames, -1, -1)

    offset = torch.randn(4, 1, *windows.shape[2:], generator=torch.Generator().manual_seed(0)) * 0.02
    args = (hold, windows, control, dataset.normalizer, dataset.skeleton, seed_frames, future_frames, 2)
    clean, noisy = rollout(*args), rollout(*args, seed_offset=offset)
    torch.testing.assert_close(clean.generated[:, 0], windows[:, seed_frames - 1], atol=1e-5, rtol=0)
    torch.testing.assert_close(noisy.generated[:, 0], windows[:, seed_frames - 1] + offset[:, 0],
                               atol=1e-5, rtol=0)
    torch.testing.assert_close(noisy.real, clean.real)                 # what the rollout is scored on
    # the skeleton loss keeps measuring against the real bones, not the perturbed ones
    torch.testing.assert_close(bone_lengths(noisy.reference, dataset.skeleton),
                               bone_lengths(clean.reference, dataset.skeleton), atol=1e-5, rtol=0)
    moved = bone_lengths(noisy.seed, dataset.skeleton) - bone_lengths(clean.seed, dataset.skeleton)
    assert moved.abs().max() > 1e-3                                           # the seed's bones did move


def test_default_recipe_ships_levers_b_i_j_n_and_the_turn_prior_and_keeps_the_other_levers_off():
    config = load_train_config(DEFAULT)
    assert config['loss']['blend_form'] == 'velocity' and config['model']['generator']['prior'] == 'turn'
    lever_jn = {'recovery_fraction': 0.5, 'recovery_lift_m': 0.2, 'adversarial_real_seeds_only': True}
    assert {key: config['training'][key] for key in lever_jn} == lever_jn
    assert config['training']['recovery_tilt_degrees'] == 45
    paper = load_train_config(DEFAULT.with_name('attention_wgan_gp_paper.yaml'))
    assert paper['loss']['blend_form'] == 'pose' and paper['model']['generator']['prior'] == 'last'
    assert paper['training']['recovery_fraction'] == 0
    assert not paper['training']['adversarial_real_seeds_only']
    paper_with_jn = {**paper, 'training': {**paper['training'], **lever_jn}}
    assert {**paper_with_jn, 'loss': config['loss'], 'model': config['model']} == config   # nothing else
    assert {k: v for k, v in paper['loss'].items() if k != 'blend_form'} == \
        {k: v for k, v in config['loss'].items() if k != 'blend_form'}
    assert config['training']['transition_fraction'] == 0 and config['training']['body_scale'] == 0
    assert config['training']['critic_long'] is False and config['training']['rollout_windows'] == 2
    assert config['training']['drift_fraction'] == 0
    assert load_data_config(DATA / 'pybullet.yaml')['time_warp'] == []


def _still_generator(dataset):
    """A real (untrained) Attention WGAN-GP generator with the paper's prior: it holds the last seed pose."""
    from motion_synth_node.models import Generator, GeneratorConfig

    network = Generator(GeneratorConfig(dataset.skeleton.num_joints, len(dataset.label_names), 30, 30,
                                        hidden=16, prior='last'))
    network.set_normalizer(dataset.normalizer.mean, dataset.normalizer.std)
    return network


def _train_windows(dataset) -> tuple[torch.Tensor, torch.Tensor]:
    """(N, 90, J, 3) training windows (seed and two futures) and their (N,) labels."""
    split = dataset.split('train')
    return torch.from_numpy(split.windows[:, :90]).float(), torch.from_numpy(split.labels).long()


def test_drift_seeds_roll_the_forecaster_on_and_start_over_when_lost(dataset):
    windows, labels = _train_windows(dataset)
    pool = DriftSeeds(windows, labels, 30, 30, dataset.skeleton, dataset.fps, 16, 1e9,
                      torch.Generator().manual_seed(0))
    start_labels = pool.seed_labels.clone()
    last = pool.seeds[:, -1].clone()
    pool.seeds[3] = float('nan')                                           # a rollout that blew up
    pool.advance(_still_generator(dataset), dataset.normalizer, len(dataset.label_names))
    kept = torch.arange(16) != 3
    assert torch.equal(pool.horizons, kept.long())                          # row 3 started over
    assert torch.isfinite(pool.seeds).all() and torch.equal(pool.seed_labels[kept], start_labels[kept])
    # one horizon of the still network: the whole seed is the last pose, canonical on itself
    still = pool.seeds[kept]
    torch.testing.assert_close(still, still[:, -1:].expand_as(still), atol=1e-5, rtol=0)
    assert still[:, -1, 0, :2].abs().max() < 1e-5
    heights = last[kept][..., 2]
    torch.testing.assert_close(still[:, -1, :, 2], heights, atol=1e-5, rtol=0)   # the pose itself, moved
    state = pool.state()
    again = DriftSeeds(windows, labels, 30, 30, dataset.skeleton, dataset.fps, 16, 1e9,
                       torch.Generator().manual_seed(5))
    again.load_state(state)
    assert torch.equal(again.seeds, pool.seeds) and torch.equal(again.horizons, pool.horizons)


def test_drift_seeds_take_the_nearest_real_future_of_their_label_eased_in_over_a_horizon(dataset):
    windows, labels = _train_windows(dataset)
    pool = DriftSeeds(windows, labels, 30, 30, dataset.skeleton, dataset.fps, 8, 8.0,
                      torch.Generator().manual_seed(1))
    walk, run = dataset.label_names.index('walk'), dataset.label_names.index('run')
    real = int(torch.nonzero(labels == walk)[5])
    pool.seeds[0], pool.seed_labels[0] = windows[real, :30], walk           # a seed that is real
    pool.seeds[1] = windows[real, :30] + torch.tensor([0.0, 0.0, 0.4])      # the same, floating 0.4 m
    pool.seed_labels[1] = walk
    pool.seeds[2], pool.seed_labels[2] = windows[real, :30], run            # a walk seed asked to run
    matched = pool.matched(torch.arange(3))
    assert torch.equal(matched[:, :30], pool.seeds[:3])
    ease = (1 - torch.arange(60) / 30).clamp_min(0)[:, None, None]
    offset = 2 * windows[real, 29] - windows[real, 28] - windows[real, 30]
    torch.testing.assert_close(matched[0, 30:], windows[real, 30:] + ease * offset,
                               atol=1e-5, rtol=0)                          # its own future, eased in
    for row in range(3):
        torch.testing.assert_close(matched[row, 30], 2 * pool.seeds[row, -1] - pool.seeds[row, -2],
                                   atol=1e-5, rtol=0)                      # starts at constant velocity
        tail = matched[row, 60:]                                           # after the ease: real frames
        same = (windows[:, 60:] - tail).flatten(1).abs().amax(1) < 1e-6
        assert labels[same].tolist() and set(labels[same].tolist()) == {pool.seed_labels[row].item()}
    # the floating seed's target comes down to the floor within the horizon
    assert matched[1, 59, 0, 2] < matched[1, 30, 0, 2] - 0.35
    features = matching_features(windows[:2], 30, dataset.fps)
    assert features.shape == (2, 2 * dataset.skeleton.num_joints * 3)
    batch, batch_labels = windows[:64], labels[:64]
    mixed, mixed_labels = pool.replace(batch, batch_labels, 0.5)
    changed = torch.nonzero((mixed != batch).flatten(1).any(1)).flatten()
    assert 1 <= len(changed) <= 8
    untouched = torch.ones(64, dtype=torch.bool)
    untouched[changed] = False
    assert torch.equal(mixed[untouched], batch[untouched])
    assert pool.replace(batch, batch_labels, 0.0)[0] is batch


def test_drift_seeds_matched_on_the_pose_alone_give_a_slowed_pose_the_real_speed(dataset):
    """training.drift_velocity_weight=0: a seed frozen in a real pose gets that window's real future."""
    windows, labels = _train_windows(dataset)
    walk = dataset.label_names.index('walk')
    real = int(torch.nonzero(labels == walk)[5])
    frozen = windows[real, 29].expand(30, -1, -1).clone()                  # a real pose, speed lost
    features = matching_features(frozen[None].expand(2, -1, -1, -1), 30, dataset.fps, 0.0)
    assert torch.count_nonzero(features[:, features.shape[1] // 2:]) == 0
    tails = {}
    for weight in (0.0, 1.0):
        pool = DriftSeeds(windows, labels, 30, 30, dataset.skeleton, dataset.fps, 4, 8.0,
                          torch.Generator().manual_seed(1), velocity_weight=weight)
        pool.seeds[0], pool.seed_labels[0] = frozen, walk
        tails[weight] = pool.matched(torch.arange(1))[0, 60:]               # after the ease: real frames
    torch.testing.assert_close(tails[0.0], windows[real, 60:], atol=1e-6, rtol=0)
    # with the velocity in the match the frozen pose is given another, slower window
    other = int(torch.nonzero((windows[:, 60:] - tails[1.0]).flatten(1).abs().amax(1) < 1e-6)[0])
    step = (windows[:, 29] - windows[:, 28]).norm(dim=-1).mean(dim=-1)         # (N,) last seed step
    assert other != real and step[other] < step[real]
    with pytest.raises(ConfigError, match='drift_velocity_weight'):
        load_train_config(DEFAULT, ['training.drift_velocity_weight=-1'])


def test_drift_seeds_resume_exactly(tmp_path, monkeypatch):
    from safetensors.torch import load_file

    from motion_synth_node.training.trainer import Trainer

    def train(out, *extra):
        sets = [*TINY, 'training.steps=4', 'training.warmup_steps=1', 'training.checkpoint_every=2',
                'training.drift_fraction=0.5', 'training.drift_horizons=2']
        return main(['train', str(DEFAULT), '--out', str(out), '--no-progress',
                     *[part for item in sets for part in ('--set', item)], *extra])

    assert train(tmp_path / 'straight') == 0
    original = Trainer.train_step

    def dying(self):                                   # killed during step 4 (checkpoint at step 2)
        if self.step == 3:
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(Trainer, 'train_step', dying)
    assert train(tmp_path / 'killed') == 130
    monkeypatch.setattr(Trainer, 'train_step', original)
    assert train(tmp_path / 'killed', '--resume') == 0
    a = load_file(str(tmp_path / 'straight' / 'train_state.safetensors'))
    b = load_file(str(tmp_path / 'killed' / 'train_state.safetensors'))
    assert a.keys() == b.keys() and 'drift.seeds' in a
    for key in a:
        assert torch.equal(a[key], b[key]), f'{key} differs after resume'


def test_the_long_critic_sees_a_detached_rollout_with_gradients_and_from_the_seed_it_began(dataset):
    """critic_long + detach_rollout: detaching cuts windows apart, not the critic's gradient."""
    from motion_synth_node.training.objectives import long_motion
    from motion_synth_node.training.rollout import rollout

    seed_frames, future_frames = dataset.seed_frames, dataset.future_frames
    windows = torch.from_numpy(dataset.split('train').windows[:4]).float()
    control = torch.eye(len(dataset.label_names))[torch.from_numpy(dataset.split('train').labels[:4])]
    gain = torch.nn.Parameter(torch.tensor(1.0))

    def hold(seed, control):                           # holds the last seed pose, times a learnable gain
        return gain * seed[:, -1:].expand(-1, future_frames, -1, -1)

    offset = torch.full((4, 1, *windows.shape[2:]), 0.05)
    roll = rollout(hold, windows, control, dataset.normalizer, dataset.skeleton, seed_frames,
                   future_frames, 2, detach=True, seed_offset=offset)
    long = long_motion(roll)
    assert long.shape == (4, seed_frames + 2 * future_frames, *windows.shape[2:])
    torch.testing.assert_close(long[:, :seed_frames], windows[:, :seed_frames] + offset)   # no jump
    long.sum().backward()
    assert gain.grad is not None and gain.grad.abs() > 0


def test_a_transition_row_keeps_one_body_when_bodies_are_scaled(dataset, tmp_path):
    """transition_fraction with body_scale: the future a row is given is scaled as its own seed is."""
    from motion_synth_node.models.bones import bone_lengths
    from motion_synth_node.training.trainer import Trainer

    config = load_train_config(DEFAULT, [*TINY, 'training.warmup_steps=0', 'training.batch_size=32',
                                         'training.transition_fraction=1', 'training.body_scale=0.15',
                                         'training.recovery_fraction=0'])
    windows, _, _ = Trainer(config, dataset, tmp_path / 't', progress=False).sample_generator_batch(
        transitions=True)
    seed = bone_lengths(windows[:, :dataset.seed_frames], dataset.skeleton).mean(dim=(1, 2))
    future = bone_lengths(windows[:, dataset.seed_frames:], dataset.skeleton).mean(dim=(1, 2))
    torch.testing.assert_close(future / seed, torch.ones_like(seed), atol=0.05, rtol=0)   # the ease-in: 2 %
    assert (seed.max() / seed.min()) > 1.1                         # the bodies were scaled


def test_the_variety_loss_keeps_per_row_the_rollout_nearest_the_real_future_and_only_its_gradient(dataset):
    """training.variety_samples (lever V): of S rollouts per row the one nearest the real future is kept."""
    from motion_synth_node.training.rollout import best_of, rollout

    seed_frames, future_frames, rows, samples = dataset.seed_frames, dataset.future_frames, 4, 3
    windows = torch.from_numpy(dataset.split('train').windows[:rows]).float()
    control = torch.eye(len(dataset.label_names))[torch.from_numpy(dataset.split('train').labels[:rows])]
    # sample s of row b is shifted by 2 m times a different permutation entry: 0 m is nearest the real future
    order = torch.tensor([[0, 1, 2], [2, 0, 1], [1, 2, 0], [0, 2, 1]])              # (rows, samples)
    shift = torch.nn.Parameter((2.0 * order.T.reshape(-1)).view(samples * rows, 1, 1, 1))

    def hold(seed, control):                           # holds the last seed pose, shifted per sample and row
        return seed[:, -1:].expand(-1, future_frames, -1, -1) + shift

    roll = rollout(hold, windows.repeat(samples, 1, 1, 1), control.repeat(samples, 1), dataset.normalizer,
                   dataset.skeleton, seed_frames, future_frames, 2)
    kept = best_of(roll, samples, 2)
    assert kept.future.shape == (2 * rows, future_frames, *windows.shape[2:])
    assert kept.generated.shape == (rows, 2 * future_frames, *windows.shape[2:])
    plain = rollout(lambda seed, control: seed[:, -1:].expand(-1, future_frames, -1, -1), windows, control,
                    dataset.normalizer, dataset.skeleton, seed_frames, future_frames, 2)
    for name in ('future', 'target', 'seed', 'real', 'control', 'generated', 'start'):
        torch.testing.assert_close(getattr(kept, name), getattr(plain, name), atol=1e-5, rtol=0)
    kept.future.sum().backward()
    used = (shift.grad.view(samples, rows) != 0)
    assert torch.equal(used, (order == 0).T)                         # the kept samples' gradients only
    # rows without ground truth (a swapped label) keep sample 0, whatever their error
    unscored = best_of(roll, samples, 2, row_weight=torch.tensor([1.0, 0.0, 0.0, 1.0]))
    torch.testing.assert_close(unscored.future.view(2, rows, -1)[:, 1],
                               roll.future.view(2, samples, rows, -1)[:, 0, 1])
