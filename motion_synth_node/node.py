"""The ``motion_synth`` lifecycle node: a thin ROS 2 adapter around the Synthesizer.

Subscribes seed skeletons (``seed/pose_array``, ``seed/joint_states``) and
controls (``control_label``, ``control_vector``); publishes one synthesised
frame every 1/fps (``synthesized/pose_array``, ``synthesized/joint_states``,
``synthesized/markers``) and each whole horizon (``synthesized/trajectory``).

Lifecycle: parameters are declared in ``__init__``; ``configure`` reads them
and loads the model; ``activate`` creates publishers, subscriptions and timers
and generates the first horizon from the model's stored seed window;
``deactivate`` frees them; ``cleanup`` frees the model. With ``autostart``
(default) the node configures and activates itself.

Threads: ROS callbacks (the frame timer, inputs, services) run on one
SingleThreadedExecutor and are all short: the frame timer only samples the
queue and publishes. Inference runs on a generation thread of its own, which
makes the next horizon once the queued motion drops below
``generation_lead_s``, so it never blocks the frame timer. (rclpy's
MultiThreadedExecutor re-queues waiting callbacks in a busy loop that can
starve its own workers of the GIL for up to 2 s under bursts of input.)
Output stamps are ``start + k / fps``. When the frame timer falls more than
``max_frame_lag_s`` behind the clock (a starved CPU, a paused process), the
frames whose time has passed are skipped (k jumps, with a warning), so the
output stays on time instead of lagging for good.
"""
from __future__ import annotations

import re
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from functools import partial

import numpy as np
import rclpy
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import State, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from motion_synth_node import ros_convert
from motion_synth_node.errors import MotionSynthError
from motion_synth_node.shutdown_signal import ShutdownSignal
from motion_synth_node.synthesizer import (
    SOURCE_FEEDBACK,
    SOURCE_INPUT,
    SOURCE_STORED,
    InputRejected,
    Playback,
    Synthesizer,
    load_synthesis_predictor,
)

NODE_NAME = 'motion_synth'
TOPIC_PARAMETERS = {
    'seed_pose_array_topic': 'seed/pose_array',
    'seed_joint_states_topic': 'seed/joint_states',
    'control_label_topic': 'control_label',
    'control_vector_topic': 'control_vector',
    'pose_array_topic': 'synthesized/pose_array',
    'joint_states_topic': 'synthesized/joint_states',
    'trajectory_topic': 'synthesized/trajectory',
    'markers_topic': 'synthesized/markers',
}
RELIABILITY = {'best_effort': ReliabilityPolicy.BEST_EFFORT, 'reliable': ReliabilityPolicy.RELIABLE}
SOURCE_MESSAGES = {
    SOURCE_INPUT: 'seeding from real input',
    SOURCE_FEEDBACK: 'no fresh second of input: continuing from own output',
    SOURCE_STORED: "starting from the model's stored seed window",
}
DEVICE_PATTERN = re.compile(r'^(cpu|cuda(:\d+)?|mps)$')


def _descriptor(description: str, *, low=None, high=None, step=None, read_only=False, constraints=''):
    """Return a ParameterDescriptor with an optional integer or floating-point range."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                     additional_constraints=constraints)
    if isinstance(low, int) and isinstance(high, int):
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=step or 1)]
    elif low is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high),
                                                              step=float(step or 0.0))]
    return descriptor


# name -> (default, descriptor); every one of them is also in config/motion_synth.yaml.
PARAMETERS = {
    'autostart': (True, _descriptor('configure and activate on start-up', read_only=True)),
    'checkpoint': ('', _descriptor('model checkpoint (.safetensors); empty = the shipped default model; '
                                   "'zero_velocity' = the baseline on the pybullet clips",
                                   constraints='read on configure')),
    'device': ('cpu', _descriptor('torch device for inference', constraints='cpu, cuda, cuda:N or mps; '
                                  'read on configure')),
    'num_threads': (1, _descriptor('torch CPU threads for inference (0 = torch default)', low=0, high=256,
                                   constraints='read on configure')),
    'random_seed': (-1, _descriptor("seed of the model's noise (GAN), for reproducible output; -1 = random",
                                    low=-1, high=2**31 - 1, constraints='read on configure')),
    'fps': (30.0, _descriptor('output frame rate (Hz); frames are interpolated if it differs from the '
                              "model's", low=1.0, high=240.0, constraints='read on configure')),
    'horizon_s': (1.0, _descriptor('seconds of each prediction played before the next one is generated; '
                                   "at most the model's horizon", low=0.05, high=10.0,
                                   constraints='read on configure')),
    'generation_lead_s': (0.25, _descriptor('generate the next horizon when this much queued motion is '
                                            'left (latency vs. safety margin)', low=0.0, high=10.0,
                                            constraints='read on configure')),
    'max_frame_lag_s': (0.1, _descriptor('when the frame timer falls further behind the clock than this '
                                         '(starved CPU), the frames whose time has passed are skipped so the '
                                         'output stays on time (0 = never skip: the output lags)',
                                         low=0.0, high=10.0, constraints='read on configure')),
    'frame_id': ('world', _descriptor('frame of the output and of accepted seeds (seeds with an empty '
                                      'frame_id are taken as this frame)', constraints='read on configure')),
    'default_label': ('', _descriptor("label on start-up; empty = walk if the model has it, else the model's "
                                      'first label with a stored seed window',
                                      constraints='read on configure')),
    'label': ('', _descriptor('current action label, changeable at run time (empty = default_label); '
                              'takes effect at the next horizon')),
    'blend_s': (0.3, _descriptor('a horizon seeded from real input that does not start where the output '
                                 'is eases in over this long (0 = off)', low=0.0, high=10.0,
                                 constraints='read on configure')),
    'max_blend_m': (2.0, _descriptor('a larger mismatch (any joint) is a real jump and is not blended',
                                     low=0.0, high=1000.0, constraints='read on configure')),
    'motion_matching': (True, _descriptor(
        "run-time guards on the model's motion-matching database (real frames per label): after a label "
        'switch, and when the own roll-out drifts from real motion, seed from the nearest real window of '
        'the label; false = the bare network', constraints='read on configure')),
    'match_on_switch': (True, _descriptor('guard: after a label switch, seed from the nearest real window of '
                                          'the new label', constraints='read on configure')),
    'max_pose_distance_m': (0.06, _descriptor(
        'guard: a horizon whose median nearest-pose distance to real poses of the label exceeds this has '
        'drifted and is re-anchored (0 = never by pose)', low=0.0, high=10.0,
        constraints='read on configure')),
    'speed_tolerance': (0.25, _descriptor(
        "guard: a horizon whose limb speed is off the label's mean real limb speed by more than this "
        'fraction has drifted (0 = never by speed)', low=0.0, high=100.0, constraints='read on configure')),
    'match_blend_s': (0.5, _descriptor('a horizon re-anchored on real motion eases in over this long',
                                       low=0.0, high=10.0, constraints='read on configure')),
    'real_fallback': (True, _descriptor(
        'guard: where the prediction from a matched real window drifts too, play its real continuation',
        constraints='read on configure')),
    'latency_compensation': (True, _descriptor(
        'skip the predicted past: a horizon seeded from input starts at the moment it is shown (needs '
        "horizon_s below the model's horizon, e.g. 0.5)", constraints='read on configure')),
    'seed_timeout_s': (0.5, _descriptor('real input older than this is stale; the node then continues '
                                        'from its own output', low=0.01, high=60.0,
                                        constraints='read on configure')),
    'max_abs_position_m': (100.0, _descriptor('seed coordinates beyond this are rejected', low=0.1,
                                              high=1.0e6, constraints='read on configure')),
    'max_joint_speed_m_s': (20.0, _descriptor('a seed whose joints moved faster than this since the previous '
                                              'one starts a new seed track (tracker reset, new person)',
                                              low=0.1, high=1.0e4, constraints='read on configure')),
    'seed_qos_depth': (1, _descriptor('queue depth of the seed subscriptions', low=1, high=1000)),
    'seed_qos_reliability': ('best_effort', _descriptor('seed subscription reliability (best_effort also '
                                                        'accepts reliable publishers)',
                                                        constraints='best_effort or reliable')),
    'control_qos_depth': (10, _descriptor('queue depth of the control subscriptions (reliable)', low=1,
                                          high=1000)),
    'output_qos_depth': (10, _descriptor('queue depth of the output publishers (reliable)', low=1,
                                         high=1000)),
    'streams': ([''], _descriptor("skeleton streams served by one batched model call; [''] = one stream on "
                                  'the plain topic names, [a, b] = topics under a/ and b/',
                                  constraints='read on configure; names are topic tokens')),
    'marker_namespace': ('motion_synth', _descriptor('MarkerArray namespace (per stream: '
                                                     '<namespace>/<stream>)')),
    'warning_throttle_s': (2.0, _descriptor('at most one warning per kind of bad message per this many '
                                            'seconds', low=0.0, high=3600.0)),
    **{name: (topic, _descriptor(f'topic name (relative names follow the namespace); default {topic}',
                                 constraints='read on activate'))
       for name, topic in TOPIC_PARAMETERS.items()},
}


STREAM_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')


def _streams_problem(streams: list) -> str | None:
    """Return why a ``streams`` value is unusable, or None."""
    if streams == ['']:
        return None
    if not streams:
        return "streams must not be empty (use [''] for one stream)"
    if len(set(streams)) != len(streams):
        return f'stream names must be unique: {streams}'
    bad = [name for name in streams if not STREAM_NAME.match(name)]
    if bad:
        return f'stream names must be topic tokens (letter, then letters, digits, _): {bad}'
    return None


@dataclass
class NodeSettings:
    """Parameter values read on configure."""

    checkpoint: str
    device: str
    num_threads: int
    random_seed: int
    fps: float
    horizon_s: float
    generation_lead_s: float
    max_frame_lag_s: float
    frame_id: str
    default_label: str
    blend_s: float
    motion_matching: bool
    match_on_switch: bool
    max_pose_distance_m: float
    speed_tolerance: float
    match_blend_s: float
    real_fallback: bool
    latency_compensation: bool
    max_blend_m: float
    seed_timeout_s: float
    max_abs_position_m: float
    max_joint_speed_m_s: float
    seed_qos_depth: int
    seed_qos_reliability: str
    control_qos_depth: int
    output_qos_depth: int
    marker_namespace: str
    warning_throttle_s: float
    streams: list
    topics: dict

    def topic(self, stream: int, parameter: str) -> str:
        """Return the topic of ``parameter`` for stream ``stream`` (prefixed by its name, if any)."""
        name = self.streams[stream]
        return f'{name}/{self.topics[parameter]}' if name else self.topics[parameter]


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
        self.dropped: dict[str, int] = {}            # reason -> count of bad messages dropped
        self.horizons = 0                             # horizons generated since activation
        self.frame_index = 0                          # stamp-grid index of the next output frame
        self.frames_skipped = 0                       # frames skipped because the timer ran late
        self.last_horizon = None
        self._texts = deque()                         # (first output frame, marker text per stream)
        self._text: tuple[str, ...] = ()
        self._last_warning: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self._active_entities = []                    # publishers, subscriptions, timers while active
        self._outputs: list[dict] = []                # per stream: role -> publisher
        self.joint_names: list[str] = []
        self._joint_colors = []                       # marker colour per joint (set on configure)
        self._marker_namespaces: list[str] = []       # marker namespace per stream (set on configure)
        self._generate_lock = threading.Lock()        # one horizon at a time; no teardown mid-horizon
        self._publish_lock = threading.Lock()         # no teardown mid-frame
        self._generation_thread: threading.Thread | None = None
        self._stop_generation = threading.Event()
        self._active = False
        self._start_ns = 0
        self._first_frame_ns = None                   # clock time of frame 0, the reference for lateness
        self._last_source = None
        self.autostart_failed = False
        if self.get_parameter('autostart').value:
            self.autostart_failed = not self._autostart()

    # -- lifecycle ------------------------------------------------------------------------------------
    def _autostart(self) -> bool:
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error('autostart: configure failed; the node stays unconfigured')
            return False
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error('autostart: activate failed; the node stays inactive')
            return False
        return True

    def on_configure(self, state: State) -> TransitionCallbackReturn:
        """Read the parameters, load the model and build the synthesizer."""
        try:
            settings = self._read_settings()
            problem = _streams_problem(settings.streams)
            if problem:
                raise MotionSynthError(problem)
            predictor = load_synthesis_predictor(settings.checkpoint, settings.device, settings.num_threads)
            horizon_frames = int(round(settings.horizon_s * predictor.fps))
            if not 1 <= horizon_frames <= predictor.future_frames:
                raise MotionSynthError(f'horizon_s {settings.horizon_s} is beyond the model horizon of '
                                       f'{predictor.future_frames / predictor.fps:g} s')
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
            if label:
                synthesizer.set_label(label)
        except (MotionSynthError, ValueError, OSError, RuntimeError) as error:
            self.get_logger().error(f'configure failed: {error}')
            return TransitionCallbackReturn.FAILURE
        self.settings, self.predictor, self.synthesizer = settings, predictor, synthesizer
        self.joint_names = ros_convert.joint_state_names(predictor.skeleton)
        self._joint_colors = ros_convert.joint_colors(predictor.skeleton)
        namespace = settings.marker_namespace
        self._marker_namespaces = [f'{namespace}/{name}' if name else namespace for name in settings.streams]
        self.get_logger().info(
            f'configured: {getattr(predictor, "name", type(predictor).__name__)} model '
            f'({settings.checkpoint or "shipped default"}), {predictor.skeleton.num_joints} joints, '
            f'labels {", ".join(predictor.label_names)}; label {synthesizer.label()}, '
            f'{settings.fps:g} fps, horizon {synthesizer.horizon_s:g} s, {synthesizer.num_streams} '
            f'stream(s); motion-matching guards {"on" if synthesizer.guards_active else "off"}')
        if settings.motion_matching and not synthesizer.guards_active:
            self.get_logger().info('the model has no motion-matching database: the bare network is served '
                                   '(scripts/add_motion_db.py adds one to a checkpoint)')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        """Create publishers, subscriptions and timers; queue the first horizon."""
        settings = self.settings
        try:
            self.playback = Playback(self.synthesizer.fps, settings.fps)
            self.horizons = self.frame_index = self.frames_skipped = 0
            self._texts.clear()
            self._text = ('',) * self.synthesizer.num_streams
            self._last_source = None
            self._start_ns = self.get_clock().now().nanoseconds
            self._first_frame_ns = None
            self._create_entities(settings)
            self._generate()
        except Exception as error:  # noqa: BLE001 - any failure here must leave the node inactive
            self.get_logger().error(f'activate failed: {error}')
            self._destroy_entities()
            return TransitionCallbackReturn.FAILURE
        self._active = True
        self._start_generation_thread()
        topics = ', '.join(outputs['pose'].topic_name for outputs in self._outputs)
        self.get_logger().info(f'active: streaming {settings.fps:g} Hz on {topics}')
        return super().on_activate(state)

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        """Stop the timer and the generation thread; free publishers, subscriptions (the model stays)."""
        self._active = False
        self._stop_generation_thread()
        self._destroy_entities()
        self.playback = None
        self.get_logger().info('inactive')
        return super().on_deactivate(state)

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        """Free the model."""
        self._free_model()
        self.get_logger().info('cleaned up')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        """Free everything."""
        self._active = False
        self._stop_generation_thread()
        self._destroy_entities()
        self._free_model()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: State) -> TransitionCallbackReturn:
        """Free everything and return to unconfigured."""
        self.on_shutdown(state)
        return TransitionCallbackReturn.SUCCESS

    def _free_model(self):
        with self._generate_lock:
            self.synthesizer = self.predictor = self.playback = self.settings = None

    def lifecycle_state(self) -> str:
        """Return the current lifecycle state label (unconfigured, inactive, active, finalized)."""
        return self._state_machine.current_state[1]

    # -- parameters -----------------------------------------------------------------------------------
    def _read_settings(self) -> NodeSettings:
        value = {name: self.get_parameter(name).value for name in PARAMETERS}
        topics = {name: value[name] for name in TOPIC_PARAMETERS}
        fields = {name: value[name] for name in NodeSettings.__dataclass_fields__ if name != 'topics'}
        fields['streams'] = list(fields['streams'])
        return NodeSettings(topics=topics, **fields)

    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse values the node cannot use (ranges are checked by rclpy from the descriptors)."""
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            problem = None
            if name in TOPIC_PARAMETERS and not value:
                problem = 'topic names must not be empty'
            elif name == 'device' and not DEVICE_PATTERN.match(str(value)):
                problem = f'device {value!r} is not cpu, cuda, cuda:N or mps'
            elif name == 'seed_qos_reliability' and value not in RELIABILITY:
                problem = f'seed_qos_reliability {value!r} is not best_effort or reliable'
            elif name == 'frame_id' and not value:
                problem = 'frame_id must not be empty'
            elif name == 'streams':
                problem = _streams_problem(list(value) if value is not None else [])
            elif name == 'label' and value and self.synthesizer is not None \
                    and value not in self.synthesizer.label_names:
                problem = (f'unknown label {value!r}; valid labels: '
                           f'{", ".join(self.synthesizer.label_names)}')
            if problem:
                self.get_logger().warning(f'parameter {name} refused: {problem}')
                return SetParametersResult(successful=False, reason=problem)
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
        output_qos = QoSProfile(depth=settings.output_qos_depth, history=HistoryPolicy.KEEP_LAST,
                                reliability=ReliabilityPolicy.RELIABLE)
        seed_qos = QoSProfile(depth=settings.seed_qos_depth, history=HistoryPolicy.KEEP_LAST,
                              reliability=RELIABILITY[settings.seed_qos_reliability])
        control_qos = QoSProfile(depth=settings.control_qos_depth, history=HistoryPolicy.KEEP_LAST,
                                 reliability=ReliabilityPolicy.RELIABLE)
        self._outputs, self._active_entities = [], []
        for stream in range(len(settings.streams)):
            topic = partial(settings.topic, stream)
            outputs = {
                'pose': self.create_publisher(PoseArray, topic('pose_array_topic'), output_qos),
                'joints': self.create_publisher(JointState, topic('joint_states_topic'), output_qos),
                'trajectory': self.create_publisher(JointTrajectory, topic('trajectory_topic'), output_qos),
                'markers': self.create_publisher(MarkerArray, topic('markers_topic'), output_qos),
            }
            self._outputs.append(outputs)
            self._active_entities += [
                *outputs.values(),
                self.create_subscription(PoseArray, topic('seed_pose_array_topic'),
                                         self._guarded(partial(self._on_seed_pose_array, stream)), seed_qos),
                self.create_subscription(JointState, topic('seed_joint_states_topic'),
                                         self._guarded(partial(self._on_seed_joint_state, stream)), seed_qos),
                self.create_subscription(String, topic('control_label_topic'),
                                         self._guarded(partial(self._on_control_label, stream)), control_qos),
                self.create_subscription(Float32MultiArray, topic('control_vector_topic'),
                                         self._guarded(partial(self._on_control_vector, stream)),
                                         control_qos),
            ]
        frame_timer = self.create_timer(1.0 / settings.fps, self._guarded(self._on_frame_timer))
        self._active_entities.append(frame_timer)

    def _destroy_entities(self):
        with self._generate_lock, self._publish_lock:
            for entity in self._active_entities:
                kind = type(entity).__name__
                if kind == 'Timer':
                    entity.cancel()
                    self.destroy_timer(entity)
                elif kind == 'Subscription':
                    self.destroy_subscription(entity)
                else:
                    self.destroy_publisher(entity)
            self._active_entities, self._outputs = [], []

    # -- generation thread and frame timer -------------------------------------------------------------
    def _start_generation_thread(self):
        self._stop_generation.clear()
        self._generation_thread = threading.Thread(target=self._generation_loop, daemon=True,
                                                   name='motion_synth_generation')
        self._generation_thread.start()

    def _stop_generation_thread(self):
        thread, self._generation_thread = self._generation_thread, None
        if thread is not None:
            self._stop_generation.set()
            thread.join()

    def _generation_loop(self):
        """Every 1/fps: generate the next horizon once the queued motion is down to ``generation_lead_s``."""
        period = 1.0 / self.settings.fps
        while not self._stop_generation.wait(period):
            playback, settings = self.playback, self.settings
            if not self._active or playback is None or playback.remaining_s > settings.generation_lead_s:
                continue
            try:
                self._generate()
            except Exception as error:  # noqa: BLE001 - a model failure must not stop the frame stream
                self._warn('inference', f'generating a horizon failed: {error!r}; holding the last frame',
                           level='error')

    def _generate(self):
        with self._generate_lock:
            synthesizer, playback, settings = self.synthesizer, self.playback, self.settings
            if synthesizer is None or playback is None:
                return
            remaining_s = playback.remaining_s
            play_at = time.monotonic() + remaining_s if settings.latency_compensation else None
            horizon = synthesizer.next_horizon(play_at=play_at)
            start_frame = self.frame_index + int(round(remaining_s * settings.fps))
            playback.append(horizon.frames)
            self.horizons += 1
            self.last_horizon = horizon
            self._texts.append((start_frame, tuple(self._control_text(horizon, stream)
                                                   for stream in range(synthesizer.num_streams))))
            if horizon.sources != self._last_source:
                for stream, source in enumerate(horizon.sources):
                    if self._last_source is None or self._last_source[stream] != source:
                        prefix = f'{settings.streams[stream]}: ' if settings.streams[stream] else ''
                        self.get_logger().info(prefix + SOURCE_MESSAGES.get(source, source))
                self._last_source = horizon.sources
            stamp = self._stamp(start_frame)
            for stream, outputs in enumerate(self._outputs):
                outputs['trajectory'].publish(ros_convert.horizon_to_trajectory(
                    horizon.frames[stream], self.joint_names, synthesizer.fps, stamp, settings.frame_id))

    def _on_frame_timer(self):
        """Publish the next frame with stamp start + k / fps (only on outputs that have subscribers)."""
        playback, synthesizer = self.playback, self.synthesizer
        if not self._active or playback is None or synthesizer is None:
            return
        self._skip_late_frames(playback)
        underruns = playback.underruns
        frames = playback.next_frame()
        if frames is None:
            return
        if playback.underruns != underruns:
            self._warn('underrun', 'no new horizon in time; holding the last frame')
        stamp = self._stamp(self.frame_index)
        while self._texts and self._texts[0][0] <= self.frame_index:
            self._text = self._texts.popleft()[1]
        with self._publish_lock:
            if not self._outputs:          # deactivated meanwhile
                return
            for stream, (frame, outputs) in enumerate(zip(frames, self._outputs, strict=True)):
                for publisher, message in self._frame_messages(stream, frame, outputs, stamp):
                    publisher.publish(message)
            self.frame_index += 1

    def _skip_late_frames(self, playback: Playback):
        """Skip the frames whose time has passed when the timer is over ``max_frame_lag_s`` late.

        Lateness is measured from the first frame's publication (not from
        activation, which may take a while before the timer first runs).
        """
        settings = self.settings
        now_ns = self.get_clock().now().nanoseconds
        if self._first_frame_ns is None:
            self._first_frame_ns = now_ns
            if not self._start_ns:          # activated before any clock (use_sim_time, no /clock yet)
                self._start_ns = now_ns
        if not settings.max_frame_lag_s:
            return
        late = round((now_ns - self._first_frame_ns) * settings.fps / 1e9) - self.frame_index   # 0 on time
        if late <= settings.max_frame_lag_s * settings.fps:
            return
        playback.skip(late)
        self.frame_index += late
        self.frames_skipped += late
        self._warn('late', f'the frame timer ran {late / settings.fps * 1e3:.0f} ms late (CPU starved or '
                           f'process paused): skipped {late} frames to stay on time '
                           f'[{self.frames_skipped} skipped in all]')

    def _frame_messages(self, stream: int, frame: np.ndarray, outputs: dict, stamp):
        """Yield (publisher, message) for the outputs of ``stream`` that someone listens to."""
        settings = self.settings
        if outputs['pose'].get_subscription_count():
            yield outputs['pose'], ros_convert.positions_to_pose_array(frame, stamp, settings.frame_id)
        if outputs['joints'].get_subscription_count():
            yield outputs['joints'], ros_convert.positions_to_joint_state(frame, self.joint_names, stamp,
                                                                          settings.frame_id)
        if outputs['markers'].get_subscription_count():
            yield outputs['markers'], ros_convert.skeleton_markers(
                frame, self.synthesizer.predictor.skeleton, stamp, settings.frame_id,
                self._marker_namespaces[stream], text=self._text[stream], colors=self._joint_colors)

    def _stamp(self, frame_index: int):
        return Time(nanoseconds=self._start_ns + int(round(frame_index * 1e9 / self.settings.fps))).to_msg()

    def _control_text(self, horizon, stream: int) -> str:
        if horizon.labels[stream] is not None:
            return horizon.labels[stream]
        weights = horizon.controls[stream]
        order = np.argsort(weights)[::-1]
        names = self.synthesizer.label_names
        return ' + '.join(f'{names[i]} {weights[i]:.2f}' for i in order if weights[i] > 0)

    # -- inputs ---------------------------------------------------------------------------------------
    def _on_seed_pose_array(self, stream: int, message: PoseArray):
        self._take_seed(stream, 'seed_pose_array_topic', message.header,
                        lambda: ros_convert.pose_array_to_positions(
                            message, self.synthesizer.predictor.skeleton.num_joints))

    def _on_seed_joint_state(self, stream: int, message: JointState):
        self._take_seed(stream, 'seed_joint_states_topic', message.header,
                        lambda: ros_convert.joint_state_to_positions(
                            message, self.synthesizer.predictor.skeleton))

    def _take_seed(self, stream: int, topic_parameter: str, header, convert):
        synthesizer, settings = self.synthesizer, self.settings
        if synthesizer is None:
            return
        topic = settings.topic(stream, topic_parameter)
        if header.frame_id and header.frame_id != settings.frame_id:
            self._drop('frame_id', f'{topic}: seed in frame {header.frame_id!r}, expected '
                                   f'{settings.frame_id!r} (set frame_id or transform the seed)')
            return
        try:
            positions = convert()
        except ValueError as error:
            reason = ('empty' if 'empty' in str(error) else
                      'joint_count' if topic_parameter == 'seed_pose_array_topic' else 'joint_names')
            self._drop(reason, f'{topic}: {error}')
            return
        if ros_convert.stamp_is_set(header.stamp):
            stamp = ros_convert.time_to_seconds(header.stamp)
        else:
            stamp = self.get_clock().now().nanoseconds * 1e-9
        restarts = synthesizer.seed_restarts(stream)
        try:
            synthesizer.push_seed(positions, stamp, stream=stream)
        except InputRejected as error:
            self._drop(error.reason, f'{topic}: {error}')
            return
        if synthesizer.seed_restarts(stream) != restarts:
            self._warn('seed_restart', f'{topic}: a gap or a jump in the input: the seed starts afresh',
                       level='info')

    def _on_control_label(self, stream: int, message: String):
        synthesizer, settings = self.synthesizer, self.settings
        if synthesizer is None:
            return
        label = message.data.strip()
        topic = settings.topic(stream, 'control_label_topic')
        if label not in synthesizer.label_names:
            self._drop('unknown_label', f'{topic}: unknown label {label!r}; valid labels: '
                                        f'{", ".join(synthesizer.label_names)}')
            return
        if synthesizer.num_streams == 1:      # keep the label parameter in step
            self.set_parameters([Parameter('label', Parameter.Type.STRING, label)])
        else:
            synthesizer.set_label(label, stream=stream)
            self.get_logger().info(f'{settings.streams[stream]}: label -> {label} (from the next horizon)')

    def _on_control_vector(self, stream: int, message: Float32MultiArray):
        synthesizer = self.synthesizer
        if synthesizer is None:
            return
        try:
            synthesizer.set_control(np.asarray(message.data, dtype=np.float64), stream=stream)
        except InputRejected as error:
            self._drop(error.reason, f'{self.settings.topic(stream, "control_vector_topic")}: {error}')

    # -- warnings -------------------------------------------------------------------------------------
    def _drop(self, reason: str, message: str):
        """Count a dropped message and warn, at most once per ``warning_throttle_s`` per reason."""
        self.dropped[reason] = self.dropped.get(reason, 0) + 1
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


def main(argv=None) -> int:
    """Run the node until SIGINT/SIGTERM or the shutdown transition; return 1 if autostart failed."""
    stop = ShutdownSignal()    # Ctrl-C under ros2 launch arrives twice: one clean shutdown
    rclpy.init(args=argv if argv is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    try:
        node = MotionSynthNode()
        if node.autostart_failed:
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
        if node is not None:
            if rclpy.ok() and node.lifecycle_state() != 'finalized':
                node.trigger_shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
