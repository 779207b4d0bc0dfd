"""Realism of the served path on the real pybullet clips: real motion passes, a frozen pose fails."""
import json

import numpy as np
import pytest

from motion_synth_node.cli import main
from motion_synth_node.data import load_clips
from motion_synth_node.errors import ConfigError
from motion_synth_node.evaluation import evaluate as ev
from motion_synth_node.evaluation import realism
from motion_synth_node.evaluation.cli import load_eval_config, obtain_recognizer
from motion_synth_node.evaluation.report import write_report
from motion_synth_node.predictor import ZeroVelocityPredictor

DATA = 'config/data/pybullet.yaml'
QUICK = 'config/eval/quick.yaml'


@pytest.fixture(scope='module')
def setting(tmp_path_factory):
    config = load_eval_config(QUICK)
    data = ev.load_eval_data(config, data_config=DATA)
    recognizer = obtain_recognizer(tmp_path_factory.mktemp('rec') / 'recognizer.safetensors', data, config,
                                   progress=False)
    return config, data, recognizer, ev.build_references(data, recognizer, config)


def replay_clips():
    """The training takes (pybullet.yaml holds out 0walk_forward, turn_left1, turn_right1)."""
    held_out = {'0walk_forward', 'turn_left1', 'turn_right1'}
    return [clip for clip in load_clips(['pybullet']) if clip.take not in held_out]


@pytest.fixture(scope='module')
def replay():
    """Replays the training takes; kick and punch held to 90 frames, as training windows pad them."""
    return realism.ReplayPredictor(replay_clips(), min_frames=90)


def test_reference_holds_the_real_statistics_and_real_against_real_rows(setting):
    config, data, recognizer, references = setting
    reference = references.realism
    # the recogniser's real accuracy per label is read at the realism stride, as the generated frames are
    stride = config.realism_config().recognizer_stride
    assert stride != config.recognizer_stride                                   # quick.yaml: 15 and 10
    hits = recognizer.predict_sequence(data.reference_windows, stride) == data.reference_labels[:, None]
    assert reference.recognizer_real == {data.label_names[k]: float(hits[data.reference_labels == k].mean())
                                         for k in np.unique(data.reference_labels)}
    assert set(reference.speed) == set(data.label_names)
    assert [data.skeleton.joint_names[i] for i in reference.feet] == ['right_ankle', 'left_ankle']
    # distinct frames only (to 0.1 mm): the ~1,500 frames of the overlapping windows of one walk cycle of
    # 38 frames and its mirror image come down to about 2 x 38 (a few repeated cycles round apart)
    walk = reference.bank.poses('walk')
    assert 2 * 38 <= len(walk) <= 100
    assert 0.8 < reference.pelvis_height['walk'] < 0.95 and reference.pelvis_height['crawl'] < 0.6
    assert reference.speed['run'] > reference.speed['walk'] > 0
    # the real motion as trained (90-frame windows), not the evaluation's 120-frame ground truth: kick,
    # shorter than a window, is held to 90 frames in training, not to 120
    windows, labels, mirrored = data.as_trained
    assert windows.shape[1] == 90 and data.train_windows.shape[1] == 120
    kick = data.label_names.index('kick')
    trained_kick = windows[(labels == kick) & ~mirrored]
    longer_kick = data.train_windows[(data.train_labels == kick) & ~data.train_mirrored]
    assert reference.speed['kick'] == pytest.approx(realism.limb_speed(trained_kick, data.fps))
    assert reference.speed['kick'] > 1.2 * realism.limb_speed(longer_kick, data.fps)
    rows = {row['label']: row for row in reference.rows}
    for label in ('walk', 'turn_left', 'turn_right'):          # another take of the same action
        assert rows[label]['source'].startswith('another take')
        assert 15 < rows[label]['pose_mm'] < 45
        assert 0.85 < rows[label]['speed_ratio'] < 1.05
        assert 0.8 < rows[label]['energy_ratio'] < 1.2               # travel included
        assert rows[label]['pelvis_ratio'] == pytest.approx(1.0, abs=0.02)
        assert rows[label]['foot_depth_max_mm'] == 0.0
    assert rows['kick']['source'].startswith('mirrored')
    assert rows['kick']['speed_ratio'] == pytest.approx(1.0)
    assert rows['kick']['energy_ratio'] == pytest.approx(1.0)              # a mirror moves as much
    assert reference.energy['run'] > reference.energy['walk'] > reference.speed['walk']


def test_real_motion_through_the_synthesizer_meets_the_targets(setting, replay):
    config, _, recognizer, references = setting
    options = realism.RealismConfig.from_dict({'seconds': [4], 'switch_from': ['walk'], 'matrix_seconds': [],
                                               'switch_lead_s': 1.0})
    rows = realism.evaluate_realism(replay, references.realism, recognizer, options)['served']
    own = {row['label']: row for row in rows if row['condition'] == realism.OWN}
    switched = {row['label']: row for row in rows if row['condition'] == realism.SWITCH}
    assert len(own) == 17 and len(switched) == 16 and all(r['source'] == 'walk' for r in switched.values())
    one_shots = ('getup_facedown', 'getup_faceup', 'kick', 'punch')
    for row in [*own.values(), *switched.values()]:
        # real frames of the asked label; kick and punch loop through a cross-fade (blended poses), the
        # get-ups go back and forth on their own poses
        assert row['pose_mm'] < (20.0 if row['label'] in ('kick', 'punch') else 1.0), row
        assert row['foot_depth_max_mm'] < 1.0
    for label in one_shots:                # played on past the clip's end (looped), not frozen on its end
        assert own[label]['speed_ratio'] > 0.5 and switched[label]['speed_ratio'] > 0.5, label
        assert own[label]['seam_ratio'] > 0.2 and switched[label]['seam_ratio'] > 0.2, label
    for label in ('walk', 'run', 'turn_left', 'dance_a'):       # cyclic, even pace: real pace continues
        for row in (own[label], switched.get(label, own[label])):
            assert row['speed_ratio'] == pytest.approx(1.0, abs=0.2), row
            assert row['energy_ratio'] == pytest.approx(1.0, abs=0.2), row
            assert row['pelvis_ratio'] == pytest.approx(1.0, abs=0.05), row
            # two seams in the last 2 s: real steps at two phases of the cycle against the mean step
            assert row['seam_ratio'] == pytest.approx(1.0, abs=0.3), row
    # real playback flows through the seams; single rows stray where a seam falls by a fast change
    # of speed (roll's clip starts with a near-still frame: 3.5 mm, then 46 mm)
    continuity = [row['seam_continuity'] for row in [*own.values(), *switched.values()]]
    assert np.median(continuity) == pytest.approx(1.0, abs=0.05)
    assert all(0.7 < value < 1.4 for value in continuity), continuity
    assert own['walk']['pass'], own['walk']
    # every target met where the seams fall at typical phases (2 seams per 2 s: phase noise) and the quick
    # recogniser reads the label
    assert all(own[label]['pass'] for label in ('walk', 'run', 'dance_a', 'turn_right'))
    assert all(switched[label]['pass'] for label in ('dance_a', 'turn_right'))
    metrics = realism.summary_metrics({'served': rows}, options)
    assert metrics['realism_pose_mm_switch@4s'] < 1.0


def test_a_frozen_pose_scores_zero_distance_but_fails_on_speed_and_seams(setting):
    config, data, recognizer, references = setting
    frozen = ZeroVelocityPredictor(data.skeleton, data.label_names, data.fps, data.seed_frames,
                                   data.step_frames)
    options = realism.RealismConfig.from_dict({'seconds': [2, 4], 'switch_from': ['walk', 'nonexistent'],
                                               'matrix_seconds': [2], 'switch_lead_s': 0.0})
    seeds = {data.label_names[k]: data.reference_windows[data.reference_indices(k)[0], :data.seed_frames]
             for k in np.unique(data.reference_labels)}
    rows = realism.evaluate_realism(frozen, references.realism, recognizer, options,
                                    fallback_seeds=seeds)['served']
    assert frozen.seed_windows == {}                                     # the caller's predictor untouched
    # own seeds and switches from walk at 2 and 4 s (the missing source skipped), the matrix at 2 s
    assert len(rows) == 2 * (17 + 16) + 16 * 16
    matrix = {(r['source'], r['label']) for r in rows
              if r['condition'] == realism.SWITCH and r['seconds'] == 2}
    assert len(matrix) == 17 * 16 and ('kick', 'run') in matrix
    assert options.lengths(realism.SWITCH) == [2.0, 4.0]
    own = [row for row in rows if row['condition'] == realism.OWN]
    for row in own:                                   # a frozen real pose is "near" (held-out takes: ~30 mm)
        assert row['pose_mm'] < (1.0 if data.reference_split[row['label']] == 'train' else 45.0), row
    for row in rows:
        assert row['speed_ratio'] == 0.0 and row['seam_ratio'] == 0.0 and not row['pass'], row
        assert np.isnan(row['seam_continuity']), row                 # no step on either side of a seam
        assert row['energy_ratio'] == 0.0, row
    walk_to_run = next(r for r in rows if r['condition'] == realism.SWITCH and r['label'] == 'run')
    assert walk_to_run['pose_mm'] > 50.0                                # a walking pose is not a running one


def test_replay_plays_a_one_shot_action_on_through_its_loop(replay):
    """Fed its own output back, the replay plays the whole kick and starts it again, with no jump."""
    from motion_synth_node.pose_match import PoseBank

    control = replay.label_vector('kick')[None]
    seed = replay.seed_windows['kick'][None]                                        # (1, 30, J, 3)
    played = [seed[0]]
    for _ in range(5):                                           # 150 frames: the 90-frame loop and more
        future = replay.predict(np.concatenate(played)[None, -30:], control)[0]
        played.append(future)
    played = np.concatenate(played)
    step = np.linalg.norm(np.diff(played, axis=0), axis=-1).mean(-1)                # (179,) m per frame
    assert step[29:].max() < 0.15                                                   # no restart jump
    kick = next(clip for clip in replay_clips() if clip.label == 'kick')
    output = PoseBank.from_sequences(replay.skeleton, replay.fps, {'kick': [played]}, mirrored=False)
    distance, _ = output.nearest('kick', kick.positions)
    assert distance.max() < 1.0                               # every real frame of the kick was shown (mm)
    moving = step[30:] > 0.002
    assert moving.mean() > 0.5 and moving[-60:].any()    # still moving after the clip's end: not frozen


def test_synthesizer_options_reach_the_synthesizer(setting, replay):
    _, _, recognizer, references = setting
    options = realism.RealismConfig.from_dict({'seconds': [2], 'switch_from': [], 'matrix_seconds': [],
                                               'synthesizer_options': {'horizon_frames': 10},
                                               'variants': {'long_horizon': {'horizon_frames': 30}}})
    assert options.variant_options() == {'served': {'horizon_frames': 10},
                                         'long_horizon': {'horizon_frames': 30}}
    plans = realism.plans_for(['walk'], options)
    frames, horizon = realism.served_rollouts(replay, plans, 2.0, {'horizon_frames': 10})
    assert horizon == 10 and frames.shape == (1, 60, 15, 3)
    results = realism.evaluate_realism(replay, references.realism, recognizer, options)
    assert set(results) == {'served', 'long_horizon'}
    metrics = realism.summary_metrics(results, options)
    assert 'realism_pose_mm_own_seed@2s' in metrics and 'realism[long_horizon]_pass_own_seed@2s' in metrics
    with pytest.raises(ConfigError, match='realism synthesizer_options'):
        realism.served_rollouts(replay, plans, 2.0, {'no_such_option': 1})


def test_config_errors_name_the_problem():
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['second'\]"):
        load_eval_config(None, {'realism': {'second': [10]}})
    with pytest.raises(ConfigError, match='seconds must be positive'):
        load_eval_config(None, {'realism': {'seconds': [0]}})
    nested = load_eval_config('config/eval/default.yaml',
                              {'realism.seconds': [10], 'realism.targets.pose_mm': [None, 80]})
    assert nested.realism_config().seconds == [10] and nested.realism_config().switch_lead_s == 2.0
    assert nested.realism_config().targets['pose_mm'] == [None, 80]
    assert nested.realism_config().targets['speed_ratio'] == [0.8, 1.2]
    with pytest.raises(ConfigError, match='targets for unknown quantities'):
        load_eval_config(None, {'realism': {'targets': {'beauty': [1, 2]}}})
    assert realism.passes({'pose_mm': 59.0, 'speed_ratio': 1.0, 'pelvis_ratio': 1.0, 'seam_ratio': 1.0,
                           'recognizer_ratio': 0.95}, realism.DEFAULT_TARGETS)
    assert not realism.passes({'pose_mm': 61.0, 'speed_ratio': 1.0, 'pelvis_ratio': 1.0, 'seam_ratio': 1.0,
                               'recognizer_ratio': 0.95}, realism.DEFAULT_TARGETS)
    assert not realism.passes({'pose_mm': 10.0, 'speed_ratio': 1.0, 'pelvis_ratio': 1.0, 'seam_ratio': 1.0,
                               'recognizer_ratio': float('nan')}, realism.DEFAULT_TARGETS)
    at_bound = {'pose_mm': 10.0, 'speed_ratio': 1.0, 'pelvis_ratio': 1.0, 'seam_ratio': 1.0,
                'recognizer_ratio': 0.75 / (5 / 6)}                     # 0.8999999999999999: 0.9 exactly
    assert realism.passes(at_bound, realism.DEFAULT_TARGETS)
    assert not realism.passes({**at_bound, 'recognizer_ratio': 0.899}, realism.DEFAULT_TARGETS)


def test_evaluate_writes_realism_rows_csv_and_report(tmp_path):
    out = tmp_path / 'results'
    assert main(['evaluate', '--baseline', 'zero_velocity', '--data', DATA, '--config', QUICK,
                 '--out', str(out), '--no-progress']) == 0
    document = json.loads((out / 'results.json').read_text())
    reference = document['realism_reference']
    assert reference['targets']['pose_mm'] == [None, 60.0] and reference['foot_joints'] == ['right_ankle',
                                                                                             'left_ankle']
    rows = document['groups']['zero_velocity']['realism']['served']
    assert len(rows) == 17 + 16 and all(row['runs'] == 1 and not row['pass'] for row in rows)
    assert document['groups']['zero_velocity']['metrics']['realism_pass_own_seed@4s']['mean'] == 0.0
    lines = (out / 'realism.csv').read_text().splitlines()
    assert lines[0].startswith('group,run,variant,condition,source,label,seconds,pose_mm,speed_ratio')
    assert len(lines) == 1 + 33 + 17 and lines[-1].startswith('real,real,,real,')
    report = write_report(out, tmp_path / 'report').read_text()
    assert '## Realism of the served motion' in report and '| walk | another take (test split)' in report
    assert (tmp_path / 'report' / 'realism_switch_zero_velocity_served.png').stat().st_size > 1000


def test_measure_reads_the_last_half_its_medians_and_the_seams_at_whole_horizons():
    """A synthetic stream whose halves differ: every quantity must come from frames[start:stop] only."""
    from types import SimpleNamespace

    horizon, start, stop, fps = 10, 30, 61, 30.0
    t = np.arange(stop)
    frames = np.zeros((stop, 3, 3))
    frames[:, :, 0] = 0.01 * t[:, None] + 0.05 * (t // horizon)[:, None]   # 0.05 m jumps at every seam
    frames[:, 1, 1] = 0.3
    frames[:, 2, 1] = -0.3 + np.where(t < start, 0.1, 0.02) * np.sin(t)   # faster limb in the first half
    pelvis = np.where(t < start, 2.0, 1.0)
    pelvis[[40, 44, 48, 52, 56]] = 3.0                     # last half: median 1.0, mean 1.32
    frames[:, 0, 2] = pelvis
    frames[:, 1, 2] = 0.1
    frames[5, 1, 2], frames[45, 1, 2] = -0.1, -0.02       # feet: 100 mm under the floor before, 20 after
    distances = np.where(t < start, 500.0, 40.0)
    distances[[41, 45, 49, 53, 57]] = 900.0                # last half: median 40
    reference = SimpleNamespace(step={'walk': 0.01}, speed={'walk': 0.5}, pelvis_height={'walk': 1.0},
                                energy={'walk': 0.8}, feet=(1, 2), floor_z=0.0, recognizer_real={'walk': 1.0})
    values = realism.measure(frames, horizon, 'walk', start, stop, reference, None, distances, 10, fps)
    part = frames[start:stop]
    assert values['pose_mm'] == 40.0 and values['pelvis_ratio'] == 1.0
    assert values['foot_depth_max_mm'] == pytest.approx(20.0)
    assert values['speed_ratio'] == pytest.approx(realism.limb_speed(part, fps) / 0.5)
    whole = realism.limb_speed(frames, fps)
    assert abs(whole - realism.limb_speed(part, fps)) > 0.2 * whole                # the halves differ
    seams = [30, 40, 50, 60]                               # the horizons' first frames from start on
    seam_steps = [np.linalg.norm(frames[s] - frames[s - 1], axis=-1).mean() for s in seams]
    assert values['seam_ratio'] == pytest.approx(np.mean(seam_steps) / 0.01)
    assert values['seam_ratio'] > 4.0                      # the jumps, not the 0.01 m steps between them
    assert np.isnan(values['recognizer_ratio'])


def test_report_cells_and_the_first_bound_count_every_row():
    from motion_synth_node.evaluation import realism_report

    good = {'pose_mm': 0.0, 'speed_ratio': 1.0, 'pelvis_ratio': 1.0, 'seam_ratio': 1.0,
            'recognizer_ratio': 1.0, 'pass': True}
    bad = {**good, 'seam_ratio': 2.0, 'pass': False}
    assert realism_report._cell([good] * 16).endswith('16/16 ✓')
    assert realism_report._cell([good] * 15 + [bad]).endswith('15/16 ✗')       # every row, not any
    assert realism_report._cell([good] * 10 + [bad] * 6).endswith('10/16 ✗')
    assert realism_report._cell([bad]).endswith('✗') and realism_report._cell([good]).endswith('✓')
    # a 0 mm row is within the first bound (150 mm, speed 0.6-1.5); a row of several seeds only where
    # every seed is
    assert realism.within_first_bound(good) and not realism.within_first_bound({**good, 'speed_ratio': 0.5})
    assert not realism.within_first_bound({**good, 'pose_mm': None})
    seeds = [{'realism': {'served': [{**good, 'condition': 'own_seed', 'source': 'walk', 'label': 'walk',
                                      'seconds': 10.0, 'pose_mm': pose}]}} for pose in (100.0, 190.0)]
    (row,) = realism.aggregate_rows([s['realism'] for s in seeds])['served']
    assert row['pose_mm'] == 145.0 and not realism.within_first_bound(row)
    one = {**good, 'condition': 'own_seed', 'source': 'walk', 'label': 'walk', 'seconds': 10.0,
           'foot_depth_max_mm': 0}
    table = realism_report.summary_table({'m': {'realism': {'served': [one]}}}, str)
    assert table.splitlines()[-1].endswith('| 1/1 | 1/1 |')


def test_the_switch_lead_in_is_seconds_whatever_the_served_horizon(replay, monkeypatch):
    from motion_synth_node.synthesizer import Synthesizer

    options = realism.RealismConfig.from_dict({'seconds': [1], 'switch_from': ['walk'], 'matrix_seconds': [],
                                               'switch_lead_s': 2.0})
    plans = [plan for plan in realism.plans_for(['walk', 'run'], options) if plan.condition == realism.SWITCH]
    calls, switched_after = [0], []
    next_horizon, set_label = Synthesizer.next_horizon, Synthesizer.set_label

    def counting(self, *args, **kwargs):
        calls[0] += 1
        return next_horizon(self, *args, **kwargs)

    def recording(self, label, stream=None):
        if label == 'run':
            switched_after.append(calls[0])
        return set_label(self, label, stream)

    monkeypatch.setattr(Synthesizer, 'next_horizon', counting)
    monkeypatch.setattr(Synthesizer, 'set_label', recording)
    for horizon_frames, horizons_before in ((30, 2), (10, 6)):                 # 2 s at 30 fps
        calls[0], switched_after[:] = 0, []
        frames, horizon = realism.served_rollouts(replay, plans, 1.0, {'horizon_frames': horizon_frames})
        assert horizon == horizon_frames and switched_after == [horizons_before]
        assert frames.shape[1] == 30


def test_a_plan_rolls_out_the_same_whatever_plans_are_beside_it():
    """Each plan's stream draws the GAN's noise from a generator keyed by the plan, not by its place."""
    from motion_synth_node.checkpoint import load_predictor

    shipped = load_predictor()
    plans = [realism.Plan('own_seed', 'walk', 'walk', 0.0), realism.Plan('switch', 'walk', 'run', 0.0),
             realism.Plan('own_seed', 'turn_left', 'turn_left', 0.0)]
    options = {'motion_matching': False}                       # the bare network: its noise shows
    together, _ = realism.served_rollouts(shipped, plans, 2.0, options, random_seed=3)
    alone, _ = realism.served_rollouts(shipped, plans[2:], 2.0, options, random_seed=3)
    np.testing.assert_allclose(alone[0], together[2], atol=1e-5)
    other_seed, _ = realism.served_rollouts(shipped, plans[2:], 2.0, options, random_seed=4)
    assert np.abs(other_seed[0] - alone[0]).max() > 1e-4
    assert len({realism.plan_key(plan) for plan in plans}) == 3
