"""A bag replayed into the running node (real processes, real DDS), its output recorded and scored.

``motion-synth bag play --clock`` feeds an exported walk to the installed
``motion_synth_node`` (``use_sim_time``), ``motion-synth bag record`` writes
seed and output topics, and ``bag eval`` scores what the node streamed.
"""
import os
import sys
import time

import pytest
import yaml

from motion_synth_node.bag.evaluate import evaluate_bag
from motion_synth_node.bag.export import export_clips
from motion_synth_node.data import load_clips
from motion_synth_node.ros_client import executable, start_process_group, stop_process_group
from motion_synth_node.synthesizer import load_synthesis_predictor

CHECKPOINT = os.environ.get('MOTION_SYNTH_TEST_CHECKPOINT', '')
RECORDED = ['/seed/pose_array:geometry_msgs/msg/PoseArray', '/control_label:std_msgs/msg/String',
            '/synthesized/pose_array:geometry_msgs/msg/PoseArray',
            '/synthesized/trajectory:trajectory_msgs/msg/JointTrajectory']
CLI = [sys.executable, '-m', 'motion_synth_node.cli', 'bag']


def _wait_for_line(path, text, process, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in path.read_text():
            return
        assert process.poll() is None, path.read_text()
        time.sleep(0.05)
    raise AssertionError(f'no {text!r} within {timeout} s:\n{path.read_text()}')


def test_bag_played_into_the_node_is_recorded_and_scored(tmp_path):
    walk = next(c for c in load_clips(['pybullet']) if c.take == '0walk_forward')
    source = export_clips([walk], tmp_path / 'walk.bag', min_seconds=8.0, start_s=1000.0,
                          joint_states=False).path
    node_args = ['--ros-args', '-p', 'use_sim_time:=true']
    if CHECKPOINT:
        node_args += ['-p', f'checkpoint:={CHECKPOINT}']
    node = start_process_group(executable('motion_synth_node') + node_args, tmp_path / 'node.log')
    recorder = start_process_group(CLI + ['record', str(tmp_path / 'session'), '--use-sim-time', '--topics',
                                          *RECORDED], tmp_path / 'record.log')
    player = None
    try:
        _wait_for_line(tmp_path / 'node.log', 'active: streaming', node, 60.0)
        _wait_for_line(tmp_path / 'record.log', 'recording 4 topics', recorder, 30.0)
        # the node and the recorder on seed/pose_array and control_label before the first message
        player = start_process_group(CLI + ['play', str(source), '--clock', '--wait-for-subscribers', '20',
                                            '--min-subscribers', '2'], tmp_path / 'play.log')
        assert player.wait(60) == 0, (tmp_path / 'play.log').read_text()
        time.sleep(0.5)
    finally:
        if player is not None and player.poll() is None:
            stop_process_group(player)
        codes = {'record': stop_process_group(recorder), 'node': stop_process_group(node)}
    logs = '\n'.join(f'--- {name}\n' + (tmp_path / name).read_text()
                     for name in ('play.log', 'record.log', 'node.log'))
    assert codes == {'record': 0, 'node': 0}, logs
    assert 'played 241 messages' in (tmp_path / 'play.log').read_text(), logs      # 240 seeds + 1 label
    metadata = yaml.safe_load((tmp_path / 'session' / 'metadata.yaml').read_text())
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in metadata['rosbag2_bagfile_information']['topics_with_message_count']}
    assert counts['/seed/pose_array'] >= 200 and counts['/control_label'] == 1, (counts, logs)
    assert counts['/synthesized/pose_array'] >= 150, (counts, logs)
    # offered QoS: none for a topic subscribed by its given type before any publisher (the player
    # started later), as rosbag2 writes it; one per discovered publisher: the next test
    offered = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
               for t in metadata['rosbag2_bagfile_information']['topics_with_message_count']}
    assert offered['/seed/pose_array'] == [], offered

    predictor = load_synthesis_predictor(CHECKPOINT)
    results = evaluate_bag(tmp_path / 'session', predictor, tmp_path / 'eval')
    shown = yaml.safe_dump({k: v for k, v in results.items() if k != 'predictions'}) + logs
    stream = results['recorded_output']['stream']
    # the node ran on the bag's clock: its output stamps lie inside the recorded seed stream
    assert stream['scored'] >= 0.8 * counts['/synthesized/pose_array'] - 40, shown
    assert stream['rate_hz_stamps'] == pytest.approx(30.0, rel=0.01), shown
    # it followed the walk: after the best time shift (its lag) a few hundred mm at most
    # latency compensation shows the predicted present: the best lag may be a frame early
    assert -0.1 <= stream['lag_s'] <= 0.6 and stream['mpjpe_mm_median_at_lag'] < 300.0, shown
    assert results['recorded_output']['trajectory']['scored'] >= 3, shown
    assert results['predictions']['scored'] >= 3, shown
    assert (tmp_path / 'eval' / 'report.md').is_file()


def test_play_options_and_record_by_discovered_type(tmp_path):
    """--topics, --start-offset and --rate shape what is played; record finds the type on the graph."""
    walk = next(c for c in load_clips(['pybullet']) if c.take == '0walk_forward')
    source = export_clips([walk], tmp_path / 'walk.bag', min_seconds=6.0, start_s=1000.0).path   # 180 frames
    play = ['play', str(source), '--topics', '/seed/joint_states', '--start-offset', '2', '--rate', '4',
            '--loop']
    record = ['record', str(tmp_path / 'out'), '--storage', 'sqlite3', '--topics', '/seed/joint_states',
              '/seed/pose_array', '--discovery-timeout', '3', '--duration', '6']
    player = start_process_group(CLI + play, tmp_path / 'play.log')
    recorder = start_process_group(CLI + record, tmp_path / 'record.log')
    try:
        assert recorder.wait(30) == 0, (tmp_path / 'record.log').read_text()
    finally:
        stop_process_group(player)
    log = (tmp_path / 'record.log').read_text() + (tmp_path / 'play.log').read_text()
    assert 'no publisher of /seed/pose_array within 3 s: not recorded' in log, log
    assert 'playing 120 messages on 1 topics, 4.0 s of bag time at rate 4, looping' in log, log
    metadata = yaml.safe_load((tmp_path / 'out' / 'metadata.yaml').read_text())
    recording = metadata['rosbag2_bagfile_information']
    assert recording['storage_identifier'] == 'sqlite3'
    (topic,) = recording['topics_with_message_count']
    assert topic['topic_metadata']['name'] == '/seed/joint_states'
    assert topic['topic_metadata']['type'] == 'sensor_msgs/msg/JointState'
    # the offered QoS as discovered: reliable, volatile; DDS announces no history (rosbag2 writes the same)
    (offered,) = topic['topic_metadata']['offered_qos_profiles']
    assert (offered['reliability'], offered['durability']) == ('reliable', 'volatile'), offered
    assert (offered['history'], offered['depth']) == ('unknown', 0), offered
    # played at 4 x 30 Hz (120 messages per wall second), looping past the bag's 4 s after the offset
    seconds = recording['duration']['nanoseconds'] * 1e-9
    assert 4.5 <= seconds <= 6.5, log
    assert topic['message_count'] / seconds == pytest.approx(120.0, rel=0.15), log


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_recording_killed_with_sigkill_keeps_what_it_had_recorded_a_second_before(tmp_path, storage):
    import signal

    from motion_synth_node.bag.storage import open_bag

    walk = next(c for c in load_clips(['pybullet']) if c.take == '0walk_forward')
    source = export_clips([walk], tmp_path / 'walk.bag', min_seconds=6.0, start_s=1000.0).path
    player = start_process_group(CLI + ['play', str(source), '--topics', '/seed/pose_array', '--loop'],
                                 tmp_path / 'play.log')
    record = ['record', str(tmp_path / 'killed'), '--storage', storage, '--topics',
              '/seed/pose_array:geometry_msgs/msg/PoseArray']
    recorder = start_process_group(CLI + record, tmp_path / 'record.log')
    try:
        _wait_for_line(tmp_path / 'record.log', 'recording 1 topics', recorder, 30.0)
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and 'playing' not in (tmp_path / 'play.log').read_text():
            time.sleep(0.1)
        time.sleep(4.0)                                   # about 3 s of 30 Hz seeds after matching
        os.killpg(recorder.pid, signal.SIGKILL)           # no close: no metadata.yaml, no summary
        recorder.wait(10)
    finally:
        stop_process_group(player)
    assert not (tmp_path / 'killed' / 'metadata.yaml').exists()
    with open_bag(tmp_path / 'killed') as bag:
        messages = sum(1 for _ in bag.messages(topics=['/seed/pose_array']))
    assert messages >= 30, (messages, (tmp_path / 'record.log').read_text())   # at least a second's worth


def test_play_offers_the_recorded_qos_and_the_default_where_publishers_differed():
    """As ``ros2 bag play``: one recorded profile (or several alike) is offered again; a mix is not."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from motion_synth_node.bag.live import _rclpy_qos
    from motion_synth_node.bag.storage import qos_profile

    lines = []
    latched = _rclpy_qos([qos_profile(reliable=False, depth=5, transient_local=True)] * 2, lines.append, '/a')
    assert latched.reliability == ReliabilityPolicy.BEST_EFFORT and latched.depth == 5
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL and lines == []
    mixed = _rclpy_qos([qos_profile(reliable=True, depth=10), qos_profile(reliable=False, depth=50)],
                       lines.append, '/b')
    assert mixed.reliability == ReliabilityPolicy.RELIABLE and mixed.durability == DurabilityPolicy.VOLATILE
    assert mixed.depth == 50
    assert lines == ['warning: /b: its 2 recorded publishers offered different QoS (best_effort/volatile, '
                     'reliable/volatile): played reliable/volatile']
    plain = _rclpy_qos([], lines.append, '/c')
    assert plain.reliability == ReliabilityPolicy.RELIABLE and plain.depth == 10 and len(lines) == 1
