"""The node's faults, diagnostics and lifecycle entities: real rclpy nodes in this process, a real client.

Each test builds a MotionSynthNode in a context of its own, spun by a
SingleThreadedExecutor thread (as main() does); the client is a separate rclpy
context (BackgroundNode). Faults are injected into the model only (a predictor
whose predict raises or hangs), never into rclpy. The last test floods the
installed node with hostile input through benchmarks/node_input_hostile.py
(three processes) for a few seconds.
"""
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import torch
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from motion_synth_node import ros_convert
from motion_synth_node.node import THREAD_JOIN_TIMEOUT_S, MotionSynthNode, use_dynamic_dds_memory
from motion_synth_node.ros_client import BackgroundNode

REPO = Path(__file__).resolve().parents[1]
BASELINE = 'zero_velocity'           # a real predictor without the GAN: fast to load


def assert_on_stamp_grid(stamps, start_s, fps, frames_skipped):
    """Frame k is stamped ``start_s + k / fps``; k only ever grows, and it jumps only over frames the node
    counted as skipped (on a starved CPU, as a shared CI host may be: skipping keeps the stream on time)."""
    index = (np.asarray(stamps) - start_s) * fps
    np.testing.assert_allclose(index, np.round(index), atol=1e-4)
    steps = np.diff(np.round(index).astype(int))
    assert np.all(steps >= 1), steps
    assert int(np.sum(steps - 1)) <= frames_skipped, (steps, frames_skipped)


class InProcessNode(BackgroundNode):
    """A MotionSynthNode with ``parameters`` in a context of its own, spun by a thread."""

    def __init__(self, **parameters):
        overrides = [Parameter(name, value=value) for name, value in parameters.items()]
        super().__init__('motion_synth', lambda context: MotionSynthNode(
            context=context, parameter_overrides=overrides, enable_rosout=False))

    def wait_state(self, label, timeout=10.0):
        deadline = time.monotonic() + timeout
        while self.node.lifecycle_state() != label and time.monotonic() < deadline:
            time.sleep(0.02)
        return self.node.lifecycle_state()

    def close(self):
        if self.node.lifecycle_state() not in ('finalized', 'unconfigured'):
            self.node.trigger_shutdown()
        super().close()


@pytest.fixture
def nodes():
    made = []

    def make(**parameters):
        made.append(InProcessNode(**parameters))
        return made[-1]
    yield make
    for node in made:
        node.close()


@pytest.fixture(scope='module')
def client():
    client = BackgroundNode('motion_synth_faults_client')
    yield client
    client.close()


def test_a_bad_initial_override_fails_configure_with_the_reason(nodes, capfd):
    node = nodes(checkpoint=BASELINE, seed_qos_reliability='sometimes')
    assert node.node.autostart_failed and node.node.lifecycle_state() == 'unconfigured'
    log = capfd.readouterr().err
    assert "configure failed: invalid parameter: seed_qos_reliability 'sometimes' is not best_effort or " \
           'reliable' in log, log


@pytest.mark.parametrize('content', [None, b'\x00' * 10, b'{"not": "a safetensors file"}' * 40])
def test_a_missing_or_corrupt_checkpoint_leaves_the_node_unconfigured_with_the_reason(nodes, capfd, tmp_path,
                                                                                       content):
    path = tmp_path / 'model.safetensors'
    if content is not None:
        path.write_bytes(content)
    node = nodes(checkpoint=str(path))
    assert node.node.lifecycle_state() == 'unconfigured'
    log = capfd.readouterr().err
    reason = 'no such checkpoint file' if content is None else 'not a readable safetensors file'
    assert 'configure failed' in log and str(path) in log and reason in log, log


def test_the_model_is_traced_unless_told_not_to_and_a_failed_trace_runs_eager(nodes, monkeypatch, capfd):
    traced = nodes(autostart=False)                   # the shipped GAN
    traced.node.trigger_configure()
    assert traced.node.predictor.traced is not None
    eager = nodes(autostart=False, traced_inference=False)
    eager.node.trigger_configure()
    assert eager.node.predictor.traced is None
    seed = traced.node.predictor.seed_windows['walk'][None]
    control = traced.node.predictor.label_vector('walk')[None]
    np.testing.assert_allclose(traced.node.predictor.predict(seed, control, torch.Generator().manual_seed(0)),
                               eager.node.predictor.predict(seed, control, torch.Generator().manual_seed(0)),
                               atol=1e-5)

    def refuse(self):
        raise RuntimeError('untraceable')
    monkeypatch.setattr('motion_synth_node.predictor.NetworkPredictor.trace', refuse)
    fallback = nodes()
    assert fallback.wait_state('active') == 'active' and fallback.node.predictor.traced is None
    log = capfd.readouterr().err
    assert "traced_inference: tracing the model failed (RuntimeError('untraceable')); running it in eager " \
           'PyTorch' in log, log


def test_cuda_without_a_gpu_falls_back_to_the_cpu_with_a_warning(nodes, capfd):
    import torch

    if torch.cuda.is_available():
        pytest.skip('this machine has a GPU')
    node = nodes(device='cuda')                       # the shipped GAN, which runs on the device
    assert node.node.lifecycle_state() == 'active', capfd.readouterr().err
    assert node.node.settings.device == 'cpu'
    assert str(node.node.predictor.device) == 'cpu'
    assert "device 'cuda': no CUDA GPU available; falling back to cpu" in capfd.readouterr().err


def test_inference_that_keeps_failing_deactivates_the_node_with_the_reason(nodes, capfd):
    node = nodes(checkpoint=BASELINE, planning='played', horizon_s=0.2, max_inference_failures=3)
    assert node.node.lifecycle_state() == 'active'

    def broken(*args, **kwargs):
        raise RuntimeError('the accelerator fell off')
    node.node.synthesizer.predictor.predict = broken
    assert node.wait_state('inactive') == 'inactive'
    assert 'inference failed 3 times in a row' in node.node.fault_reason
    log = capfd.readouterr().err
    assert 'deactivating: inference failed 3 times in a row' in log and 'the accelerator fell off' in log, log


def test_deactivate_never_hangs_on_a_hung_inference(nodes, capfd):
    node = nodes(checkpoint=BASELINE, planning='played', horizon_s=0.2)
    release = threading.Event()
    original = node.node.synthesizer.predictor.predict

    def hung(*args, **kwargs):
        release.wait(30.0)
        return original(*args, **kwargs)
    node.node.synthesizer.predictor.predict = hung
    time.sleep(0.5)                                   # the generation thread is now stuck in predict
    start = time.monotonic()
    node.node.trigger_deactivate()
    took = time.monotonic() - start
    assert node.node.lifecycle_state() == 'inactive'
    assert took < THREAD_JOIN_TIMEOUT_S + 1.0, took
    # activating again while that inference still hangs fails with the reason, and does not hang either
    start = time.monotonic()
    node.node.trigger_activate()
    assert node.node.lifecycle_state() == 'inactive'
    assert time.monotonic() - start < THREAD_JOIN_TIMEOUT_S + 1.0
    release.set()
    log = capfd.readouterr().err
    assert 'motion_synth_generation did not stop within' in log
    assert 'activate failed: a previous inference has not returned' in log, log
    time.sleep(0.2)
    node.node.trigger_activate()                      # once it returned, the node activates normally
    assert node.node.lifecycle_state() == 'active'


def test_topics_exist_while_inactive_and_frames_flow_only_while_active(nodes, client):
    node = nodes(checkpoint=BASELINE, autostart=False)
    node.node.trigger_configure()
    received = []
    client.node.create_subscription(PoseArray, 'synthesized/pose_array', received.append,
                                    QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not (
            client.node.count_publishers('synthesized/pose_array') and client.node.count_subscribers(
                'seed/pose_array')):
        time.sleep(0.05)
    assert client.node.count_publishers('synthesized/pose_array') == 1       # lifecycle publisher, inactive
    assert client.node.count_subscribers('seed/pose_array') == 1
    time.sleep(0.5)
    assert not received
    node.node.trigger_activate()
    deadline = time.monotonic() + 10.0
    while len(received) < 30 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert len(received) >= 30
    # frame k is stamped start + k / fps, and frame 0 is published at the start (no activation offset)
    stamps = np.array([ros_convert.time_to_seconds(m.header.stamp) for m in received])
    np.testing.assert_allclose(stamps[0], node.node._start_ns * 1e-9, atol=1e-6)
    assert_on_stamp_grid(stamps, stamps[0], 30, node.node.frames_skipped)
    node.node.trigger_deactivate()
    assert client.node.count_publishers('synthesized/pose_array') == 1       # still there


def test_diagnostics_report_frames_drops_inference_and_mode(nodes, client):
    arrays = []
    client.node.create_subscription(DiagnosticArray, '/diagnostics', arrays.append, 10)
    node = nodes(checkpoint=BASELINE, streams=['alice', 'bob'], frame_thread_priority=10)
    seed = client.node.create_publisher(PoseArray, 'bob/seed/pose_array', 10)
    deadline = time.monotonic() + 10.0
    while seed.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    now = client.node.get_clock().now().to_msg()
    bad = ros_convert.positions_to_pose_array(np.zeros((3, 3)), now, 'world')
    deadline = time.monotonic() + 10.0
    while not node.node.dropped and time.monotonic() < deadline:   # best effort: until one arrives
        seed.publish(bad)
        time.sleep(0.2)
    since = len(arrays)
    deadline = time.monotonic() + 5.0
    while len(arrays) < since + 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(arrays) >= since + 2, 'no 1 Hz /diagnostics'
    statuses = {status.name: status for status in arrays[-1].status}
    assert set(statuses) == {'motion_synth: alice', 'motion_synth: bob'}
    bob = {value.key: value.value for value in statuses['motion_synth: bob'].values}
    alice = {value.key: value.value for value in statuses['motion_synth: alice'].values}
    assert int(bob['dropped_joint_count']) >= 1 and alice['dropped_total'] == '0'
    # frames_skipped counts frames the timer dropped when the OS starved it (by design under load)
    published = int(bob['frames_published'])
    assert published >= 30 and 0 <= int(bob['frames_skipped']) < published
    assert 0 <= float(bob['inference_ms_p50']) <= float(bob['inference_ms_p99'])
    assert alice['mode'] == 'played (own output)' and alice['seed_age_s'] == 'none'
    # frame_thread_priority 10: SCHED_FIFO where permitted (root, CAP_SYS_NICE), and the status says which
    policy = os.sched_getscheduler(node.node._frame_thread.native_id)
    assert bob['frame_thread_realtime'] == str(policy == os.SCHED_FIFO).lower()
    assert bob['frame_thread_realtime'] == str(node.node.frame_thread_realtime).lower()
    assert statuses['motion_synth: bob'].level == DiagnosticStatus.OK
    assert statuses['motion_synth: bob'].hardware_id == '/motion_synth'
    stamps = [ros_convert.time_to_seconds(array.header.stamp) for array in arrays[since:]]
    np.testing.assert_allclose(np.diff(stamps), 1.0, atol=0.4)     # 1 Hz, not 2 or 0.5; loose under load


def test_diagnostics_keep_the_last_activation_while_inactive_and_cleanup_zeroes_them(nodes, client):
    arrays = []
    client.node.create_subscription(DiagnosticArray, '/diagnostics', arrays.append, 10)
    node = nodes(checkpoint=BASELINE, diagnostics_period_s=0.2)

    def next_status(mode, timeout=10.0):
        deadline, since = time.monotonic() + timeout, len(arrays)
        while time.monotonic() < deadline:
            for array in arrays[since:]:
                values = {value.key: value.value for value in array.status[0].values}
                if values['mode'].startswith(mode):
                    return values
            time.sleep(0.05)
        raise AssertionError(f'no {mode!r} status within {timeout} s')

    deadline = time.monotonic() + 10.0
    while (node.node.playback is None or node.node.playback.frames_out < 30) and time.monotonic() < deadline:
        time.sleep(0.05)
    node.node.trigger_deactivate()
    assert node.node.lifecycle_state() == 'inactive'
    inactive = next_status('inactive')
    assert int(inactive['plans']) >= 2 and int(inactive['frames_published']) >= 30, inactive
    assert inactive['frames_published'] == next_status('inactive')['frames_published']   # held, not counting
    node.node.trigger_cleanup()
    node.node.trigger_configure()
    assert node.node.lifecycle_state() == 'inactive'
    fresh = next_status('inactive')
    assert (fresh['plans'], fresh['frames_published'], fresh['inference_ms_p50']) == ('0', '0', 'nan'), fresh


def test_input_over_the_rate_limit_is_dropped_and_input_within_it_still_acts(nodes, client, capfd):
    from std_msgs.msg import String

    node = nodes(checkpoint=BASELINE, max_input_rate_hz=20.0)
    label = client.node.create_publisher(String, 'control_label', QoSProfile(depth=1000))
    deadline = time.monotonic() + 10.0
    while label.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    for _ in range(300):                      # as fast as a loop publishes: far over 20 messages/s (what
        label.publish(String(data='walk'))    # reaches the callback is what the reader's depth of 10 kept)
    deadline = time.monotonic() + 10.0
    while node.node.dropped.get('rate_limit', 0) < 5 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert node.node.dropped.get('rate_limit', 0) >= 5, node.node.dropped
    warned = capfd.readouterr().err
    assert 'dropped bad message (rate_limit): control_label: more than 20 messages/s' in warned, warned
    time.sleep(0.5)                           # the bucket refills: the next label passes
    label.publish(String(data='run'))
    deadline = time.monotonic() + 5.0
    while node.node.synthesizer.label() != 'run' and time.monotonic() < deadline:
        time.sleep(0.05)
    assert node.node.synthesizer.label() == 'run'
    assert set(node.node.dropped) == {'rate_limit'}


def test_with_use_sim_time_frames_follow_the_clock_topic(nodes, client):
    clock = client.node.create_publisher(Clock, '/clock', 10)
    received = []
    client.node.create_subscription(PoseArray, 'synthesized/pose_array', received.append,
                                    QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    sim = {'ns': 1000 * 10**9}
    running = threading.Event()

    def tick():                                       # sim time at half the wall rate, 200 Hz
        while not running.is_set():
            clock.publish(Clock(clock=rclpy.time.Time(nanoseconds=sim['ns']).to_msg()))
            sim['ns'] += 2_500_000
            time.sleep(0.005)
    ticker = threading.Thread(target=tick, daemon=True)
    ticker.start()
    try:
        node = nodes(checkpoint=BASELINE, use_sim_time=True)     # waits for the first /clock
        deadline = time.monotonic() + 10.0
        while len(received) < 20 and time.monotonic() < deadline:
            time.sleep(0.02)
        start = time.monotonic()
        first = len(received)
        time.sleep(2.0)
        count = len(received) - first
    finally:
        running.set()
        ticker.join(1.0)
    stamps = np.array([ros_convert.time_to_seconds(m.header.stamp) for m in received])
    assert 999.0 < stamps[0] < 1100.0, stamps[0]      # stamps in sim time
    assert_on_stamp_grid(stamps, stamps[0], 30, node.node.frames_skipped)
    # sim time runs at half speed: 15 frames per wall second, not 30
    assert 10 <= count / (time.monotonic() - start) <= 20, count


@pytest.mark.parametrize('override, reason', [('fps:=1000.0', 'fps out of range'),
                                              ('fps:=fast', "expecting type 'DOUBLE'")])
def test_a_start_up_value_rclpy_refuses_ends_the_executable_with_the_reason(override, reason):
    # out of range or of the wrong type, refused where rclpy declares it: a clear error and exit 1
    result = subprocess.run([sys.executable, '-m', 'motion_synth_node.node', '--ros-args', '-p', override],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1, result.stderr
    assert 'invalid parameter:' in result.stderr and reason in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr, result.stderr


@pytest.mark.parametrize('module, parameters', [
    ('motion_synth_node.node', ('checkpoint', 'horizon_s', 'label')),
    ('motion_synth_node.seed_publisher', ('clip', 'label', 'fps'))])
def test_help_lists_the_parameters_and_unknown_ros_arguments_end_with_the_reason(module, parameters):
    def run(*args):
        return subprocess.run([sys.executable, '-m', module, *args], capture_output=True, text=True,
                              timeout=60)

    result = run('--help')
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith('usage: ')
    assert all(f'\n  {name} = ' in result.stdout for name in parameters), result.stdout
    result = run('--ros-args', '--bogus')
    assert result.returncode == 1 and "unknown ROS arguments ['--bogus']" in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr, result.stderr


def test_a_params_file_that_cannot_be_read_ends_the_executable_with_the_reason(tmp_path):
    broken = tmp_path / 'broken.yaml'
    broken.write_text('motion_synth:\n  ros__parameters:\n    fps: [30\n')
    for path, reason in ((broken, 'Error parsing'), (tmp_path / 'missing.yaml', 'Error opening YAML file')):
        command = [sys.executable, '-m', 'motion_synth_node.node', '--ros-args', '--params-file', str(path)]
        result = subprocess.run(command, capture_output=True, text=True, timeout=60)
        assert result.returncode == 1, result.stderr
        assert 'motion_synth: error: cannot read the ROS arguments' in result.stderr, result.stderr
        assert reason in result.stderr and 'Traceback' not in result.stderr, result.stderr


def test_unknown_parameters_and_arguments_outside_ros_args_are_named(nodes, capfd):
    from motion_synth_node.ros_startup import init_ros, unknown_parameters

    node = nodes(checkpoint=BASELINE, fsp=60.0, horizon_s=0.5)        # fsp: a typo of fps
    assert unknown_parameters(node.node) == ['fsp']
    assert init_ros(['motion_synth_node', '--fps', '10', '--ros-args', '-p', 'fps:=30.0'], 'motion_synth')
    rclpy.shutdown()
    assert 'motion_synth: warning: ignored arguments --fps 10 (parameters go after --ros-args' \
        in capfd.readouterr().err


def test_dds_memory_profile_is_set_for_the_executable_only_when_none_is_given(monkeypatch):
    for name in ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE',
                 'RMW_FASTRTPS_USE_QOS_FROM_XML'):
        monkeypatch.delenv(name, raising=False)
    use_dynamic_dds_memory()
    profile = Path(os.environ['FASTDDS_DEFAULT_PROFILES_FILE'])
    assert profile.is_file() and '<historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>' in profile.read_text()
    assert os.environ['RMW_FASTRTPS_USE_QOS_FROM_XML'] == '1'
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '/mine.xml')
    use_dynamic_dds_memory()
    assert os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] == '/mine.xml'


def test_hostile_input_never_starves_the_frame_stream(tmp_path):
    """A short version of benchmarks/node_input_hostile.py: 1,500 hostile messages (up to 2 MB) at 400/s."""
    def flood():
        out = tmp_path / 'hostile.json'
        command = [sys.executable, str(REPO / 'benchmarks' / 'node_input_hostile.py'), '--messages', '1500',
                   '--work', str(tmp_path), '--out', str(out)]
        subprocess.run(command, check=True, timeout=180, cwd=REPO)
        return json.loads(out.read_text())
    result = flood()
    on_time = result['frames_skipped_by_node'] == 0 and result['receive_interval_ms']['max'] <= 2e3 / 30
    # once more if the whole machine paused (the probe's sleeps stalled too), or if the node kept every frame
    # on its stamp (its frame thread never ran max_frame_lag_s late) and the listener got one run of frames
    # late at once (up to 1/3 s, then 9-10 frames within 3 ms): Fast DDS holding the listener's receive
    # threads while it discovers the sender process over shared memory (a port health check that sleeps
    # under the participant-discovery mutex; benchmarks/dds_discovery_hold.py, docs/node.md), not the
    # node; the sender now lets discovery settle before its flood; a starved node fails both runs
    held_downstream = (result['frames_skipped_by_node'] == 0
                       and result['receive_interval_ms']['over_2_periods'] == 1)
    if not on_time and (result['machine_stall_ms_max'] > 2e3 / 30 or held_downstream):
        result = flood()
    log = (tmp_path / 'node.log').read_text()
    assert result['node_alive_after'] and result['node_tracebacks'] == 0, log
    assert result['messages_over_1MB'] > 0 and result['messages_per_s'] >= 200
    assert result['frames_fraction'] >= 0.99, result
    assert result['frames_skipped_by_node'] == 0, result
    assert result['receive_interval_ms']['max'] <= 2e3 / 30, result
    assert result['rss_mb']['growth'] <= 20, result
    for reason in ('joint_count', 'not_finite', 'empty', 'frame_id', 'joint_names', 'too_large'):
        assert f'dropped bad message ({reason})' in log, reason


def test_frame_thread_priority_falls_back_with_a_warning_where_not_permitted(nodes, monkeypatch, capfd):
    node = nodes(checkpoint=BASELINE)
    assert node.wait_state('active') == 'active'

    def refuse(*args):
        raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr('motion_synth_node.node.os.sched_setscheduler', refuse)
    node.node.frame_thread_realtime = False
    node.node._raise_frame_thread_priority(20)
    assert not node.node.frame_thread_realtime
    assert 'frame_thread_priority 20: real-time scheduling not permitted' in capfd.readouterr().err
