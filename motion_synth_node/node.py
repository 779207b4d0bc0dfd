"""The ``motion_synth`` lifecycle node: a thin ROS 2 adapter around the Synthesizer.

Subscribes seed skeletons (``seed/pose_array``, ``seed/joint_states``) and
controls (``control_label``, ``control_vector``); publishes one synthesised
frame every 1/fps (``synthesized/pose_array``, ``synthesized/joint_states``,
``synthesized/markers``), each new plan (``synthesized/trajectory``) and, once
a second, ``/diagnostics``.

Lifecycle: parameters are declared in ``__init__``; ``configure`` validates
them (initial overrides too), loads the model and creates the (lifecycle)
publishers and the subscriptions, so every topic exists while the node is
inactive; ``activate`` starts the frame and generation threads from the
model's stored seed window; ``deactivate`` stops them (joined with a timeout);
``cleanup`` frees everything. With ``autostart`` (default) the node configures
and activates itself. Inference failing ``max_inference_failures`` times in a
row deactivates the node, with the reason logged.

Threads (docs/node.md): a frame thread publishes frame k at ``start + k / fps``
of the node's clock (ROS time, so ``use_sim_time`` works) and does nothing
else; a generation thread runs inference when woken (a new seed frame in
receding-horizon mode, the queue running low in played-horizon mode); one
SingleThreadedExecutor runs the input callbacks, services and the diagnostics
timer. Inputs arrive serialized (``raw=True``): a message is counted against
a per-topic rate limit and a size limit before a byte is decoded, and seeds
are decoded by numpy (motion_synth_node/cdr.py), so no input can starve the
frame stream. (rclpy's MultiThreadedExecutor is not used: it re-queues waiting
callbacks in a busy loop.) When the frame thread falls more than
``max_frame_lag_s`` behind the clock, the frames whose time has passed are
skipped (k jumps, with a warning), so the output stays on time.
"""
from __future__ import annotations

import os
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import State, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from motion_synth_node import cdr, ros_convert
from motion_synth_node.errors import MotionSynthError
from motion_synth_node.node_parameters import (
    PARAMETERS,
    RUN_TIME_PARAMETERS,
    SEED_RELIABILITIES,
    TOPIC_PARAMETERS,
    NodeSettings,
    horizon_problem,
    parameter_problem,
)
from motion_synth_node.playback import Playback
from motion_synth_node.ros_startup import (
    help_requested,
    init_ros,
    print_help,
    warn_unknown_parameters,
)
from motion_synth_node.ros_teardown import EXIT_QUIET_WAIT_S, bounded_teardown, wait_for_quiet_graph
from motion_synth_node.seed_buffer import InputRejected
from motion_synth_node.shutdown_signal import ShutdownSignal
from motion_synth_node.synthesizer import (
    SOURCE_FEEDBACK,
    SOURCE_INPUT,
    SOURCE_MATCHED,
    SOURCE_REAL,
    SOURCE_STORED,
    Synthesizer,
    load_synthesis_predictor,
)

NODE_NAME = 'motion_synth'
RELIABILITY = dict(zip(SEED_RELIABILITIES, (ReliabilityPolicy.BEST_EFFORT, ReliabilityPolicy.RELIABLE),
                       strict=True))
SOURCE_MESSAGES = {
    SOURCE_INPUT: 'seeding from real input',
    SOURCE_FEEDBACK: 'no fresh second of input: continuing from own output',
    SOURCE_STORED: "starting from the model's stored seed window",
    SOURCE_MATCHED: 'guard: predicting from the nearest real window of the label (after a switch or a drift)',
    SOURCE_REAL: 'guard: playing real motion of the label (the prediction drifted from it)',
}
THREAD_JOIN_TIMEOUT_S = 2.0
GIL_SWITCH_INTERVAL_S = 1e-4        # sys.setswitchinterval while active (see on_activate)
DDS_PROFILE = Path(__file__).with_name('fastdds_dynamic_memory.xml')
CONTROL_LOG_STEP = 0.005                          # control weights changing less than this log nothing
INFERENCE_WINDOW = 300                           # inference times kept for the diagnostics percentiles


class RateLimit:
    """Token bucket: ``rate`` messages/s, bursts of up to ``rate * burst_s`` (rate 0 = no limit)."""

    def __init__(self, rate: float, burst_s: float = 0.1, clock=time.monotonic):
        self.rate = float(rate)
        self.capacity = max(1.0, self.rate * burst_s)
        self.tokens = self.capacity
        self.clock = clock
        self._last = clock()

    def allow(self) -> bool:
        """Take a token: whether one more message may pass now."""
        if not self.rate:
            return True
        now = self.clock()
        self.tokens = min(self.capacity, self.tokens + (now - self._last) * self.rate)
        self._last = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


class _Held:
    """Context manager releasing an already acquired lock."""

    def __init__(self, lock):
        self._lock = lock

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._lock.release()


@dataclass
class _StreamOutputs:
    """One stream's publishers and its preallocated serialized frame messages."""

    pose: object
    joints: object
    trajectory: object
    markers: object
    pose_encoder: cdr.PoseArrayEncoder
    joints_encoder: cdr.JointStateEncoder
    trajectory_encoder: cdr.JointTrajectoryEncoder
    marker_namespace: str
    texts: deque                   # (first output frame index, marker text) of plans not yet playing
    text: str = ''


class MotionSynthNode(LifecycleNode):
    """Managed node ``motion_synth``: seeds + label in, synthesised skeleton motion out."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        for name, (default, descriptor) in PARAMETERS.items():
            self.declare_parameter(name, default, descriptor)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.settings: NodeSettings | None = None
        self.predictor = None
        self.synthesizer: Synthesizer | None = None
        self.playback: Playback | None = None
        self.dropped: dict[str, int] = {}            # reason -> count of bad messages dropped (all streams)
        self.stream_dropped: list[dict[str, int]] = []   # per stream: reason -> count
        self.frame_thread_realtime = False            # the frame thread runs SCHED_FIFO
        self.last_horizon = None
        self.inference_ms: deque[float] = deque(maxlen=INFERENCE_WINDOW)
        self._reset_counters()
        self._last_warning: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self._configured_entities = []                # publishers, subscriptions, timers of configure
        self._outputs: list[_StreamOutputs] = []
        self._limits: dict[tuple[int, str], RateLimit] = {}
        self._diagnostics = None
        self._fault_guard = None
        self.joint_names: list[str] = []
        self._joint_colors = []                       # marker colour per joint (set on configure)
        self._generate_lock = threading.Lock()        # one plan at a time
        self._frame_thread: threading.Thread | None = None
        self._generation_thread: threading.Thread | None = None
        self._stop = threading.Event()                # ends both threads
        self._wake = threading.Event()                # wakes the generation thread
        self._active = False
        self._start_ns = 0                            # clock time of frame 0 (= its stamp)
        self._last_source: dict[int, str] = {}
        self.autostart_failed = False
        if self.get_parameter('autostart').value:
            self.autostart_failed = not self._autostart()

    # -- lifecycle ------------------------------------------------------------------------------------
    def _autostart(self) -> bool:
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error('autostart: configure failed')
            return False
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error('autostart: activate failed')
            return False
        return True

    def on_configure(self, state: State) -> TransitionCallbackReturn:
        """Validate the parameters, load the model, build the synthesizer and create every topic."""
        try:
            settings = self._read_settings()
            settings.device = self._usable_device(settings.device)
            predictor = load_synthesis_predictor(settings.checkpoint, settings.device, settings.num_threads)
            if settings.traced_inference and hasattr(predictor, 'trace'):
                self._trace(predictor)
            horizon_frames = int(round(settings.horizon_s * predictor.fps))
            problem = horizon_problem(settings.horizon_s, predictor)
            if problem:
                raise MotionSynthError(f'invalid parameter: {problem}')
            default_label = settings.default_label or None       # None: walk, else the first label
            synthesizer = Synthesizer(predictor, num_streams=len(settings.streams),
                                      horizon_frames=horizon_frames, seed_timeout_s=settings.seed_timeout_s,
                                      default_label=default_label,
                                      max_abs_position_m=settings.max_abs_position_m,
                                      max_joint_speed_m_s=settings.max_joint_speed_m_s,
                                      blend_frames=int(round(settings.blend_s * predictor.fps)),
                                      max_blend_m=settings.max_blend_m,
                                      motion_matching=settings.motion_matching,
                                      match_on_switch=settings.match_on_switch,
                                      max_pose_distance_m=settings.max_pose_distance_m,
                                      speed_tolerance=settings.speed_tolerance,
                                      match_blend_frames=int(round(settings.match_blend_s * predictor.fps)),
                                      real_fallback=settings.real_fallback,
                                      random_seed=settings.random_seed if settings.random_seed >= 0 else None)
            label = self.get_parameter('label').value
            if label and label not in synthesizer.label_names:
                raise MotionSynthError(f'invalid parameter: unknown label {label!r}; valid labels: '
                                       f'{", ".join(synthesizer.label_names)}')
            if label:
                synthesizer.set_label(label)
        except Exception as error:  # noqa: BLE001 - a missing/corrupt model or bad settings: stay unconfigured
            self.get_logger().error(f'configure failed: {error}')
            return TransitionCallbackReturn.FAILURE
        self.settings, self.predictor, self.synthesizer = settings, predictor, synthesizer
        self.joint_names = ros_convert.joint_state_names(predictor.skeleton)
        self._joint_colors = ros_convert.joint_colors(predictor.skeleton)
        try:
            self._create_entities(settings)
        except Exception as error:  # noqa: BLE001 - e.g. an invalid topic name
            self.get_logger().error(f'configure failed: {error}')
            self._destroy_entities()
            self._free_model()
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info(
            f'configured: {getattr(predictor, "name", type(predictor).__name__)} model '
            f'({settings.checkpoint or "shipped default"}, {settings.device}), '
            f'{predictor.skeleton.num_joints} joints, labels {", ".join(predictor.label_names)}; label '
            f'{synthesizer.label()}, {settings.fps:g} fps, horizon {synthesizer.horizon_s:g} s, '
            f'{settings.planning} planning, {synthesizer.num_streams} stream(s); '
            f'motion-matching guards {"on" if synthesizer.guards_active else "off"}')
        if settings.motion_matching and not synthesizer.guards_active:
            self.get_logger().info('the model has no motion-matching database: the bare network is served '
                                   '(scripts/add_motion_db.py adds one to a checkpoint)')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        """Queue the first horizon and start the frame and generation threads."""
        settings = self.settings
        try:
            # no played history kept: re-plans pad young tracks with the synthesizer's own plans
            self.playback = Playback(self.synthesizer.fps, settings.fps)
            self._reset_counters()
            for outputs in self._outputs:
                outputs.texts.clear()
                outputs.text = ''
            self._last_source.clear()
            result = super().on_activate(state)      # enables the lifecycle publishers
            self._start_ns = self.get_clock().now().nanoseconds
            if self._start_ns:                       # else sim time before the first /clock: the frame thread
                self._generate_played()              # waits for the clock, then starts
            else:
                self.get_logger().info('use_sim_time: waiting for /clock')
        except Exception as error:  # noqa: BLE001 - any failure here must leave the node inactive
            self.get_logger().error(f'activate failed: {error}')
            self.playback = None
            super().on_deactivate(state)
            return TransitionCallbackReturn.FAILURE
        self._active = True
        # the frame thread waits at most 0.1 ms for the GIL held by another thread (default 5 ms); it
        # gives the GIL up in every publish call, so with 100 streams a 1 ms interval could add up to
        # 100 ms to a frame while the generation thread runs Python (docs/node.md, Many skeletons)
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_INTERVAL_S))
        self._start_threads()
        topics = ', '.join(outputs.pose.topic_name for outputs in self._outputs)
        self.get_logger().info(f'active: streaming {settings.fps:g} Hz on {topics}')
        return result

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        """Stop the frame and generation threads (the model and the topics stay)."""
        self._active = False
        self._stop_threads()
        if self.playback is not None:         # the diagnostics show the last activation's counts
            self.frames_published, self.underruns = self.playback.frames_out, self.playback.underruns
        self.playback = None
        self.get_logger().info('inactive' + (f' ({self.fault_reason})' if self.fault_reason else ''))
        return super().on_deactivate(state)

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        """Free the topics and the model."""
        self._destroy_entities()
        self._free_model()
        self._reset_counters()
        self.get_logger().info('cleaned up')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        """Free everything."""
        self._active = False
        self._stop_threads()
        self._destroy_entities()
        self._free_model()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: State) -> TransitionCallbackReturn:
        """Free everything and return to unconfigured."""
        self.on_shutdown(state)
        return TransitionCallbackReturn.SUCCESS

    def _reset_counters(self):
        """Zero the counts the diagnostics report (they cover one activation, kept while inactive)."""
        self.horizons = 0                     # plans generated (played + re-plans)
        self.replans = 0                      # receding-horizon re-plans
        self.frames_skipped = 0               # frames skipped because the frame thread ran late
        self.frames_published = self.underruns = 0          # of the last activation, while inactive
        self.inference_failures = 0           # consecutive failed inference calls
        self.fault_reason = ''                # why the node deactivated itself, if it did
        self.inference_ms.clear()

    def _free_model(self):
        with self._generate_lock:
            self.synthesizer = self.predictor = self.playback = self.settings = None

    def _trace(self, predictor):
        """Trace the predictor (same numbers, less CPU); eager PyTorch with a warning if that fails."""
        try:
            predictor.trace()
        except Exception as error:  # noqa: BLE001 - an untraceable model still serves, only slower
            predictor.traced = None
            self.get_logger().warning(f'traced_inference: tracing the model failed ({error!r}); running it '
                                      'in eager PyTorch')

    def lifecycle_state(self) -> str:
        """Return the current lifecycle state label (unconfigured, inactive, active, finalized)."""
        return self._state_machine.current_state[1]

    def _usable_device(self, device: str) -> str:
        """``device``, or cpu (with a warning) when it names an accelerator this machine lacks."""
        import torch

        if device.startswith('cuda') and not torch.cuda.is_available():
            self.get_logger().warning(f'device {device!r}: no CUDA GPU available; falling back to cpu')
            return 'cpu'
        if device == 'mps' and not (hasattr(torch.backends, 'mps') and torch.backends.mps.is_available()):
            self.get_logger().warning("device 'mps': not available; falling back to cpu")
            return 'cpu'
        return device

    # -- parameters -----------------------------------------------------------------------------------
    def _read_settings(self) -> NodeSettings:
        """Return the settings; MotionSynthError if any value (initial overrides included) is unusable."""
        current = [self.get_parameter(name) for name in PARAMETERS]
        checked = self._check_parameters(current)
        if not checked.successful:
            raise MotionSynthError(f'invalid parameter: {checked.reason}')
        value = {parameter.name: parameter.value for parameter in current}
        topics = {name: value[name] for name in TOPIC_PARAMETERS}
        fields = {name: value[name] for name in NodeSettings.__dataclass_fields__ if name != 'topics'}
        fields['streams'] = list(fields['streams'])
        return NodeSettings(topics=topics, **fields)

    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse values the node cannot use (ranges are checked by rclpy from the descriptors)."""
        labels = self.synthesizer.label_names if self.synthesizer is not None else None
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            problem = parameter_problem(name, value, labels, self.predictor)
            if problem:
                self.get_logger().warning(f'parameter {name} refused: {problem}')
                return SetParametersResult(successful=False, reason=problem)
        later = [parameter.name for parameter in parameters
                 if parameter.name in PARAMETERS and parameter.name not in RUN_TIME_PARAMETERS]
        if later and self.synthesizer is not None:        # configured: the value waits for a configure
            # logged: rclpy drops the reason of a successful result, so `ros2 param set` cannot show it
            self.get_logger().info(f'parameter {", ".join(later)}: read on configure; the '
                                   f'{self.lifecycle_state()} node keeps its current value until the next '
                                   'configure (deactivate, cleanup, configure, activate)')
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]):
        """Apply run-time parameters (the label); others take effect on the next configure."""
        for parameter in parameters:
            if parameter.name == 'label' and self.synthesizer is not None:
                label = parameter.value or self.synthesizer.default_label
                self.synthesizer.set_label(label)
                self.get_logger().info(f'label -> {label} (from the next horizon)')

    # -- entities -------------------------------------------------------------------------------------
    def _create_entities(self, settings: NodeSettings):
        """Lifecycle publishers (they publish only while active), raw subscriptions, diagnostics."""
        output_qos = QoSProfile(depth=settings.output_qos_depth, history=HistoryPolicy.KEEP_LAST,
                                reliability=ReliabilityPolicy.RELIABLE)
        seed_qos = QoSProfile(depth=settings.seed_qos_depth, history=HistoryPolicy.KEEP_LAST,
                              reliability=RELIABILITY[settings.seed_qos_reliability])
        control_qos = QoSProfile(depth=settings.control_qos_depth, history=HistoryPolicy.KEEP_LAST,
                                 reliability=ReliabilityPolicy.RELIABLE)
        self._outputs, self._configured_entities, self._limits = [], [], {}
        self.stream_dropped = [{} for _ in settings.streams]
        kinds = {'seed_pose_array_topic': (PoseArray, seed_qos),
                 'seed_joint_states_topic': (JointState, seed_qos),
                 'control_label_topic': (String, control_qos),
                 'control_vector_topic': (Float32MultiArray, control_qos)}
        num_joints = self.predictor.skeleton.num_joints
        for stream, name in enumerate(settings.streams):
            topic = partial(settings.topic, stream)
            # no QoS event handlers on outputs (a subscriber reports an incompatible QoS to its own user):
            # with many streams they would double the executor's wait set
            publisher = partial(self.create_lifecycle_publisher, qos_profile=output_qos,
                                event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
            outputs = _StreamOutputs(
                pose=publisher(PoseArray, topic('pose_array_topic')),
                joints=publisher(JointState, topic('joint_states_topic')),
                trajectory=publisher(JointTrajectory, topic('trajectory_topic')),
                markers=publisher(MarkerArray, topic('markers_topic')),
                pose_encoder=cdr.PoseArrayEncoder(num_joints, settings.frame_id),
                joints_encoder=cdr.JointStateEncoder(self.joint_names, settings.frame_id),
                trajectory_encoder=cdr.JointTrajectoryEncoder(self.joint_names, settings.frame_id,
                                                              self.synthesizer.fps),
                marker_namespace=f'{settings.marker_namespace}/{name}' if name else settings.marker_namespace,
                texts=deque())
            self._outputs.append(outputs)
            self._configured_entities += [outputs.pose, outputs.joints, outputs.trajectory, outputs.markers]
            for parameter, (kind, qos) in kinds.items():
                self._limits[stream, parameter] = RateLimit(settings.max_input_rate_hz)
                self._configured_entities.append(self.create_subscription(
                    kind, topic(parameter), self._guarded(partial(self._on_input, stream, parameter)), qos,
                    raw=True))
        if settings.diagnostics_period_s:
            self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
            self._configured_entities += [self._diagnostics, self.create_timer(
                settings.diagnostics_period_s, self._guarded(self._publish_diagnostics))]
        self._fault_guard = self.create_guard_condition(self._guarded(self._on_fault))
        self._configured_entities.append(self._fault_guard)

    def _destroy_entities(self):
        for entity in self._configured_entities:
            kind = type(entity).__name__
            if kind == 'Timer':
                entity.cancel()
                self.destroy_timer(entity)
            elif kind == 'Subscription':
                self.destroy_subscription(entity)
            elif kind == 'GuardCondition':
                self.destroy_guard_condition(entity)
            elif kind == 'LifecyclePublisher':
                self.destroy_lifecycle_publisher(entity)
            else:
                self.destroy_publisher(entity)
        self._configured_entities, self._outputs, self._diagnostics, self._fault_guard = [], [], None, None

    # -- threads --------------------------------------------------------------------------------------
    def _start_threads(self):
        self._stop, self._wake = threading.Event(), threading.Event()     # fresh: a thread left behind
        self._frame_thread = threading.Thread(target=self._guarded(self._frame_loop), daemon=True,
                                              name='motion_synth_frames')
        self._generation_thread = threading.Thread(target=self._guarded(self._generation_loop), daemon=True,
                                                   name='motion_synth_generation')
        self._frame_thread.start()
        self._generation_thread.start()

    def _stop_threads(self):
        """Stop both threads; never waits longer than THREAD_JOIN_TIMEOUT_S for each (a hung inference)."""
        self._stop.set()
        self._wake.set()
        for thread in (self._frame_thread, self._generation_thread):
            if thread is None or thread is threading.current_thread():
                continue
            thread.join(THREAD_JOIN_TIMEOUT_S)
            if thread.is_alive():
                self.get_logger().error(f'{thread.name} did not stop within {THREAD_JOIN_TIMEOUT_S:g} s '
                                        '(inference hung?); left behind, it publishes nothing more')
        self._frame_thread = self._generation_thread = None

    def _wait_until(self, deadline_ns: int) -> bool:
        """Sleep until the node's clock reaches ``deadline_ns``; False if stopped."""
        clock = self.get_clock()
        simulated = clock.clock_type == ClockType.ROS_TIME and clock.ros_time_is_active
        while not self._stop.is_set():
            remaining_s = (deadline_ns - clock.now().nanoseconds) * 1e-9
            if remaining_s <= 0:
                return True
            self._stop.wait(min(remaining_s, 0.005) if simulated else remaining_s)
        return False

    def _raise_frame_thread_priority(self, priority: int):
        """Make the calling (frame) thread SCHED_FIFO at ``priority``; a warning where not permitted."""
        if priority <= 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))   # 0: the calling thread
        except (PermissionError, OSError, AttributeError) as error:
            self._warn('priority', f'frame_thread_priority {priority}: real-time scheduling not permitted '
                                   f'({error.__class__.__name__}: needs CAP_SYS_NICE or an rtprio limit, '
                                   'ulimit -r); the frame thread runs at normal priority', level='warning')
            return
        self.frame_thread_realtime = True

    def _frame_loop(self):
        """Publish frame k at start + k / fps; over max_frame_lag_s late, skip the frames now past."""
        settings, playback = self.settings, self.playback
        self._raise_frame_thread_priority(settings.frame_thread_priority)
        period_ns = 1e9 / settings.fps
        publish = self._guarded(self._publish_frame)
        if not self._start_ns:                       # sim time, no /clock yet: start at the first one
            while not self._stop.is_set() and not self.get_clock().now().nanoseconds:
                self._stop.wait(0.01)
            self._start_ns = self.get_clock().now().nanoseconds
            self._generate_played()
        while self._wait_until(self._start_ns + int(round(playback.frame_index * period_ns))):
            now_ns = self.get_clock().now().nanoseconds
            late = int((now_ns - self._start_ns) // period_ns) - playback.frame_index
            if settings.max_frame_lag_s and late > settings.max_frame_lag_s * settings.fps:
                self._skip_frames(playback, late)
            publish(playback)
            if playback.remaining_s <= settings.generation_lead_s:
                self._wake.set()

    def _skip_frames(self, playback: Playback, late: int):
        playback.skip(late)
        self.frames_skipped += late
        self._warn('late', f'the frame timer ran {late / self.settings.fps * 1e3:.0f} ms late (CPU starved '
                           f'or process paused): skipped {late} frames to stay on time '
                           f'[{self.frames_skipped} skipped in all]')

    def _publish_frame(self, playback: Playback):
        """Publish the next frame on every output that has a subscriber (serialized, preallocated)."""
        index = playback.frame_index
        underruns = playback.underruns
        frames = playback.next_frame()
        if frames is None:
            return
        if playback.underruns != underruns:
            self._warn('underrun', 'no new horizon in time; holding the last frame')
        nanoseconds = self._stamp_ns(index)
        sec, nanosec = divmod(nanoseconds, 1_000_000_000)
        for frame, outputs in zip(frames, self._outputs, strict=True):
            if outputs.pose.get_subscription_count():
                outputs.pose.publish(outputs.pose_encoder.encode(sec, nanosec, frame))
            if outputs.joints.get_subscription_count():
                outputs.joints.publish(outputs.joints_encoder.encode(sec, nanosec, frame))
            while outputs.texts and outputs.texts[0][0] <= index:
                outputs.text = outputs.texts.popleft()[1]
            if outputs.markers.get_subscription_count():
                outputs.markers.publish(ros_convert.skeleton_markers(
                    frame, self.synthesizer.predictor.skeleton, Time(nanoseconds=nanoseconds).to_msg(),
                    self.settings.frame_id, outputs.marker_namespace, text=outputs.text,
                    colors=self._joint_colors))

    def _generation_loop(self):
        """Woken by new seeds (receding mode) or a low queue: re-plan or generate the next horizon."""
        settings, stop, wake = self.settings, self._stop, self._wake   # this activation's only
        min_replan_s = 0.5 / settings.fps            # at most two re-plans per output frame
        last_replan = -np.inf
        while not stop.is_set():
            wake.wait()
            wake.clear()
            if stop.is_set():
                return
            try:
                if settings.planning == 'receding' and self.synthesizer.streams_with_new_input():
                    wait = last_replan + min_replan_s - time.monotonic()
                    if wait > 0 and stop.wait(wait):
                        return
                    last_replan = time.monotonic()
                    self._replan()
                if self.playback.remaining_s <= settings.generation_lead_s:
                    self._generate_played()
                self.inference_failures = 0
            except Exception as error:  # noqa: BLE001 - a model failure must not stop the frame stream
                self.inference_failures += 1
                self._warn('inference', f'generating a horizon failed ({self.inference_failures} in a row): '
                                        f'{error!r}', level='error')
                if self.inference_failures >= settings.max_inference_failures:
                    self.fault_reason = (f'inference failed {self.inference_failures} times in a row, last: '
                                         f'{error!r}')
                    self._fault_guard.trigger()
                    return
                stop.wait(1.0 / settings.fps)  # no busy loop on a broken model
                wake.set()

    def _on_fault(self):
        """Executor thread: take the node out of active after repeated inference failures."""
        if self._active and self.fault_reason:
            self.get_logger().error(f'deactivating: {self.fault_reason}')
            self.trigger_deactivate()

    def _play_at(self, playback: Playback) -> float:
        """Monotonic time at which the next output frame is due (the synthesizer's clock)."""
        due_ns = self._start_ns + playback.frame_index * 1e9 / self.settings.fps
        return time.monotonic() + max(due_ns - self.get_clock().now().nanoseconds, 0.0) * 1e-9

    def _plan_lock(self):
        """Acquire the generation lock; RuntimeError instead of blocking behind an inference left hung."""
        if not self._generate_lock.acquire(timeout=THREAD_JOIN_TIMEOUT_S):
            raise RuntimeError(f'a previous inference has not returned for {THREAD_JOIN_TIMEOUT_S:g} s')
        return _Held(self._generate_lock)

    def _replan(self):
        """Receding horizon: re-plan the streams with new seeds; what plays blends into the new plan."""
        with self._plan_lock():
            synthesizer, playback, settings = self.synthesizer, self.playback, self.settings
            if synthesizer is None or playback is None or not playback.started:
                return        # sim time before the first /clock: the frame thread appends the first plan
            # a young track is padded with the synthesizer's own plans, not with what played: after a
            # jump in the input what played holds the blend across the jump, whose speed the model's
            # turn prior would carry on (measured: 17/20 1 m steps followed in 0.5 s instead of 20/20)
            horizon = synthesizer.replan(play_at=self._play_at(playback) if settings.latency_compensation
                                         else None)
            if horizon is None:
                return
            start = playback.replace(horizon.frames, horizon.streams,
                                     blend_frames=int(round(settings.replan_blend_s * synthesizer.fps)),
                                     max_blend_m=settings.max_blend_m)
            self.replans += 1
            self._published_plan(horizon, [start] * len(horizon.streams))

    def _generate_played(self):
        """Played horizon: the next horizon of every stream, appended after what is queued."""
        with self._plan_lock():
            synthesizer, playback, settings = self.synthesizer, self.playback, self.settings
            if synthesizer is None or playback is None:
                return
            play_at = (time.monotonic() + playback.remaining_s) if settings.latency_compensation else None
            horizon = synthesizer.next_horizon(play_at=play_at)
            starts = playback.append(horizon.frames)      # start indices taken under the playback lock
            self._published_plan(horizon, starts)

    def _published_plan(self, horizon, starts: list[int]):
        """Record a plan (log, marker texts); publish it as JointTrajectory stamped at its first frame."""
        synthesizer, settings = self.synthesizer, self.settings
        streams = horizon.streams or tuple(range(synthesizer.num_streams))
        self.horizons += 1
        self.last_horizon = horizon
        self.inference_ms.append(horizon.inference_s * 1e3)
        for row, (stream, start) in enumerate(zip(streams, starts, strict=True)):
            outputs = self._outputs[stream]
            if outputs.trajectory.get_subscription_count():
                sec, nanosec = divmod(self._stamp_ns(start), 1_000_000_000)
                encoder = outputs.trajectory_encoder
                outputs.trajectory.publish(encoder.encode(sec, nanosec, horizon.frames[row]))
        for row, (stream, start) in enumerate(zip(streams, starts, strict=True)):     # after: not urgent
            self._outputs[stream].texts.append((start, self._control_text(horizon, row)))
        for stream, source in zip(streams, horizon.sources, strict=True):     # re-plans too
            if self._last_source.get(stream) != source:
                prefix = f'{settings.streams[stream]}: ' if settings.streams[stream] else ''
                self.get_logger().info(prefix + SOURCE_MESSAGES.get(source, source))
                self._last_source[stream] = source

    def _stamp_ns(self, frame_index: int) -> int:
        """Stamp (ns) of output frame ``frame_index``: start + k / fps."""
        return self._start_ns + int(round(frame_index * 1e9 / self.settings.fps))

    def _control_text(self, horizon, row: int) -> str:
        if horizon.labels[row] is not None:
            return horizon.labels[row]
        weights = horizon.controls[row]
        order = np.argsort(weights)[::-1]
        names = self.synthesizer.label_names
        return ' + '.join(f'{names[i]} {weights[i]:.2f}' for i in order if weights[i] > 0)

    # -- inputs (serialized: limits first, then decoding) ----------------------------------------------
    def _on_input(self, stream: int, parameter: str, data: bytes):
        settings, synthesizer = self.settings, self.synthesizer
        if not self._active or synthesizer is None:
            return
        topic = settings.topic(stream, parameter)
        if not self._limits[stream, parameter].allow():
            self._drop(stream, 'rate_limit', f'{topic}: more than {settings.max_input_rate_hz:g} messages/s')
            return
        if len(data) > settings.max_input_bytes:
            self._drop(stream, 'too_large', f'{topic}: {len(data)} bytes (max_input_bytes '
                                            f'{settings.max_input_bytes})')
            return
        if parameter == 'seed_pose_array_topic':
            self._take_seed(stream, parameter, data, lambda: cdr.decode_pose_array(
                data, synthesizer.predictor.skeleton.num_joints))
        elif parameter == 'seed_joint_states_topic':
            self._take_seed(stream, parameter, data, lambda: cdr.decode_joint_state(
                data, synthesizer.predictor.skeleton))
        elif parameter == 'control_label_topic':
            self._on_control_label(stream, topic, deserialize_message(data, String))
        else:
            self._on_control_vector(stream, topic, deserialize_message(data, Float32MultiArray))

    def _take_seed(self, stream: int, parameter: str, data: bytes, decode):
        synthesizer, settings = self.synthesizer, self.settings
        topic = settings.topic(stream, parameter)
        try:
            (sec, nanosec, frame_id), positions = decode()
        except cdr.CdrError as error:
            self._drop(stream, 'malformed', f'{topic}: {error}')
            return
        except ValueError as error:
            reason = ('empty' if 'empty' in str(error) else
                      'joint_count' if parameter == 'seed_pose_array_topic' else 'joint_names')
            self._drop(stream, reason, f'{topic}: {error}')
            return
        if frame_id and frame_id != settings.frame_id:
            shown = frame_id if len(frame_id) <= 64 else frame_id[:64] + '...'
            self._drop(stream, 'frame_id', f'{topic}: seed in frame {shown!r}, expected '
                                           f'{settings.frame_id!r} (set frame_id or transform the seed)')
            return
        stamp = sec + nanosec * 1e-9 if (sec or nanosec) else self.get_clock().now().nanoseconds * 1e-9
        restarts = synthesizer.seed_restarts(stream)
        try:
            synthesizer.push_seed(positions, stamp, stream=stream)
        except InputRejected as error:
            self._drop(stream, error.reason, f'{topic}: {error}')
            return
        if settings.planning == 'receding':
            self._wake.set()                          # before the log line: it costs the re-plan ~1 ms
        if synthesizer.seed_restarts(stream) != restarts:
            self._warn('seed_restart', f'{topic}: a gap or a jump in the input: the seed starts afresh',
                       level='info')

    def _on_control_label(self, stream: int, topic: str, message: String):
        synthesizer, settings = self.synthesizer, self.settings
        label = message.data.strip()
        if label not in synthesizer.label_names:
            shown = label if len(label) <= 64 else label[:64] + '...'
            self._drop(stream, 'unknown_label', f'{topic}: unknown label {shown!r}; valid labels: '
                                                f'{", ".join(synthesizer.label_names)}')
            return
        if label == synthesizer.label(stream):
            return                            # no change (a repeated label costs nothing, logs nothing)
        if synthesizer.num_streams == 1:      # keep the label parameter in step
            self.set_parameters([Parameter('label', Parameter.Type.STRING, label)])
        else:
            synthesizer.set_label(label, stream=stream)
            self.get_logger().info(f'{settings.streams[stream]}: label -> {label} (from the next horizon)')

    def _on_control_vector(self, stream: int, topic: str, message: Float32MultiArray):
        synthesizer = self.synthesizer
        before = synthesizer.control(stream)
        try:
            synthesizer.set_control(np.asarray(message.data, dtype=np.float64), stream=stream)
        except InputRejected as error:
            self._drop(stream, error.reason, f'{topic}: {error}')
            return
        after, label = synthesizer.control(stream), synthesizer.label(stream)
        if np.abs(after - before).max() < CONTROL_LOG_STEP:
            return                            # a repeated (or barely changed) vector logs nothing
        if label is not None and synthesizer.num_streams == 1:
            self.set_parameters([Parameter('label', Parameter.Type.STRING, label)])    # in step, logs it
            return
        name = self.settings.streams[stream]
        order = [index for index in np.argsort(-after, kind='stable') if after[index] >= CONTROL_LOG_STEP]
        weights = ', '.join(f'{synthesizer.label_names[index]} {after[index]:.2f}' for index in order)
        self._warn(f'control_vector_{stream}',
                   f'{name + ": " if name else ""}control -> {weights} (from the next horizon; the guards '
                   'follow the heaviest label)', level='info')

    # -- diagnostics ----------------------------------------------------------------------------------
    def _publish_diagnostics(self):
        """One DiagnosticStatus per stream: frames, drops by reason, inference ms, seed freshness, mode."""
        synthesizer, settings, playback = self.synthesizer, self.settings, self.playback
        if synthesizer is None or self._diagnostics is None:
            return
        times = np.array(self.inference_ms) if self.inference_ms else np.array([np.nan])
        now = synthesizer.clock()
        statuses = []
        for stream, name in enumerate(settings.streams):
            age = synthesizer.input_age(stream, now)
            fresh = age is not None and age <= settings.seed_timeout_s
            if not self._active:
                mode = 'inactive'
            elif settings.planning == 'receding' and fresh:
                mode = 'receding'
            else:
                mode = 'played (input)' if synthesizer.seed_is_ready(stream, now) else 'played (own output)'
            dropped = self.stream_dropped[stream] if stream < len(self.stream_dropped) else {}
            level, message = DiagnosticStatus.OK, mode
            if self.fault_reason:
                level, message = DiagnosticStatus.ERROR, self.fault_reason
            elif self.inference_failures:
                level = DiagnosticStatus.ERROR
                message = f'inference failing ({self.inference_failures} in a row)'
            elif not self._active:
                level = DiagnosticStatus.WARN
            values = {
                'mode': mode,
                'frames_published': playback.frames_out if playback else self.frames_published,
                'frames_skipped': self.frames_skipped,
                'frame_thread_realtime': str(self.frame_thread_realtime).lower(),
                'underruns': playback.underruns if playback else self.underruns,
                'plans': self.horizons, 'replans': self.replans,
                'inference_ms_p50': f'{np.percentile(times, 50):.2f}',
                'inference_ms_p99': f'{np.percentile(times, 99):.2f}',
                'seed_age_s': 'none' if age is None else f'{age:.3f}',
                'seed_fresh': str(fresh).lower(),
                'dropped_total': sum(dropped.values()),
                **{f'dropped_{reason}': count for reason, count in sorted(dropped.items())},
            }
            statuses.append(DiagnosticStatus(
                level=level, name=f'{self.get_name()}: {name or "stream"}', message=message,
                hardware_id=self.get_fully_qualified_name(),
                values=[KeyValue(key=key, value=str(value)) for key, value in values.items()]))
        array = DiagnosticArray(status=statuses)
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)

    # -- warnings -------------------------------------------------------------------------------------
    def _drop(self, stream: int, reason: str, message: str):
        """Count a dropped message and warn, at most once per ``warning_throttle_s`` per reason."""
        self.dropped[reason] = self.dropped.get(reason, 0) + 1
        counts = self.stream_dropped[stream]
        counts[reason] = counts.get(reason, 0) + 1
        total = sum(self.dropped.values())
        self._warn(reason, f'dropped bad message ({reason}): {message} [{self.dropped[reason]} {reason}, '
                           f'{total} dropped in all]')

    def _warn(self, key: str, message: str, level: str = 'warning'):
        now = time.monotonic()
        throttle = self.settings.warning_throttle_s if self.settings else 2.0
        last = self._last_warning.get(key)
        if last is not None and now - last < throttle:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        suppressed = self._suppressed.pop(key, 0)
        suffix = f' ({suppressed} similar warnings suppressed)' if suppressed else ''
        self._last_warning[key] = now
        # one call site per severity: rclpy refuses a site whose severity changes between calls
        if level == 'info':
            self.get_logger().info(message + suffix)
        elif level == 'error':
            self.get_logger().error(message + suffix)
        else:
            self.get_logger().warning(message + suffix)

    def _guarded(self, callback):
        """Return ``callback`` unable to crash the node: an exception is logged (throttled), not raised."""
        def guarded(*args):
            try:
                callback(*args)
            except Exception as error:  # noqa: BLE001 - nothing a peer sends may stop the node
                name = getattr(callback, '__name__', None) or getattr(callback.func, '__name__', 'callback')
                self._warn(f'error:{name}', f'{name} failed: {error!r}', level='error')
        return guarded


def use_dynamic_dds_memory():
    """Have Fast DDS free every received sample (fastdds_dynamic_memory.xml) unless a profile file is set.

    Must run before rclpy.init. rmw_fastrtps otherwise keeps a buffer per
    history slot sized to the largest message ever received: 2 MB of hostile
    input grew the process by ~60 MB for good; with this, by ~6 MB.
    """
    if os.environ.get('FASTDDS_DEFAULT_PROFILES_FILE') or os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE'):
        return
    os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = str(DDS_PROFILE)
    os.environ.setdefault('RMW_FASTRTPS_USE_QOS_FROM_XML', '1')      # ROS QoS set in code still apply


def main(argv=None) -> int:
    """Run the node until SIGINT/SIGTERM or the shutdown transition; return 1 if autostart failed."""
    argv = list(argv if argv is not None else sys.argv)
    if help_requested(argv):
        print_help('motion_synth_node', __doc__.split('\n\n')[0], PARAMETERS,
                   'docs/node.md (topics, parameters, behaviour), config/motion_synth.yaml')
        return 0
    use_dynamic_dds_memory()
    stop = ShutdownSignal()    # Ctrl-C under ros2 launch arrives twice: one clean shutdown
    if not init_ros(argv, NODE_NAME):
        return 1
    node = None
    code = 0
    try:
        try:
            node = MotionSynthNode()
        except ParameterException as error:   # a start-up value rclpy refuses when declared (range, type)
            rclpy.logging.get_logger(NODE_NAME).error(
                f'invalid parameter: {error} (ranges and types: docs/node.md, Parameters)')
            return 1
        warn_unknown_parameters(node, 'docs/node.md, config/motion_synth.yaml')
        if node.autostart_failed:
            node.get_logger().error('exiting with code 1 (start with autostart:=false to keep the node up '
                                    'for lifecycle transitions)')
            code = 1
        else:
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            while rclpy.ok() and not stop.requested and node.lifecycle_state() != 'finalized':
                executor.spin_once(timeout_sec=0.1)
            executor.shutdown()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None and rclpy.ok() and node.lifecycle_state() != 'finalized':
            node.trigger_shutdown()
        if node is not None:
            node.get_logger().info('shutting down')
            wait_for_quiet_graph(node, timeout_s=EXIT_QUIET_WAIT_S)
        with bounded_teardown(NODE_NAME):         # Fast DDS can deadlock here for good (ros_teardown)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
