"""rosbag2 recordings of PoseArray / JointState skeletons (written here with rosbags) -> clips."""
import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from motion_synth_node import skeleton_messages as sm
from motion_synth_node.bag.export import clip_frames
from motion_synth_node.bag.storage import bag_message_types
from motion_synth_node.data import load_clips
from motion_synth_node.data.rosbag import load_rosbag, load_rosbag_streams, load_rosbag_takes
from motion_synth_node.errors import MotionDataError

STORE = get_typestore(Stores.ROS2_KILTED)


@pytest.fixture(scope='module')
def walk():
    return next(c for c in load_clips(['pybullet']) if c.take == '0walk_forward')


TYPES = bag_message_types()


def _pose_array(frame, seconds):
    return sm.build_pose_array(TYPES, frame, sm.seconds_to_time(TYPES, seconds), 'world')


def _joint_state(frame, seconds, names):
    return sm.build_joint_state(TYPES, frame, sm.coordinate_names(names), sm.seconds_to_time(TYPES, seconds),
                                'world')


def _write_bag(folder, topic, msgtype, messages, storage=StoragePlugin.SQLITE3):
    with Writer(folder, version=9, storage_plugin=storage) as writer:
        connection = writer.add_connection(topic, msgtype, typestore=STORE)
        for k, message in enumerate(messages):
            writer.write(connection, 1_000_000_000 + k, STORE.serialize_cdr(message, msgtype))


def _skeleton_json(folder, clip, **extra):
    (folder / 'skeleton.json').write_text(json.dumps({**clip.skeleton.to_dict(), **extra}))


def test_pose_array_bag_round_trip(tmp_path, walk):
    bag = tmp_path / 'walk_session'
    messages = [_pose_array(frame, 100.0 + k / 30) for k, frame in enumerate(walk.positions)]
    _write_bag(bag, '/synthesized/pose_array', 'geometry_msgs/msg/PoseArray', messages)
    _skeleton_json(bag, walk, label='walk')
    clip = load_rosbag(bag)
    assert clip.fps == pytest.approx(30.0, rel=1e-6) and clip.label == 'walk' and clip.take == 'walk_session'
    np.testing.assert_allclose(clip.positions, walk.positions, atol=1e-6)
    # folders holding bags expand to the bag, not to its files
    clips = load_clips([tmp_path])
    assert len(clips) == 1 and clips[0].source == str(bag.resolve())


def test_joint_state_bag_with_a_dropped_message_is_resampled(tmp_path, walk):
    bag = tmp_path / 'js'
    names = walk.skeleton.joint_names
    stamps = [k / 30 for k in range(walk.num_frames) if k != 5]
    messages = [_joint_state(walk.positions[round(t * 30)], 5.0 + t, names) for t in stamps]
    _write_bag(bag, '/seed/joint_states', 'sensor_msgs/msg/JointState', messages, StoragePlugin.MCAP)
    _skeleton_json(bag, walk)
    clip = load_rosbag(bag)
    assert clip.num_frames == walk.num_frames and clip.fps == pytest.approx(30.0, rel=1e-6)
    np.testing.assert_allclose(clip.positions[[0, 4, 6, -1]], walk.positions[[0, 4, 6, -1]], atol=1e-5)
    np.testing.assert_allclose(clip.positions[5], (walk.positions[4] + walk.positions[6]) / 2, atol=0.01)
    np.testing.assert_allclose(walk.skeleton.bone_lengths(clip.positions[5]),
                               walk.skeleton.bone_lengths(walk.positions[5]), rtol=1e-4)  # bones kept


def test_bad_bags_name_the_bag_and_problem(tmp_path, walk):
    bag = tmp_path / 'short_poses'
    _write_bag(bag, '/pose', 'geometry_msgs/msg/PoseArray', [_pose_array(walk.positions[0, :10], 1.0)])
    with pytest.raises(MotionDataError, match='short_poses: no skeleton description'):
        load_rosbag(bag)
    _skeleton_json(bag, walk, fps=30)
    with pytest.raises(MotionDataError,
                       match='short_poses: message 0 of /pose: PoseArray has 10 poses; the model expects 15'):
        load_rosbag(bag)
    with pytest.raises(MotionDataError, match="no PoseArray or JointState topic '/other'"):
        load_rosbag(bag, topic='/other')
    with pytest.raises(MotionDataError, match="topic '/other'"):
        load_clips([bag], rosbag_topic='/other')
    odd = tmp_path / 'odd_names'
    state = _joint_state(walk.positions[0], 1.0, ['tail'] + list(walk.skeleton.joint_names[1:]))
    _write_bag(odd, '/js', 'sensor_msgs/msg/JointState', [state])
    _skeleton_json(odd, walk, fps=30)
    with pytest.raises(MotionDataError,
                       match=r'odd_names: message 0 of /js: JointState has unknown names \(tail/x'):
        load_rosbag(odd)
    nan = tmp_path / 'nan_bag'
    frames = walk.positions[:3].copy()
    frames[1, 2, 0] = np.nan
    messages = [_pose_array(f, k / 30) for k, f in enumerate(frames)]
    _write_bag(nan, '/pose', 'geometry_msgs/msg/PoseArray', messages)
    _skeleton_json(nan, walk)
    with pytest.raises(MotionDataError, match='nan_bag: NaN'):
        load_rosbag(nan)
    (nan / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9')
    with pytest.raises(MotionDataError, match='nan_bag: cannot read the bag'):
        load_rosbag(nan)


def test_duplicate_joint_state_names_are_refused_not_overwritten(tmp_path, walk):
    """The node's rule (duplicates refused) applies to bags too; they used to overwrite silently."""
    names = sm.coordinate_names(walk.skeleton.joint_names)
    names[3] = names[0]                                   # chest/x repeats pelvis/x
    state = sm.build_joint_state(TYPES, walk.positions[0], names, sm.seconds_to_time(TYPES, 1.0), 'world')
    bag = tmp_path / 'dupes'
    _write_bag(bag, '/js', 'sensor_msgs/msg/JointState', [state])
    _skeleton_json(bag, walk, fps=30)
    with pytest.raises(MotionDataError, match='dupes: message 0 of /js: JointState has duplicate names'):
        load_rosbag(bag)


def test_a_bag_that_did_not_close_is_named_as_such(tmp_path, walk):
    """A killed recording (storage files, no metadata.yaml): the error says so, not 'no motion files'."""
    bag = tmp_path / 'killed_session'
    messages = [_pose_array(frame, k / 30) for k, frame in enumerate(walk.positions[:30])]
    _write_bag(bag, '/pose', 'geometry_msgs/msg/PoseArray', messages, StoragePlugin.MCAP)
    _skeleton_json(bag, walk)
    (bag / 'metadata.yaml').unlink()
    storage = next(bag.glob('*.mcap'))
    for source in (bag, storage):
        with pytest.raises(MotionDataError, match=r'killed_session: rosbag2 storage \(killed_session.mcap\) '
                                                  r'without metadata.yaml: the recording did not close'):
            load_clips([source])
    empty = tmp_path / 'nothing_here'
    empty.mkdir()
    with pytest.raises(MotionDataError, match='nothing_here: no motion files'):
        load_clips([empty])


def _write_labelled_bag(folder, walk, skeleton_topic, labels):
    """4 s of the walk at 30 fps on ``skeleton_topic`` (log time = stamp = 100 s + k / 30) and
    ``labels``: {topic: [(seconds after the start, text)]} of std_msgs/String."""
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        poses = writer.add_connection(skeleton_topic, sm.POSE_ARRAY, typestore=STORE)
        strings = {topic: writer.add_connection(topic, sm.STRING, typestore=STORE) for topic in labels}
        frames = clip_frames(walk, 4.0)        # the walk continued cycle after cycle, travel carried on
        messages = [(100.0 + k / 30, poses, _pose_array(frames[k], 100.0 + k / 30), sm.POSE_ARRAY)
                    for k in range(120)]
        messages += [(100.0 + seconds, strings[topic], STORE.types[sm.STRING](data=text), sm.STRING)
                     for topic, texts in labels.items() for seconds, text in texts]
        for seconds, connection, message, msgtype in sorted(messages, key=lambda m: m[0]):
            writer.write(connection, int(round(seconds * 1e9)), STORE.serialize_cdr(message, msgtype))
    _skeleton_json(folder, walk)


def test_a_control_label_topic_labels_the_frames_after_each_message_and_parts_the_takes(tmp_path, walk):
    bag = tmp_path / 'session'
    # no label for the first 0.5 s; a repeated label and an empty one change nothing
    _write_labelled_bag(bag, walk, '/seed/pose_array', {'/control_label': [
        (0.49, ''), (0.5, 'walk'), (1.0, 'walk'), (2.0, 'run'), (3.0, 'run')]})
    # the first 0.5 s has no label: left out with a warning (not a class named after the folder)
    with pytest.warns(UserWarning, match='session: 15 frames of /seed/pose_array before its first '
                                         '/control_label message are left out'):
        clips = load_clips([bag])
    # the warning points at the code that asked for the bag, whichever reader it called
    for read in (lambda: load_rosbag_takes(bag), lambda: load_rosbag_streams(bag, ['/seed/pose_array'])):
        with pytest.warns(UserWarning, match='before its first /control_label message') as record:
            read()
        assert [Path(w.filename).name for w in record] == [Path(__file__).name]
    assert [(c.take, c.label, c.num_frames) for c in clips] == [('session_2', 'walk', 45),
                                                                ('session_3', 'run', 60)]
    np.testing.assert_allclose(clips[0].positions[0], walk.positions[15], atol=1e-6)
    # ... unless the skeleton JSON names a label for them
    _skeleton_json(bag, walk, label='stand')
    clips = load_clips([bag])
    assert [(c.take, c.label, c.num_frames) for c in clips][0] == ('session_1', 'stand', 15)
    # a label named for the bag in a data config wins: one take, every frame
    (clip,) = load_clips([bag], labels={'session': 'dance'})
    assert (clip.take, clip.label, clip.num_frames) == ('session', 'dance', 120)
    with pytest.raises(MotionDataError, match=r'parts into 3 takes .* jumps or changes of its control_label'):
        load_rosbag(bag)


def test_labels_follow_log_time_and_a_bag_labelled_only_after_its_frames_is_refused(tmp_path, walk):
    bag = tmp_path / 'late'
    # header stamps 100 s + k / 30, log times 95 s later (another clock): labels go by log time
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        poses = writer.add_connection('/pose', sm.POSE_ARRAY, typestore=STORE)
        labels = writer.add_connection('/control_label', sm.STRING, typestore=STORE)
        frames = clip_frames(walk, 2.0)
        for k in range(60):
            frame = frames[k]
            message = STORE.serialize_cdr(_pose_array(frame, 100.0 + k / 30), sm.POSE_ARRAY)
            writer.write(poses, int(round((195.0 + k / 30) * 1e9)), message)
            if k == 30:
                writer.write(labels, int(round((195.0 + k / 30) * 1e9)),
                             STORE.serialize_cdr(STORE.types[sm.STRING](data='run'), sm.STRING))
    _skeleton_json(bag, walk, label='walk')
    assert [(c.label, c.num_frames) for c in load_clips([bag])] == [('walk', 30), ('run', 30)]
    never = tmp_path / 'never'
    _write_labelled_bag(never, walk, '/seed/pose_array', {'/control_label': [(10.0, 'walk')]})
    with pytest.raises(MotionDataError, match='every message of /seed/pose_array was logged before the first '
                                              '/control_label message: no frame has a label'):
        load_clips([never])


def test_a_multi_stream_recording_takes_the_label_topic_of_the_skeleton_topics_namespace(tmp_path, walk):
    bag = tmp_path / 'two_robots'
    _write_labelled_bag(bag, walk, '/bob/seed/pose_array', {
        '/control_label': [(0.0, 'walk')], '/bob/control_label': [(0.0, 'run')],
        '/alice/control_label': [(0.0, 'jump')]})
    (clip,) = load_clips([bag])
    assert clip.label == 'run' and clip.take == 'two_robots'
    # one label topic of another stream is not this stream's either
    cases = (('odd', '/seed/pose_array', ['/bob/control_label', '/alice/control_label']),
             ('other', '/bob/seed/pose_array', ['/alice/control_label']))
    for name, skeleton_topic, topics in cases:
        folder = tmp_path / name
        _write_labelled_bag(folder, walk, skeleton_topic, {topic: [(0.0, 'run')] for topic in topics})
        unclear = rf'control_label topic\(s\) \[.*\], none in the namespace of {skeleton_topic}: whose labels'
        with pytest.raises(MotionDataError, match=unclear):
            load_clips([folder])


def test_a_list_of_rosbag_topics_reads_each_stream_of_a_recording_as_takes_of_its_own(tmp_path, walk,
                                                                                       monkeypatch):
    from motion_synth_node.bag.storage import Bag
    from motion_synth_node.data.config import load_data_config
    from motion_synth_node.errors import ConfigError

    bag = tmp_path / 'session'
    frames = clip_frames(walk, 4.0)
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        streams = {name: writer.add_connection(f'/{name}/seed/pose_array', sm.POSE_ARRAY, typestore=STORE)
                   for name in ('alice', 'bob')}
        labels = {name: writer.add_connection(f'/{name}/control_label', sm.STRING, typestore=STORE)
                  for name in ('alice', 'bob')}
        for name, text in (('alice', 'walk'), ('bob', 'run')):
            writer.write(labels[name], 99_000_000_000, STORE.serialize_cdr(STORE.types[sm.STRING](data=text),
                                                                          sm.STRING))
        for k in range(120):
            seconds = 100.0 + k / 30
            for name, offset in (('alice', 0.0), ('bob', 2.0)):    # bob walks 2 m to the side
                message = _pose_array(frames[k] + [0.0, offset, 0.0], seconds)
                writer.write(streams[name], int(round(seconds * 1e9)),
                             STORE.serialize_cdr(message, sm.POSE_ARRAY))
    _skeleton_json(bag, walk)
    with pytest.raises(MotionDataError, match='several .*PoseArray topics .* or list them in `rosbag_topic'):
        load_clips([bag])
    topics = ['/alice/seed/pose_array', '/bob/seed/pose_array', '/carol/seed/pose_array']   # carol: not here
    passes = []
    read_messages = Bag.messages
    monkeypatch.setattr(Bag, 'messages', lambda self, topics=None: passes.append(topics) or
                        read_messages(self, topics))
    clips = load_clips([bag], rosbag_topic=topics)
    assert passes == [['/alice/seed/pose_array', '/bob/seed/pose_array', '/alice/control_label',
                       '/bob/control_label']]                      # every stream in one pass over the bag
    monkeypatch.undo()
    assert [(c.take, c.label, c.num_frames) for c in clips] == [
        ('session/alice/seed/pose_array', 'walk', 120), ('session/bob/seed/pose_array', 'run', 120)]
    np.testing.assert_allclose(clips[1].positions - clips[0].positions, np.broadcast_to([0.0, 2.0, 0.0],
                                                                                          clips[0].positions.shape),
                               atol=1e-5)
    # a take id of a stream names it in a data config's labels
    clips = load_clips([bag], rosbag_topic=topics, labels={'session/bob/seed/pose_array': 'dance'})
    assert [c.label for c in clips] == ['walk', 'dance']
    absent = (r"session: none of the rosbag_topic topics \['/carol/seed/pose_array'\]; skeleton topics: "
              r"\['/alice/seed/pose_array', '/bob/seed/pose_array'\]")
    with pytest.raises(MotionDataError, match=absent):
        load_clips([bag], rosbag_topic=['/carol/seed/pose_array'])
    with pytest.raises(MotionDataError, match='session: rosbag_topic lists /bob/seed/pose_array more than'):
        load_rosbag_streams(bag, ['/bob/seed/pose_array', '/alice/seed/pose_array', '/bob/seed/pose_array'])
    config = tmp_path / 'data.yaml'
    for value, message in (('[]', 'a list must name different topics'),
                           ('[/a/pose, /a/pose]', 'a list must name different topics'),
                           ('3', 'expected a topic name, a list of them or null')):
        config.write_text(f'sources: [{bag}]\nrosbag_topic: {value}\n')
        with pytest.raises(ConfigError, match=message):
            load_data_config(config)
    config.write_text(f'sources: [{bag}]\nrosbag_topic: [/alice/seed/pose_array, /bob/seed/pose_array]\n')
    assert load_data_config(config)['rosbag_topic'] == topics[:2]


def test_one_label_topic_labels_every_stream_it_holds(tmp_path, walk):
    bag = tmp_path / 'duo'
    frames = clip_frames(walk, 4.0)
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        streams = [writer.add_connection(f'/{name}/pose_array', sm.POSE_ARRAY, typestore=STORE)
                   for name in ('alice', 'bob')]
        label = writer.add_connection('/control_label', sm.STRING, typestore=STORE)
        for seconds, text in ((99.0, 'walk'), (102.99, 'run')):
            writer.write(label, int(seconds * 1e9),
                         STORE.serialize_cdr(STORE.types[sm.STRING](data=text), sm.STRING))
            for k in range(90 if text == 'walk' else 30):
                frame = k + (0 if text == 'walk' else 90)
                stamp = 100.0 + frame / 30
                for offset, connection in enumerate(streams):
                    writer.write(connection, int(round(stamp * 1e9)) + offset,
                                 STORE.serialize_cdr(_pose_array(frames[frame], stamp), sm.POSE_ARRAY))
    _skeleton_json(bag, walk)
    clips = load_clips([bag], rosbag_topic=['/alice/pose_array', '/bob/pose_array'])
    assert [(c.take, c.label, c.num_frames) for c in clips] == [
        ('duo/alice/pose_array_1', 'walk', 90), ('duo/alice/pose_array_2', 'run', 30),
        ('duo/bob/pose_array_1', 'walk', 90), ('duo/bob/pose_array_2', 'run', 30)]
