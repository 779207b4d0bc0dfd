"""Bag tools offline: export clips as bags, replay and score them, and messy bags made here."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader

from motion_synth_node import skeleton_messages as sm
from motion_synth_node.bag import storage
from motion_synth_node.bag.evaluate import evaluate_bag
from motion_synth_node.bag.export import export_clips
from motion_synth_node.bag.replay import read_recording
from motion_synth_node.cli import main as cli_main
from motion_synth_node.data import load_clips
from motion_synth_node.data.rosbag import load_rosbag
from motion_synth_node.errors import MotionDataError, MotionSynthError
from motion_synth_node.synthesizer import load_synthesis_predictor

START = 1000.0


@pytest.fixture(scope='module')
def walk():
    return next(c for c in load_clips(['pybullet']) if c.take == '0walk_forward')


@pytest.fixture(scope='module')
def zero_velocity():
    return load_synthesis_predictor('zero_velocity')


@pytest.fixture(scope='module')
def default_model():
    return load_synthesis_predictor('')


def seed_messages(clip, seconds=6.0, start=START, joints=None):
    """(stamp s, PoseArray) of the clip continued for ``seconds`` (rosbags messages)."""
    from motion_synth_node.bag.export import clip_frames

    types = storage.bag_message_types()
    frames = clip_frames(clip, seconds)
    stamps = [start + k / clip.fps for k in range(len(frames))]
    return [(t, sm.build_pose_array(types, frame[:joints], sm.seconds_to_time(types, t), 'world'))
            for t, frame in zip(stamps, frames, strict=True)]


def write_bag(path, topics, storage_name='mcap'):
    """Write {topic: (msgtype, [(log time s, message or raw bytes)])} to a new bag."""
    store = storage.typestore()
    with storage.create_writer(path, storage_name) as writer:
        for topic, (msgtype, messages) in topics.items():
            if msgtype in store.fielddefs:
                connection = storage.add_topic(writer, topic, msgtype)
            else:   # a custom type: its definition by hand
                connection = storage.add_topic(writer, topic, msgtype, msgdef='uint8[] data',
                                               rihs01='RIHS01_' + '0' * 64)
            for seconds, message in messages:
                raw = message if isinstance(message, bytes) else store.serialize_cdr(message, msgtype)
                writer.write(connection, int(round(seconds * 1e9)), raw)
    return path


def label(text):
    return storage.typestore().types[sm.STRING](data=text)


# -- export ------------------------------------------------------------------------------------------
@pytest.mark.parametrize('storage_name', ['mcap', 'sqlite3'])
def test_export_writes_seed_topics_at_real_timing_with_qos_and_definitions(tmp_path, walk, storage_name):
    clips = [walk, next(c for c in load_clips(['pybullet']) if c.label == 'run')]
    out = tmp_path / 'session.bag'
    summary = export_clips(clips, out, storage_name, min_seconds=3.0, gap_s=2.0, start_s=START)
    assert [text for _, text in summary.labels] == ['walk', 'run'] and summary.labels[0][0] == START
    metadata = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert metadata['storage_identifier'] == storage_name and metadata['version'] == 9
    topics = {t['topic_metadata']['name']: t for t in metadata['topics_with_message_count']}
    assert set(topics) == {'/seed/pose_array', '/seed/joint_states', '/control_label'}
    assert topics['/control_label']['message_count'] == 2
    qos = topics['/seed/pose_array']['topic_metadata']['offered_qos_profiles'][0]
    assert qos['reliability'] == 'reliable' and qos['depth'] == 10 and qos['durability'] == 'volatile'
    with Reader(out) as reader:
        connection = next(c for c in reader.connections if c.topic == '/seed/pose_array')
        if storage_name == 'mcap':    # message definitions travel in mcap (Foxglove, ros2 bag play)
            assert 'geometry_msgs/Pose[] poses' in connection.msgdef.data
        times = [stamp for _, stamp, _ in reader.messages(connections=[connection])]
    steps = np.diff(times) * 1e-9
    assert steps.min() == pytest.approx(1 / walk.fps, abs=1e-6)          # frame timing within a clip
    assert steps.max() == pytest.approx(2.0 + 1 / walk.fps, abs=0.05)    # the gap between the clips
    # the same rules read it back: the bag is also training data (skeleton.json beside the data), one
    # take per clip: the 2 s between them is a gap, not motion to interpolate
    first, second = load_clips([out], rosbag_topic='/seed/joint_states')
    assert (first.take, second.take) == ('session.bag_1', 'session.bag_2'), (first.take, second.take)
    assert (first.label, second.label) == ('walk', 'run')           # from its /control_label
    assert first.num_frames >= walk.num_frames and second.num_frames >= 3.0 * clips[1].fps - 1
    np.testing.assert_allclose(first.positions[:walk.num_frames], walk.positions, atol=1e-5)
    np.testing.assert_allclose(second.positions[:clips[1].num_frames], clips[1].positions, atol=1e-5)
    two_takes = r'parts into 2 takes \(session.bag_1, session.bag_2\) at gaps over 0.5 s'
    with pytest.raises(MotionDataError, match=two_takes):
        load_rosbag(out, topic='/seed/joint_states')


def test_export_cli_filters_labels_and_refuses_an_existing_bag(tmp_path, capsys):
    out = tmp_path / 'walk.bag'
    assert cli_main(['bag', 'export', 'pybullet', str(out), '--label', 'walk', '--no-joint-states',
                     '--start-time', '5']) == 0
    assert 'labels walk' in capsys.readouterr().out
    with storage.open_bag(out) as bag:
        assert set(bag.topics) == {'/seed/pose_array', '/control_label'} and not bag.problems
    assert cli_main(['bag', 'export', 'pybullet', str(out), '--label', 'walk']) == 1
    assert 'exists already' in capsys.readouterr().err


def test_export_cli_takes_one_split_of_a_data_config(tmp_path, capsys):
    config = Path(__file__).resolve().parents[1] / 'config' / 'data' / 'pybullet.yaml'
    out = tmp_path / 'test_split.bag'
    assert cli_main(['bag', 'export', str(config), str(out), '--split', 'test', '--min-seconds', '1']) == 0
    printed = capsys.readouterr().out
    assert 'labels' in printed and 'walk' in printed and 'turn_right' in printed    # the held-out takes
    assert 'run' not in printed.split('labels', 1)[1]                                # training-only label
    with storage.open_bag(out) as bag:
        assert {'/seed/pose_array', '/control_label'} <= set(bag.topics)
    assert cli_main(['bag', 'export', 'pybullet', str(tmp_path / 'x.bag'), '--split', 'test']) == 1
    assert '--split needs a data config' in capsys.readouterr().err


# -- replay and scoring ------------------------------------------------------------------------------
def test_zero_velocity_replay_scores_exactly_as_holding_the_last_frame(tmp_path, walk, zero_velocity):
    bag = tmp_path / 'walk.bag'
    export_clips([walk], bag, min_seconds=8.0, start_s=START, joint_states=False)
    results = evaluate_bag(bag, zero_velocity, tmp_path / 'eval', blend_s=0.0)
    predictions = results['predictions']
    assert predictions['scored'] >= 5 and predictions['sources']['input'] >= 5
    model, hold = predictions['model'], predictions['hold_last_seed']
    for key in hold:                           # the baseline *is* holding the last seed frame
        assert model[key] == pytest.approx(hold[key], rel=1e-6), key
    assert 500 < model['mpjpe_mm@1000ms'] < 3000          # a walk covers about a metre a second
    assert model['nearest_real_pose_mm'] < 10.0            # held real poses are (nearly) real poses
    assert results['replay']['speed_vs_real_time'] > 1.0
    for name in ('report.md', 'results.json', 'horizon_error.png', 'example.png', 'error_timeline.png'):
        assert (tmp_path / 'eval' / name).is_file(), name
    assert json.loads((tmp_path / 'eval' / 'results.json').read_text())['predictions']['scored'] == \
        predictions['scored']


def test_default_model_replay_is_deterministic_and_beats_standing_still(tmp_path, walk, default_model):
    bag = tmp_path / 'walk.bag'
    export_clips([walk], bag, min_seconds=8.0, start_s=START, joint_states=False)
    first = evaluate_bag(bag, default_model, tmp_path / 'a')['predictions']
    second = evaluate_bag(bag, default_model, tmp_path / 'b')['predictions']
    assert first['model'] == second['model']
    assert first['model']['mpjpe_mm@1000ms'] < 0.5 * first['hold_last_seed']['mpjpe_mm@1000ms']
    assert 0.0 < first['model']['nearest_real_pose_mm'] < 150.0
    report = (tmp_path / 'a' / 'report.md').read_text()
    assert '| MPJPE 1000 ms (mm) |' in report and 'hold last seed frame' in report


def test_recorded_output_and_trajectory_are_scored_at_their_stamps(tmp_path, walk, zero_velocity):
    seeds = seed_messages(walk, 6.0)
    types = storage.bag_message_types()
    names = sm.joint_state_names(walk.skeleton)
    shift = np.array([0.0, 0.1, 0.0])             # the "node" output is 100 mm off sideways
    outputs, trajectories = [], []
    for k, (seconds, message) in enumerate(seeds[:-30]):
        if k >= 6:                                 # ... and 200 ms behind: the frame of 6 frames ago
            frame = sm.pose_array_to_positions(seeds[k - 6][1], walk.skeleton.num_joints) + shift
            outputs.append((seconds + 0.01, sm.build_joint_state(types, frame, names, message.header.stamp,
                                                                 'world')))
        if k % 30 == 0:                            # point j off by 100 mm x (1 + 10 j / fps): it grows
            growth = (1.0 + 10.0 * np.arange(30) / walk.fps)[:, None, None]
            real = np.stack([sm.pose_array_to_positions(m, None) for _, m in seeds[k:k + 30]])
            horizon = real + growth * shift
            trajectories.append((seconds, sm.build_trajectory(types, horizon, names, walk.fps,
                                                              message.header.stamp, 'world')))
    bag = write_bag(tmp_path / 'robot.bag', {
        '/robot/seed/pose_array': (sm.POSE_ARRAY, seeds),
        '/robot/synthesized/joint_states': (sm.JOINT_STATE, outputs),
        '/robot/synthesized/trajectory': (sm.JOINT_TRAJECTORY, trajectories),
        '/robot/control_label': (sm.STRING, [(START, label('walk'))])})
    results = evaluate_bag(bag, zero_velocity, tmp_path / 'eval')
    stream = results['recorded_output']['stream']
    assert stream['topic'] == '/robot/synthesized/joint_states' and stream['scored'] == len(outputs)
    assert stream['mpjpe_mm_mean'] > 150.0                          # 100 mm off, and a walk of 200 ms behind
    assert stream['lag_s'] == pytest.approx(0.2, abs=1e-6)
    assert stream['mpjpe_mm_median_at_lag'] == pytest.approx(100.0, abs=1e-3)
    assert stream['mpjpe_mm_median_at_0'] > 150.0                    # the same frames, unshifted
    assert stream['rate_hz_stamps'] == pytest.approx(walk.fps, rel=1e-3)
    assert stream['nearest_real_pose_mm'] < 1e-6           # real poses moved sideways are real poses
    trajectory = results['recorded_output']['trajectory']
    assert trajectory['scored'] == len(trajectories)
    # read as the predictions are, horizon h at frame index i = (i + 1) / fps after the stamp (80 ms: the
    # 2nd frame, 67 ms; 560 ms: the 17th); the 30 points end at 967 ms, so there is no 1000 ms
    assert trajectory['mpjpe_mm'][80] == pytest.approx(100.0 * (1 + 10 * 2 / 30), abs=1e-3)
    assert trajectory['mpjpe_mm'][560] == pytest.approx(100.0 * (1 + 10 * 17 / 30), abs=1e-3)
    assert np.isnan(trajectory['mpjpe_mm'][1000]) and trajectory['dropped'] == {}
    assert results['topics']['/robot/control_label']['use'] == 'control_label'
    assert "## The node's recorded output" in (tmp_path / 'eval' / 'report.md').read_text()


def test_an_output_only_recording_gets_its_rate_and_the_realism_of_each_label_served(tmp_path, walk,
                                                                                      default_model):
    """``ros2 bag record /synthesized/pose_array /control_label``: no seed, so no ground truth, but the
    output's rate and how near each frame is to real poses of the label the node served then."""
    frames = seed_messages(walk, 6.0)             # real walk poses as the "output", 30 Hz
    labels_of = default_model.label_names
    run_vector = storage.typestore().types[sm.FLOAT32_MULTI_ARRAY](
        layout=storage.typestore().types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
        data=np.array([1.0 if name == 'run' else 0.0 for name in labels_of], dtype=np.float32))
    bag = write_bag(tmp_path / 'served_bag', {
        '/synthesized/pose_array': (sm.POSE_ARRAY, frames),
        # the node ignores an empty or unknown label and keeps what it serves; a one-hot vector switches
        '/control_label': (sm.STRING, [(START + 1.0, label('walk')), (START + 1.5, label('')),
                                       (START + 2.0, label('dance_z'))]),
        '/control_vector': (sm.FLOAT32_MULTI_ARRAY, [(START + 3.0 - 0.001, run_vector)])})
    results = evaluate_bag(bag, default_model, tmp_path / 'eval')
    assert results['labels_sent'][0]['time_s'] == pytest.approx(1.0, abs=1e-6)   # from the output's start
    stream = results['recorded_output']['stream']
    assert stream['frames'] == len(frames) and stream['scored'] == 0
    assert stream['rate_hz_stamps'] == pytest.approx(walk.fps, rel=1e-3) and stream['frames_missing'] == 0
    assert stream['note'] == 'no seed stream was recorded: no ground truth for the output'
    realism = stream['label_realism']
    # walk (the default label) throughout 0-3 s; run from 3 s, its first 1.75 s in transition (a horizon,
    # the node's generation lead and the ease-in of a matched horizon)
    assert realism['not_scored'] == {'within 1.75 s of a label change': 53}
    assert {name: row['frames'] for name, row in realism['by_label'].items()} == {'walk': 90, 'run': 37}
    walking, running = (realism['by_label'][name]['nearest_pose_mm_median'] for name in ('walk', 'run'))
    assert walking < 40.0 and running > 3 * walking    # another take of walking; walking is not running
    report = (tmp_path / 'eval' / 'report.md').read_text()
    assert '| label served | frames | nearest real pose, median mm | p95 mm |' in report
    assert '| walk | 90 |' in report and 'no seed stream was recorded' in report


# -- messy bags --------------------------------------------------------------------------------------
def test_missing_seed_topic_is_a_clear_message_not_a_crash(tmp_path, zero_velocity):
    bag = write_bag(tmp_path / 'labels_only', {'/control_label': (sm.STRING, [(START, label('run'))])})
    results = evaluate_bag(bag, zero_velocity, tmp_path / 'eval')
    assert 'no usable seed stream: nothing to replay, no ground truth' in results['problems']
    assert 'predictions' not in results and (tmp_path / 'eval' / 'report.md').is_file()


def test_extra_topics_unknown_types_and_another_skeleton_are_reported(tmp_path, walk, zero_velocity):
    seeds = seed_messages(walk, 4.0)
    short = seed_messages(walk, 4.0, joints=10)                  # a 10-joint skeleton on the PoseArray topic
    types = storage.bag_message_types()
    names = sm.joint_state_names(walk.skeleton)
    states = [(t, sm.build_joint_state(types, sm.pose_array_to_positions(m, None), names, m.header.stamp,
                                       'world')) for t, m in seeds]
    blob = bytes(storage.typestore().serialize_cdr(label('x'), sm.STRING))   # any bytes: the type is unknown
    bag = write_bag(tmp_path / 'messy', {
        '/seed/pose_array': (sm.POSE_ARRAY, short),
        '/seed/joint_states': (sm.JOINT_STATE, states),
        '/camera/blob': ('my_pkg/msg/Blob', [(START, blob)]),
        '/tf_like': (sm.STRING, [(START, label('hello'))])})
    results = evaluate_bag(bag, zero_velocity, tmp_path / 'eval')
    problems = '\n'.join(results['problems'])
    assert '/seed/pose_array: none of 120 messages usable (120 joint_count)' in problems
    assert 'PoseArray has 10 poses; the model expects 15 joints' in problems
    assert '/camera/blob: message type my_pkg/msg/Blob unknown' in problems
    assert results['seed']['topic'] == '/seed/joint_states'            # fell back to the JointState seed
    assert results['topics']['/tf_like']['use'] == 'not used (extra topic)'
    assert results['predictions']['scored'] >= 1


def test_reordered_duplicated_stamps_gaps_and_nan_are_counted_and_scored_around(tmp_path, walk,
                                                                                 zero_velocity):
    seeds = seed_messages(walk, 10.0)
    messy = list(seeds)
    messy[40], messy[41] = (messy[40][0], seeds[41][1]), (messy[41][0], seeds[40][1])   # stamps reordered
    messy.insert(60, (messy[60][0], seeds[59][1]))                                        # a stamp repeated
    nan = sm.build_pose_array(storage.bag_message_types(), np.full((15, 3), np.nan),
                              seeds[100][1].header.stamp, 'world')
    messy[100] = (messy[100][0], nan)
    other_frame = sm.build_pose_array(storage.bag_message_types(), np.zeros((15, 3)),
                                      seeds[120][1].header.stamp, 'camera')
    messy[120] = (messy[120][0], other_frame)                                            # another frame_id
    messy = messy[:150] + messy[200:]                                                     # a 1.7 s gap
    bag = write_bag(tmp_path / 'messy_stamps', {'/seed/pose_array': (sm.POSE_ARRAY, messy)}, 'sqlite3')
    results = evaluate_bag(bag, zero_velocity, tmp_path / 'eval')
    seed = results['seed']
    assert seed['dropped'] == {'not_finite': 1, 'frame_id': 1}
    assert seed['stamps_out_of_order'] == 1 and seed['stamps_repeated'] == 1 and seed['gaps_over_0.1s'] == 1
    assert results['replay']['rejected_by_synthesizer'] == {'stamp_backwards': 2}
    assert results['replay']['seed_restarts'] >= 1
    predictions = results['predictions']
    assert predictions['scored'] >= 3
    assert predictions['not_scored']['future not covered by the recording (its end, a gap or a jump)'] >= 1


def _long_bag(tmp_path, walk, storage_name):
    return export_clips([walk], tmp_path / f'long_{storage_name}', storage_name, min_seconds=80.0,
                        start_s=START, joint_states=False).path


def test_killed_mcap_recording_without_metadata_or_footer_is_read_up_to_the_cut(tmp_path, walk,
                                                                                  zero_velocity):
    bag = _long_bag(tmp_path, walk, 'mcap')                         # 2400 frames: several mcap chunks
    (bag / 'metadata.yaml').unlink()                                 # rosbag2 writes it on close only
    data_file = next(bag.glob('*.mcap'))
    data = data_file.read_bytes()
    data_file.write_bytes(data[:int(len(data) * 0.7)])               # no summary, no footer, a chunk cut
    with storage.open_bag(bag) as opened:
        problems = '\n'.join(opened.problems)
        assert 'no metadata.yaml' in problems and 'no summary/footer' in problems
        count = sum(1 for _ in opened.messages())
    assert 0.3 * 2400 < count < 0.7 * 2400
    results = evaluate_bag(bag, zero_velocity, tmp_path / 'eval')
    assert results['predictions']['scored'] >= 10
    assert any('no summary/footer' in line for line in results['problems'])


def test_sqlite3_recording_without_metadata_or_truncated_is_read_as_far_as_it_goes(tmp_path, walk,
                                                                                   zero_velocity):
    bag = _long_bag(tmp_path, walk, 'sqlite3')
    (bag / 'metadata.yaml').unlink()
    results = evaluate_bag(bag, zero_velocity, tmp_path / 'eval')
    assert any('no metadata.yaml' in line for line in results['problems'])
    assert results['seed']['frames'] == 2400
    damaged = tmp_path / 'damaged'
    shutil.copytree(bag, damaged)
    db = next(damaged.glob('*.db3'))
    db.write_bytes(db.read_bytes()[:int(db.stat().st_size * 0.9)])      # cut: the last pages lost
    results = evaluate_bag(damaged, zero_velocity, tmp_path / 'eval_damaged')
    assert any('damaged or truncated database' in line and 'recovered its first' in line
               for line in results['problems']), results['problems']
    assert 0.5 * 2400 < results['seed']['frames'] < 2400 and results['predictions']['scored'] >= 10
    db.write_bytes(db.read_bytes()[:1000])                                # not even the schema is left
    with pytest.raises(storage.BagError,
                       match='damaged: nothing readable: .*long_sqlite3.db3: unreadable .*whole page'):
        storage.open_bag(damaged)


def test_broken_metadata_falls_back_to_the_storage_file_and_garbage_is_refused(tmp_path, walk):
    bag = export_clips([walk], tmp_path / 'walk', start_s=START, joint_states=False).path
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9')
    with storage.open_bag(bag) as opened:
        assert 'cannot be opened through its metadata.yaml' in opened.problems[0]
        assert opened.topics['/seed/pose_array'].count == int(np.ceil(6.0 * walk.fps))   # 6 s by default
    garbage = tmp_path / 'garbage'
    garbage.mkdir()
    (garbage / 'garbage.mcap').write_bytes(b'not an mcap at all')
    with pytest.raises(storage.BagError,
                       match='garbage: nothing readable: .*garbage.mcap: unreadable .*bad magic'):
        storage.open_bag(garbage)
    with pytest.raises(storage.BagError, match='not a rosbag2 bag'):
        storage.open_bag(tmp_path)


def test_eval_cli_on_a_bag_without_seeds_says_so(tmp_path, capsys):
    bag = write_bag(tmp_path / 'labels_only', {'/control_label': (sm.STRING, [(START, label('run'))])})
    out = str(tmp_path / 'e')
    assert cli_main(['bag', 'eval', str(bag), '--checkpoint', 'zero_velocity', '--out', out]) == 0
    assert 'warning: no usable seed stream' in capsys.readouterr().out
    assert cli_main(['bag', 'eval', str(tmp_path / 'nope'), '--checkpoint', 'zero_velocity']) == 1
    assert 'no such bag' in capsys.readouterr().err


def test_read_recording_picks_the_seed_by_namespace(tmp_path, walk, zero_velocity):
    seeds = seed_messages(walk, 3.0)
    bag = write_bag(tmp_path / 'two', {'/alice/seed/pose_array': (sm.POSE_ARRAY, seeds),
                                       '/bob/seed/pose_array': (sm.POSE_ARRAY, seeds[:10])})
    recording = read_recording(bag, zero_velocity.skeleton, seed_topic='/bob/seed/pose_array')
    assert recording.seed.topic == '/bob/seed/pose_array' and recording.seed.count == 10
    with pytest.raises(storage.BagError, match="no PoseArray or JointState topic '/carol/seed/pose_array'"):
        read_recording(bag, zero_velocity.skeleton, seed_topic='/carol/seed/pose_array')
    # alice's seed has the wrong joint count: bob's seed is not replayed with alice's labels and output
    mixed = write_bag(tmp_path / 'mixed', {
        '/alice/seed/pose_array': (sm.POSE_ARRAY, seed_messages(walk, 3.0, joints=10)),
        '/bob/seed/pose_array': (sm.POSE_ARRAY, seeds),
        '/alice/control_label': (sm.STRING, [(START, label('run'))]),
        '/bob/control_label': (sm.STRING, [(START, label('walk'))])})
    recording = read_recording(mixed, zero_velocity.skeleton)
    assert recording.seed is None and [text for _, text in recording.labels] == ['run']
    assert recording.topics['/bob/seed/pose_array']['use'] == \
        'seed of another namespace (--seed-topic picks it)'
    assert any('the seed topics of /alice/ have no usable message; --seed-topic picks one of '
               '/bob/seed/pose_array' in line for line in recording.problems), recording.problems
    # an output PoseArray with no usable message does not hide the JointState output beside it
    types, names = storage.bag_message_types(), sm.joint_state_names(walk.skeleton)
    states = [(t, sm.build_joint_state(types, sm.pose_array_to_positions(m, None), names, m.header.stamp,
                                       'world')) for t, m in seeds]
    unusable = seed_messages(walk, 3.0, joints=10)
    outputs = write_bag(tmp_path / 'outputs', {'/seed/pose_array': (sm.POSE_ARRAY, seeds),
                                               '/synthesized/pose_array': (sm.POSE_ARRAY, unusable),
                                               '/synthesized/joint_states': (sm.JOINT_STATE, states)})
    recording = read_recording(outputs, zero_velocity.skeleton)
    assert recording.output.topic == '/synthesized/joint_states' and recording.output.count == len(seeds)


def test_bag_eval_names_streams_labels_and_topics_it_does_not_use(tmp_path, walk, default_model):
    seeds = seed_messages(walk, 3.0)
    bag = write_bag(tmp_path / 'two_streams', {
        '/alice/seed/pose_array': (sm.POSE_ARRAY, seeds), '/bob/seed/pose_array': (sm.POSE_ARRAY, seeds),
        '/alice/control_label': (sm.STRING, [(START, label('sprint')), (START + 1.0, label('run'))]),
        '/control_label': (sm.STRING, [(START, label('walk'))])})
    results = evaluate_bag(bag, default_model, tmp_path / 'eval')
    problems = '\n'.join(results['problems'])
    assert 'seed streams in several namespaces (/alice/, /bob/): /alice/seed/pose_array replayed; ' \
           '--seed-topic picks another' in problems, problems
    assert "/control_label: outside the seed stream's namespace /alice/: a node there does not hear it" \
        in problems, problems
    assert "control_label 'sprint' (1 message) is not a label of the model (" in problems, problems
    assert results['topics']['/alice/control_label']['use'] == 'control_label'
    # no seed at all: the labels of the recorded output's namespace
    output_only = write_bag(tmp_path / 'bob_output', {
        '/bob/synthesized/pose_array': (sm.POSE_ARRAY, seeds),
        '/bob/control_label': (sm.STRING, [(START, label('run'))])})
    results = evaluate_bag(output_only, default_model, tmp_path / 'eval_bob')
    assert results['topics']['/bob/control_label']['use'] == 'control_label'
    assert [entry['label'] for entry in results['labels_sent']] == ['run']


def test_replay_launch_file_compiles_and_names_the_play_record_and_node_topics():
    """launch_testing is not installable here (test_launch_replay.py skips): at least the file is sound."""
    source = (Path(__file__).resolve().parents[1] / 'launch' / 'replay.launch.py').read_text()
    compile(source, 'replay.launch.py', 'exec')
    for needle in ("'bag', 'play'", "'--clock'", "'bag', 'record'", "'use_sim_time': 'true'",
                   "'synthesized/markers': 'visualization_msgs/msg/MarkerArray'", 'Shutdown('):
        assert needle in source, needle


def test_clips_exported_without_a_gap_are_refused_and_a_jump_in_a_stream_is_not_scored(tmp_path, walk,
                                                                                       zero_velocity):
    with pytest.raises(MotionSynthError, match='a gap of 0 s between clips is too short'):
        export_clips([walk, walk], tmp_path / 'joined', gap_s=0.0, start_s=START)
    # 16 fps clips: the reader parts a stream only where a step is over 10 of its frames (0.625 s)
    backflip = next(c for c in load_clips(['pybullet']) if c.label == 'backflip')
    assert backflip.fps == 16
    with pytest.raises(MotionSynthError, match=r'a gap of 0.6 s between clips is too short: over 0.625 s'):
        export_clips([backflip, backflip], tmp_path / 'flips', gap_s=0.6, start_s=START)
    export_clips([backflip, backflip], tmp_path / 'flips', gap_s=0.7, start_s=START, min_seconds=0.0)
    assert [c.num_frames for c in load_clips([tmp_path / 'flips'])] == [backflip.num_frames] * 2
    # a tracker reset: the walk goes on 5 m away from 3 s on; no future across it is scored
    seeds = seed_messages(walk, 6.0)
    types = storage.bag_message_types()
    jumped = []
    for k, (seconds, message) in enumerate(seeds):
        shift = np.array([5.0, 0.0, 0.0]) if k >= 90 else np.zeros(3)
        frame = sm.pose_array_to_positions(message, walk.skeleton.num_joints) + shift
        jumped.append((seconds, sm.build_pose_array(types, frame, message.header.stamp, 'world')))
    bag = write_bag(tmp_path / 'reset', {'/seed/pose_array': (sm.POSE_ARRAY, jumped)})
    predictions = evaluate_bag(bag, zero_velocity, tmp_path / 'eval', blend_s=0.0)['predictions']
    assert predictions['not_scored']['future not covered by the recording (its end, a gap or a jump)'] >= 2
    assert predictions['scored'] >= 2 and predictions['model']['mpjpe_mm@1000ms'] < 3000.0   # no 5 m errors
    (bag / 'skeleton.json').write_text(json.dumps(walk.skeleton.to_dict()))
    clips = load_clips([bag])                                     # and the loader parts it into two takes
    assert [c.take for c in clips] == ['reset_1', 'reset_2'] and clips[0].num_frames == 90


def test_truth_between_messages_of_a_10_hz_stream_is_not_a_gap():
    """A 10 Hz step is exactly the 3 model frames of GAP_FRAMES: float stamps must not make it a gap."""
    from motion_synth_node.bag.replay import GAP_FRAMES, truth_at

    for start in (1000.0, 1.7e9):
        stamps = start + np.arange(50) / 10.0
        frames = np.zeros((50, 2, 3))
        frames[:, :, 0] = np.arange(50)[:, None]
        times = start + np.arange(1, 140) / 30.0
        truth, valid = truth_at(stamps, frames, times, GAP_FRAMES / 30.0, np.zeros(49, bool))
        assert valid.all()
        np.testing.assert_allclose(truth[:, 0, 0], (times - start) * 10.0, atol=1e-5)
        wider = start + np.concatenate([np.arange(10) / 10.0, 1.2 + np.arange(10) / 10.0])   # a 0.3 s gap
        _, valid = truth_at(wider, frames[:20], [start + 1.0], GAP_FRAMES / 30.0, np.zeros(19, bool))
        assert not valid.any()


def test_truth_between_frames_keeps_the_bone_lengths(walk):
    """A limb swinging fast between two recorded frames keeps its bones (a linear blend shortens them)."""
    from motion_synth_node.bag.replay import truth_at

    skeleton = walk.skeleton
    frames = walk.positions[:40].astype(np.float64)
    stamps = np.arange(0, 40, 4) / 30.0                      # every 4th frame: 7.5 Hz
    sparse = frames[::4]
    times = np.arange(1, 36) / 30.0
    truth, valid = truth_at(stamps, sparse, times, 4.5 / 30.0, np.zeros(len(stamps) - 1, bool), skeleton)
    assert valid.all()
    lengths = np.stack([np.linalg.norm(truth[:, c] - truth[:, p], axis=-1) for p, c in skeleton.bones], 1)
    real = np.stack([np.linalg.norm(frames[:, c] - frames[:, p], axis=-1) for p, c in skeleton.bones], 1)
    np.testing.assert_allclose(lengths, np.broadcast_to(real.mean(0), lengths.shape), rtol=1e-3)
    linear, _ = truth_at(stamps, sparse, times, 4.5 / 30.0, np.zeros(len(stamps) - 1, bool))
    shortened = np.stack([np.linalg.norm(linear[:, c] - linear[:, p], axis=-1) for p, c in skeleton.bones], 1)
    assert (shortened / real.mean(0)).min() < 0.999              # what the skeleton-free blend does
    np.testing.assert_allclose(truth[3::4], frames[4:36:4], atol=1e-9)   # on recorded frames: those frames


def test_a_stray_first_frame_id_does_not_drop_the_stream(tmp_path, walk, zero_velocity):
    """The node keeps seeds in its frame_id; the bag's majority frame (or --frame-id) stands in for it."""
    seeds = seed_messages(walk, 3.0)
    seeds[0][1].header.frame_id = 'camera'                  # one stray message first
    seeds[5][1].header.frame_id = ''                        # empty: taken as the node's frame
    bag = write_bag(tmp_path / 'stray', {'/seed/pose_array': (sm.POSE_ARRAY, seeds)})
    recording = read_recording(bag, zero_velocity.skeleton)
    assert recording.seed.count == len(seeds) - 1 and recording.seed.dropped == {'frame_id': 1}
    np.testing.assert_allclose(recording.seed.stamps[0], seeds[1][0], atol=1e-6)
    line = next(line for line in recording.problems if line.startswith('/seed/pose_array'))
    assert line.endswith("1 of 90 messages dropped (1 frame_id); frame 'world' kept (the frame most messages "
                         "carry; --frame-id picks another), 1 in 'camera' dropped"), line
    named = read_recording(bag, zero_velocity.skeleton, frame_id='camera')   # the node ran in 'camera'
    assert named.seed.count == 2 and named.seed.dropped == {'frame_id': len(seeds) - 2}
    assert cli_main(['bag', 'eval', str(bag), '--checkpoint', 'zero_velocity', '--frame-id', 'map',
                     '--out', str(tmp_path / 'eval')]) == 0
    results = json.loads((tmp_path / 'eval' / 'results.json').read_text())
    assert results['seed']['frames'] == 1 and results['seed']['dropped'] == {'frame_id': len(seeds) - 1}
    assert any("89 frame_id); frame 'map' kept (--frame-id), 1 in 'camera', 88 in 'world' dropped" in line
               for line in results['problems']), results['problems']
    for _, message in seeds[:45]:                                  # half and half: the node's default wins
        message.header.frame_id = 'camera'
    tied = read_recording(write_bag(tmp_path / 'tie', {'/seed/pose_array': (sm.POSE_ARRAY, seeds)}),
                          zero_velocity.skeleton)
    assert tied.seed.count == 45 and any("frame 'world' kept (a tie for the most messages" in line
                                         for line in tied.problems), tied.problems
