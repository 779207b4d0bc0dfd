"""The motion_synth node over real DDS: the installed executable, a test client, no mocks.

One node process (started with no arguments, so it runs the shipped default
model) serves the tests in file order; the lifecycle test ends it with the
shutdown transition. A second process checks SIGINT.
"""
import os
import signal
import subprocess
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import rclpy
import torch
from geometry_msgs.msg import PoseArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from motion_synth_node import ros_convert
from motion_synth_node.ros_client import BackgroundNode, executable, start_process_group, stop_process_group
from motion_synth_node.seed_publisher import ClipLoop, find_clip

FPS = 30.0
OUTPUTS = {
    'synthesized/pose_array': PoseArray,
    'synthesized/joint_states': JointState,
    'synthesized/trajectory': JointTrajectory,
    'synthesized/markers': MarkerArray,
}
# Set MOTION_SYNTH_TEST_CHECKPOINT=zero_velocity to try the plumbing without the shipped model.
CHECKPOINT = os.environ.get('MOTION_SYNTH_TEST_CHECKPOINT', '')


def start_node(log_path: Path, *ros_args: str) -> subprocess.Popen:
    """Start the installed executable in its own process group, stderr+stdout to ``log_path``."""
    command = executable('motion_synth_node')
    assert command[0].endswith('lib/motion_synth_node/motion_synth_node'), command   # installed, not -m
    if CHECKPOINT:
        ros_args = ('-p', f'checkpoint:={CHECKPOINT}', *ros_args)
    if ros_args:
        command += ['--ros-args', *ros_args]
    return start_process_group(command, log_path)


stop = stop_process_group


class Client(BackgroundNode):
    """A plain rclpy client of the node: records every output, publishes seeds and controls."""

    def __init__(self):
        super().__init__('motion_synth_test_client')
        self._lock = threading.Lock()
        self.records = defaultdict(list)            # topic -> [(receive time, message)]
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        for topic, kind in OUTPUTS.items():
            self.node.create_subscription(kind, topic, self._recorder(topic), reliable)
        self.seed_pose = self.node.create_publisher(PoseArray, 'seed/pose_array', 10)        # reliable
        self.seed_joints = self.node.create_publisher(
            JointState, 'seed/joint_states', QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.label = self.node.create_publisher(String, 'control_label', 10)
        self.vector = self.node.create_publisher(Float32MultiArray, 'control_vector', 10)

    def _recorder(self, topic):
        def record(message):
            with self._lock:
                self.records[topic].append((time.monotonic(), message))
        return record

    def messages(self, topic, since=0.0):
        with self._lock:
            return [(t, m) for t, m in self.records[topic] if t >= since]

    def wait_for(self, topic, count=1, since=0.0, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = self.messages(topic, since)
            if len(found) >= count:
                return found
            time.sleep(0.02)
        raise AssertionError(f'{len(self.messages(topic, since))} of {count} messages on {topic} '
                             f'within {timeout} s')

    def collect(self, topic, seconds):
        start = time.monotonic()
        time.sleep(seconds)
        return [(t, m) for t, m in self.messages(topic, start) if t <= start + seconds]

    def now(self):
        return self.node.get_clock().now()

    @staticmethod
    def wait_matched(*publishers, timeout=10.0):
        """Wait until every publisher has a subscriber (DDS drops what is published before)."""
        deadline = time.monotonic() + timeout
        while any(p.get_subscription_count() < 1 for p in publishers) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert all(p.get_subscription_count() >= 1 for p in publishers), 'the node did not subscribe'

    def call(self, kind, name, request, timeout=10.0):
        client = self.node.create_client(kind, name)
        try:
            assert client.wait_for_service(timeout_sec=timeout), f'service {name} not available'
            future = client.call_async(request)
            deadline = time.monotonic() + timeout
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            assert future.done(), f'service {name} did not answer within {timeout} s'
            return future.result()
        finally:
            self.node.destroy_client(client)


def pose_array(positions, stamp, frame_id='world'):
    return ros_convert.positions_to_pose_array(positions, stamp, frame_id)


def positions(message):
    return ros_convert.pose_array_to_positions(message, None)


def stamp_seconds(message):
    return ros_convert.time_to_seconds(message.header.stamp)


def assert_on_time(records, seconds, fps=FPS):
    """~fps messages over ``seconds``; stamps on the 1/fps grid, consecutive but for frames skipped.

    A node that got no CPU for over max_frame_lag_s skips the frames whose
    time has passed (stamps jump by whole frames); any other step is a bug.
    """
    assert len(records) >= 0.8 * fps * seconds, f'{len(records)} frames in {seconds} s at {fps} Hz'
    assert len(records) <= 1.2 * fps * seconds + 2
    steps = np.diff([stamp_seconds(m) for _, m in records]) * fps             # in frames
    np.testing.assert_allclose(steps, np.round(steps), atol=2e-6 * fps)
    assert np.all(np.round(steps) >= 1), steps


@pytest.fixture(scope='module')
def walk():
    return find_clip('', 'walk')


@pytest.fixture(scope='module')
def client():
    client = Client()
    yield client
    client.close()


@pytest.fixture(scope='module')
def node(tmp_path_factory, client):
    log_path = tmp_path_factory.mktemp('node') / 'motion_synth.log'
    process = start_node(log_path)                 # no arguments: the shipped model at 30 Hz
    try:
        client.wait_for('synthesized/pose_array', timeout=30.0)
    except AssertionError:
        stop(process)
        raise AssertionError('no output from the node; its log:\n' + log_path.read_text()) from None
    client.wait_matched(client.seed_pose, client.seed_joints, client.label, client.vector)
    process.log_path = log_path
    yield process
    if process.poll() is None:
        stop(process)


def publish_walk(client, walk, seconds, offset=(0.0, 0.0, 0.0), as_joint_state=False, names=None,
                 until=None, max_seconds=15.0):
    """Publish the real walk clip shifted by ``offset`` at 30 Hz; return the last frame sent.

    Publishes for ``seconds``, then, if ``until(last_frame)`` is given, goes on
    until it holds or ``max_seconds`` have passed: a loaded machine may take
    longer than the nominal window plus horizon to pick the input up.
    """
    frames = ClipLoop(walk)
    frame = None
    shift = np.asarray(offset, np.float32)
    start = time.monotonic()
    sent = 0
    while sent < int(seconds * walk.fps) or (
            until is not None and not until(frame) and time.monotonic() - start < max_seconds):
        frame = frames.next() + shift
        stamp = client.now().to_msg()
        if as_joint_state:
            order = np.random.default_rng(0).permutation(len(names))
            flat = frame.reshape(-1)
            client.seed_joints.publish(JointState(header=pose_array(frame, stamp).header,
                                                  name=[names[i] for i in order],
                                                  position=flat[order].tolist()))
        else:
            client.seed_pose.publish(pose_array(frame, stamp))
        sent += 1
        time.sleep(1.0 / walk.fps)
    return frame


def output_follows(client, distance_m=1.0):
    """Return a predicate: the latest output's root is within ``distance_m`` of a seed frame's root."""
    def follows(seed_frame):
        latest = client.messages('synthesized/pose_array')
        if not latest:
            return False
        return np.linalg.norm(positions(latest[-1][1])[0, :2] - seed_frame[0, :2]) < distance_m
    return follows


def plan_text(client, received, trajectory, timeout=3.0) -> str:
    """Return the text the markers show above the head as a played ``trajectory`` starts playing.

    The node stamps a plan at its first frame and switches the text when that frame plays: the first
    markers stamped at or after it (a frame skipped under load is not published), within the plan.
    """
    start = trajectory.header.stamp.sec + trajectory.header.stamp.nanosec * 1e-9
    end = start + 0.5
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for _, message in client.messages('synthesized/markers', since=received - 1.0):
            if len(message.markers) > 2:
                stamp = message.markers[2].header.stamp
                if start - 1e-4 <= stamp.sec + stamp.nanosec * 1e-9 < end:
                    return message.markers[2].text
        time.sleep(0.02)
    raise AssertionError(f'no markers in the first 0.5 s of the plan stamped {start:.3f} within {timeout} s')


def first_plan_showing(client, text, since, timeout=3.0, in_flight_s=0.25):
    """Return (received, trajectory): the first plan received after ``since`` that plays under ``text``.

    A control takes effect from the next horizon, so a plan being made as the control arrived is
    published just after it and still plays the old one; only such a plan (received within
    ``in_flight_s`` of ``since``) may precede the first plan of the new control.
    """
    received = client.wait_for('synthesized/trajectory', count=1, since=since, timeout=timeout)
    first = received[0]
    shown = plan_text(client, *first)
    if shown == text:
        return first
    late = first[0] - since
    assert late < in_flight_s, f'the first plan, {late:.3f} s after the change, shows {shown!r}'
    second = client.wait_for('synthesized/trajectory', count=2, since=since, timeout=timeout)[1]
    assert plan_text(client, *second) == text, f'the plan after it shows {plan_text(client, *second)!r}'
    return second


def test_streams_frames_at_the_configured_rate_with_the_right_joints(node, client, walk):
    records = client.collect('synthesized/pose_array', 2.0)
    assert_on_time(records, 2.0)
    assert all(len(m.poses) == walk.skeleton.num_joints for _, m in records)
    assert all(m.header.frame_id == 'world' for _, m in records)
    joint_states = client.wait_for('synthesized/joint_states')
    assert list(joint_states[-1][1].name) == ros_convert.joint_state_names(walk.skeleton)
    markers = client.wait_for('synthesized/markers')[-1][1].markers
    assert [(m.ns, m.id) for m in markers] == [('motion_synth', 0), ('motion_synth', 1), ('motion_synth', 2)]
    assert markers[2].text == 'walk'
    trajectory = client.wait_for('synthesized/trajectory', timeout=3.0)[-1][1]
    assert len(trajectory.points) == 30
    assert list(trajectory.joint_names) == ros_convert.joint_state_names(walk.skeleton)


def test_seed_input_moves_the_output_to_the_seed(node, client, walk):
    offset = (-30.0, 40.0, 0.0)
    before = positions(client.messages('synthesized/pose_array')[-1][1])
    assert np.linalg.norm(before[0, :2] - offset[:2]) > 10.0
    start = time.monotonic()
    last_seed = publish_walk(client, walk, 2.5, offset, until=output_follows(client))
    records = client.messages('synthesized/pose_array', start)
    assert_on_time(records, time.monotonic() - start)
    after = positions(records[-1][1])
    # the output now lives where the input is, in the seed's frame
    assert np.linalg.norm(after[0, :2] - last_seed[0, :2]) < 1.0
    # receding mode re-plans from the input; the log says when input took over (re-plans log it too)
    assert 'seeding from real input' in node.log_path.read_text()


def test_joint_state_seeds_in_any_name_order_are_used(node, client, walk):
    offset = (40.0, -30.0, 0.0)
    names = ros_convert.joint_state_names(walk.skeleton)
    # a new track seeds after a whole window (1 s) + up to one horizon (1 s) + generation_lead_s
    last_seed = publish_walk(client, walk, 2.5, offset, as_joint_state=True, names=names,
                             until=output_follows(client))
    after = positions(client.messages('synthesized/pose_array')[-1][1])
    assert np.linalg.norm(after[0, :2] - last_seed[0, :2]) < 1.0


def test_receding_horizon_follows_a_1_m_step_in_the_seed_within_half_a_second(node, client, walk):
    """Every seed frame re-plans: the output joins a track that jumps 1 m sideways within 0.5 s."""
    loop = ClipLoop(walk)
    sent = []
    for index in range(int(2.5 * walk.fps)):              # 1 s walking, then the same walk moved 1 m in y
        frame = loop.next() + np.float32([0.0, 1.0 if index >= walk.fps else 0.0, 0.0])
        client.seed_pose.publish(pose_array(frame, client.now().to_msg()))
        sent.append((time.monotonic(), frame[0, 1]))
        time.sleep(1.0 / walk.fps)
    step_time = sent[int(walk.fps)][0]
    frames = [(t, positions(m)[0, 1]) for t, m in client.messages('synthesized/pose_array', step_time)]
    seed_times = np.array([t for t, _ in sent])
    seed_y = np.array([y for _, y in sent])

    def seed_at(t):
        return seed_y[max(np.searchsorted(seed_times, t, side='right') - 1, 0)]
    close = [abs(y - seed_at(t)) <= 0.1 for t, y in frames]
    followed = next((frames[i][0] for i in range(len(frames) - 4) if all(close[i:i + 5])), None)  # 5 in a row
    took = None if followed is None else followed - step_time
    assert took is not None and took <= 0.5, (took, frames[:20])


def test_when_input_stops_the_output_continues(node, client, walk):
    # a whole seed window, then a horizon from it
    last_seed = publish_walk(client, walk, 2.0, until=output_follows(client))
    time.sleep(1.0)                                       # input is now stale (seed_timeout_s 0.5)
    records = client.collect('synthesized/pose_array', 2.0)
    assert_on_time(records, 2.0)
    frames = np.stack([positions(m) for _, m in records])
    assert np.linalg.norm(frames[0, 0, :2] - last_seed[0, :2]) < 2.0      # continues where input ended
    speed = np.linalg.norm(np.diff(frames, axis=0), axis=-1).mean() * FPS   # mean joint speed, m/s
    assert speed > 0.1, f'the avatar froze when the input stopped (mean joint speed {speed:.3f} m/s)'


def test_label_change_changes_the_motion_within_one_horizon(node, client, walk):
    from motion_synth_node.synthesizer import load_synthesis_predictor

    predictor = load_synthesis_predictor(CHECKPOINT, num_threads=1)
    time.sleep(0.6)                                       # no fresh input: the node feeds back its output
    switch_label = 'run' if 'run' in predictor.label_names else predictor.label_names[0]
    previous = client.wait_for('synthesized/trajectory', since=time.monotonic(), timeout=3.0)[-1][1]
    switched = time.monotonic()
    client.label.publish(String(data=switch_label))
    # the label shown above the head switches when the first horizon of the new label starts playing
    trajectory = first_plan_showing(client, switch_label, since=switched)
    waited = trajectory[0] - switched
    assert waited <= 1.0 + 0.3, f'no new horizon {waited:.2f} s after the switch'
    generated = ros_convert.trajectory_to_frames(trajectory[1], predictor.skeleton)
    seed = ros_convert.trajectory_to_frames(previous, predictor.skeleton)[-predictor.seed_frames:]
    samples = 8                                           # a GAN samples noise: compare with the mean motion

    def predicted(label):
        seeds = np.repeat(seed[None], samples, axis=0)
        controls = np.repeat(predictor.label_vector(label)[None], samples, axis=0)
        return predictor.predict(seeds, controls, generator=torch.Generator().manual_seed(0)).mean(axis=0)

    as_switched, as_before = predicted(switch_label), predicted('walk')
    assert np.abs(as_switched - as_before).mean() > 0.005, 'the model ignores the label'
    # the first horizon after the switch is motion of the new label (its second half: the first eases in
    # from what played; with the guards on it is seeded from the nearest real window of the new label)
    db = predictor.motion_db
    settled = generated[len(generated) // 2:]
    to_new = float(np.median(db.pose_distance(switch_label, settled)))
    to_old = float(np.median(db.pose_distance('walk', settled)))
    assert to_new < 0.7 * to_old, (to_new, to_old)
    client.label.publish(String(data='walk'))


def test_a_control_vector_blends_labels_from_the_next_horizon(node, client):
    from motion_synth_node.synthesizer import load_synthesis_predictor

    predictor = load_synthesis_predictor(CHECKPOINT)
    labels = predictor.label_names
    weights = [0.0] * len(labels)
    weights[labels.index('walk')], weights[labels.index('run')] = 1.0, 3.0
    sent = time.monotonic()
    client.vector.publish(Float32MultiArray(data=weights))
    trajectory_time, trajectory = first_plan_showing(client, 'run 0.75 + walk 0.25', since=sent)
    assert trajectory_time - sent <= 1.0 + 0.3, f'no blended horizon {trajectory_time - sent:.2f} s after'
    # the motion follows the heavier label: the settled half of that horizon is nearer real run than walk
    settled = ros_convert.trajectory_to_frames(trajectory, predictor.skeleton)[predictor.future_frames // 2:]
    to_run = float(np.median(predictor.motion_db.pose_distance('run', settled)))
    to_walk = float(np.median(predictor.motion_db.pose_distance('walk', settled)))
    assert to_run < to_walk, (to_run, to_walk)
    assert 'control -> run 0.75, walk 0.25 (from the next horizon' in node.log_path.read_text()
    # a one-hot vector is a label switch: with one stream it keeps the label parameter in step
    weights = [0.0] * len(labels)
    weights[labels.index('jump')] = 2.0
    client.vector.publish(Float32MultiArray(data=weights))
    deadline = time.monotonic() + 5.0
    while 'label -> jump' not in node.log_path.read_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert 'label -> jump' in node.log_path.read_text()
    label = client.call(GetParameters, 'motion_synth/get_parameters', GetParameters.Request(names=['label']))
    assert label.values[0].string_value == 'jump'
    client.label.publish(String(data='walk'))
    client.wait_for('synthesized/trajectory', since=time.monotonic(), timeout=3.0)


def test_bad_messages_are_dropped_with_throttled_warnings_and_output_stays_on_time(node, client, walk):
    joints = walk.skeleton.num_joints
    names = ros_convert.joint_state_names(walk.skeleton)
    good = walk.positions[0]
    start = time.monotonic()
    for _ in range(20):
        stamp = client.now().to_msg()
        earlier = (client.now() - rclpy.duration.Duration(seconds=1.0)).to_msg()
        garbage = [
            (client.seed_pose, pose_array(good[:joints - 3], stamp)),                     # wrong joint count
            (client.seed_pose, pose_array(np.full((joints, 3), np.nan), stamp)),          # NaN
            (client.seed_pose, PoseArray()),                                              # empty
            (client.seed_pose, pose_array(good, stamp, frame_id='camera')),               # wrong frame
            (client.seed_joints, JointState(name=names[:-3], position=[0.0] * (3 * joints - 3))),
            (client.label, String(data='moonwalk')),                                      # unknown label
            (client.vector, Float32MultiArray(data=[1.0, 2.0])),                          # wrong length
            (client.seed_pose, pose_array(good, stamp)),                                  # a good frame, then
            (client.seed_pose, pose_array(good, earlier)),                                # stamps backwards
        ]
        for publisher, message in garbage:       # paced: the seed subscription keeps only the latest
            publisher.publish(message)
            time.sleep(0.004)
        time.sleep(1.0 / 30)
    records = client.messages('synthesized/pose_array', start)
    assert_on_time(records, time.monotonic() - start)
    assert node.poll() is None, 'the node died'
    time.sleep(2.1)                                       # the throttle window passes
    client.seed_pose.publish(pose_array(good[:joints - 3], client.now().to_msg()))
    time.sleep(0.5)
    log = node.log_path.read_text()
    for reason in ('joint_count', 'not_finite', 'empty', 'frame_id', 'joint_names', 'unknown_label',
                   'bad_control', 'stamp_backwards'):
        warnings = [line for line in log.splitlines() if f'dropped bad message ({reason})' in line]
        assert warnings, f'no warning for {reason}:\n{log}'
        assert len(warnings) <= 3, f'{len(warnings)} {reason} warnings: not throttled'
    last = [line for line in log.splitlines() if 'dropped bad message (joint_count)' in line][-1]
    assert 'similar warnings suppressed' in last, last
    assert int(last.split('[')[-1].split()[0]) >= 10, last        # the counter counts every drop
    assert 'valid labels: ' in log and 'walk' in log
    markers = client.wait_for('synthesized/markers', since=time.monotonic())[-1][1].markers
    assert markers[2].text == 'walk'                     # the unknown label changed nothing


def test_a_stalled_node_skips_the_frames_it_missed_and_stays_on_time(node, client):
    """SIGSTOP for 0.6 s: the frames whose time passed are skipped, not played late."""
    def stamp_lag(records):             # receive time - stamp, constant while the stream is on time
        return np.median([received - stamp_seconds(m) for received, m in records])

    before = client.wait_for('synthesized/pose_array', count=15, since=time.monotonic())
    os.kill(node.pid, signal.SIGSTOP)
    try:
        time.sleep(0.6)
    finally:
        os.kill(node.pid, signal.SIGCONT)
    resumed = time.monotonic()
    after = client.wait_for('synthesized/pose_array', count=15, since=resumed + 0.3)
    # without skipping, every later frame would arrive 0.6 s behind its stamp; half of that separates
    # skipping from not (one CI run saw 0.21 s, 9 runs here under 1 ms; a step of the VM's wall clock
    # would do it: stamps are wall time, receive times monotonic)
    assert abs(stamp_lag(after) - stamp_lag(before)) < 0.3, (stamp_lag(before), stamp_lag(after))
    across = client.messages('synthesized/pose_array', before[-1][0])
    steps = np.round(np.diff([stamp_seconds(m) for _, m in across]) * FPS)
    assert steps.max() >= 12, steps                  # ~18 frames skipped at once, stamps on the grid
    assert_on_time(after[:15], 0.5)
    deadline = time.monotonic() + 5.0
    while 'frames to stay on time' not in node.log_path.read_text() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert 'frames to stay on time' in node.log_path.read_text(), node.log_path.read_text()


def parameter(name, value):
    if isinstance(value, str):
        return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                            string_value=value))
    return ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                        double_value=float(value)))


def test_parameters_have_ranges_and_the_label_parameter_is_validated(node, client):
    described = client.call(DescribeParameters, 'motion_synth/describe_parameters',
                            DescribeParameters.Request(names=['fps', 'checkpoint', 'seed_qos_depth']))
    fps, checkpoint, depth = described.descriptors
    assert (fps.floating_point_range[0].from_value, fps.floating_point_range[0].to_value) == (1.0, 240.0)
    assert 'default model' in checkpoint.description
    assert depth.integer_range[0].from_value == 1
    result = client.call(SetParameters, 'motion_synth/set_parameters',
                         SetParameters.Request(parameters=[parameter('fps', 1000.0)])).results[0]
    assert not result.successful
    # a configure-time value set while active is taken, and the log says it waits for a configure
    result = client.call(SetParameters, 'motion_synth/set_parameters',
                         SetParameters.Request(parameters=[parameter('fps', 30.0)])).results[0]
    assert result.successful
    deadline = time.monotonic() + 5.0
    while 'parameter fps: read on configure; the active node keeps' not in node.log_path.read_text() \
            and time.monotonic() < deadline:
        time.sleep(0.05)
    assert 'parameter fps: read on configure; the active node keeps' in node.log_path.read_text()
    # the loaded model bounds horizon_s (the declared range alone allows 10 s)
    result = client.call(SetParameters, 'motion_synth/set_parameters',
                         SetParameters.Request(parameters=[parameter('horizon_s', 5.0)])).results[0]
    assert not result.successful and 'outside the model horizon' in result.reason, result.reason
    result = client.call(SetParameters, 'motion_synth/set_parameters',
                         SetParameters.Request(parameters=[parameter('label', 'moonwalk')])).results[0]
    assert not result.successful and 'valid labels' in result.reason
    changed = time.monotonic()
    result = client.call(SetParameters, 'motion_synth/set_parameters',
                         SetParameters.Request(parameters=[parameter('label', 'run')])).results[0]
    assert result.successful
    client.wait_for('synthesized/trajectory', since=changed, timeout=3.0)
    # the label takes effect from the next horizon; a plan made as it was set may still be walk (seen
    # once on a loaded machine), so the label shown above the head switches within two horizons
    deadline, texts = time.monotonic() + 5.0, []
    while 'run' not in texts and time.monotonic() < deadline:
        texts = [m.markers[2].text for _, m in client.messages('synthesized/markers', changed)
                 if len(m.markers) > 2]
        time.sleep(0.05)
    assert 'run' in texts, texts[-5:]
    client.call(SetParameters, 'motion_synth/set_parameters',
                SetParameters.Request(parameters=[parameter('label', 'walk')]))


def change_state(client, transition, timeout=30.0):
    # configure loads the model: on a loaded 2-core machine that can take several seconds
    response = client.call(ChangeState, 'motion_synth/change_state',
                           ChangeState.Request(transition=Transition(id=transition)), timeout=timeout)
    assert response.success, f'transition {transition} failed'


def lifecycle_state(client):
    return client.call(GetState, 'motion_synth/get_state', GetState.Request()).current_state.id


def test_lifecycle_transitions_and_shutdown_are_clean(node, client):
    assert lifecycle_state(client) == State.PRIMARY_STATE_ACTIVE
    change_state(client, Transition.TRANSITION_DEACTIVATE)
    assert lifecycle_state(client) == State.PRIMARY_STATE_INACTIVE
    time.sleep(0.3)
    assert not client.collect('synthesized/pose_array', 1.0), 'an inactive node published'
    change_state(client, Transition.TRANSITION_ACTIVATE)
    client.wait_for('synthesized/pose_array', since=time.monotonic(), timeout=5.0)
    change_state(client, Transition.TRANSITION_DEACTIVATE)
    change_state(client, Transition.TRANSITION_CLEANUP)
    assert lifecycle_state(client) == State.PRIMARY_STATE_UNCONFIGURED
    change_state(client, Transition.TRANSITION_CONFIGURE)
    change_state(client, Transition.TRANSITION_ACTIVATE)
    resumed = client.wait_for('synthesized/pose_array', count=30, since=time.monotonic(), timeout=5.0)
    assert_on_time(resumed[:30], 1.0)
    change_state(client, Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert node.wait(10.0) == 0
    log = node.log_path.read_text()
    assert 'Traceback' not in log and 'ERROR' not in log, log


def test_executable_with_no_arguments_streams_and_stops_on_sigint(tmp_path, client):
    process = start_node(tmp_path / 'node.log')
    try:
        first = client.wait_for('synthesized/pose_array', since=time.monotonic(), timeout=30.0)[0][0]
        time.sleep(max(0.0, first + 0.2 - time.monotonic()))
        assert_on_time(client.collect('synthesized/pose_array', 2.0), 2.0)
    finally:
        code = stop(process)
    assert code == 0
    log = (tmp_path / 'node.log').read_text()
    assert 'Traceback' not in log, log


def test_several_streams_share_one_node_each_on_its_own_topics(tmp_path, client, walk):
    process = start_node(tmp_path / 'streams.log', '-p', 'streams:=[alice, bob]', '-p', 'fps:=20.0',
                         '-p', 'horizon_s:=0.5')
    try:
        alice, bob, trajectories, alice_trajectories = [], [], [], []
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        subscriptions = [
            client.node.create_subscription(PoseArray, 'alice/synthesized/pose_array', alice.append, qos),
            client.node.create_subscription(PoseArray, 'bob/synthesized/pose_array', bob.append, qos),
            client.node.create_subscription(JointTrajectory, 'bob/synthesized/trajectory',
                                            trajectories.append, qos),
            client.node.create_subscription(JointTrajectory, 'alice/synthesized/trajectory',
                                            alice_trajectories.append, qos)]
        seed = client.node.create_publisher(PoseArray, 'bob/seed/pose_array', 10)
        label = client.node.create_publisher(String, 'alice/control_label', 10)
        deadline = time.monotonic() + 30.0
        while not (alice and bob) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert alice and bob, (tmp_path / 'streams.log').read_text()
        client.wait_matched(seed, label)
        label.publish(String(data='run'))
        frames = ClipLoop(walk)

        def bob_follows_its_seed():
            return np.linalg.norm(positions(bob[-1])[0, :2] - [50.0, 0.0]) < 5.0

        # Only bob gets seeds, far away. It follows them once a whole seed window has arrived and the
        # next horizon has played out; on a loaded machine that takes longer than 2 s, so keep seeding.
        deadline = time.monotonic() + 15.0
        sent = 0
        while (sent < 60 or not bob_follows_its_seed()) and time.monotonic() < deadline:
            seed.publish(pose_array(frames.next() + np.float32([50.0, 0.0, 0.0]), client.now().to_msg()))
            sent += 1
            time.sleep(1.0 / 30)
        assert bob_follows_its_seed(), (sent, positions(bob[-1])[0], (tmp_path / 'streams.log').read_text())
        assert np.linalg.norm(positions(alice[-1])[0, :2] - [50.0, 0.0]) > 20.0
        # alice plays whole horizons (horizon_s 0.5 at 30 fps); bob's seeds re-plan the whole model horizon
        assert alice_trajectories and all(len(t.points) == 15 for t in alice_trajectories)
        assert trajectories and max(len(t.points) for t in trajectories) > 15
        steps = np.diff([stamp_seconds(m) for m in alice[-20:]])
        np.testing.assert_allclose(steps, 1.0 / 20.0, atol=2e-6)          # fps parameter honoured
        log = (tmp_path / 'streams.log').read_text()
        assert '2 stream(s)' in log and 'alice: label -> run' in log and 'bob: seeding from real input' in log
        for subscription in subscriptions:
            client.node.destroy_subscription(subscription)
    finally:
        assert stop(process) == 0


def test_without_autostart_the_node_waits_for_a_lifecycle_manager(tmp_path, client):
    log_path = tmp_path / 'manual.log'
    process = start_node(log_path, '-p', 'autostart:=false')
    try:
        state, deadline = None, time.monotonic() + 30.0
        while state is None and time.monotonic() < deadline:
            try:  # a stopped node's services can linger in the DDS graph for a moment: ask again
                state = lifecycle_state(client)
            except AssertionError:
                continue
        assert state == State.PRIMARY_STATE_UNCONFIGURED, (state, log_path.read_text())
        assert not client.collect('synthesized/pose_array', 0.5)
        change_state(client, Transition.TRANSITION_CONFIGURE)
        change_state(client, Transition.TRANSITION_ACTIVATE)
        try:
            client.wait_for('synthesized/pose_array', since=time.monotonic(), timeout=10.0)
        except AssertionError as error:
            raise AssertionError(f'{error}; node log:\n{log_path.read_text()}') from None
    finally:
        assert stop(process) == 0
