"""The ``motion_synth`` node's parameters: names, defaults and descriptors, their checks, the values read.

Every parameter is declared from :data:`PARAMETERS` and set in ``config/motion_synth.yaml``
(docs/node.md documents each one); :func:`parameter_problem` refuses values the node cannot use
beyond the descriptors' ranges (which rclpy checks); :class:`NodeSettings` holds what ``configure``
read.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from motion_synth_node.ros_startup import parameter_descriptor as _descriptor
from motion_synth_node.synthesizer import BLEND_S, GENERATION_LEAD_S, MATCH_BLEND_S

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
PLANNING_MODES = ('receding', 'played')
SEED_RELIABILITIES = ('best_effort', 'reliable')
DEVICE_PATTERN = re.compile(r'^(cpu|cuda(:\d+)?|mps)$')


# name -> (default, descriptor); every one of them is also in config/motion_synth.yaml.
PARAMETERS = {
    'autostart': (True, _descriptor('configure and activate on start-up', read_only=True)),
    'checkpoint': ('', _descriptor('model checkpoint (.safetensors); empty = the shipped default model; '
                                   "'zero_velocity' = the baseline on the pybullet clips",
                                   constraints='read on configure')),
    'device': ('cpu', _descriptor('torch device for inference (cuda without a GPU falls back to cpu with a '
                                  'warning)', constraints='cpu, cuda, cuda:N or mps; read on configure')),
    'num_threads': (1, _descriptor('torch CPU threads for inference (0 = torch default)', low=0, high=256,
                                   constraints='read on configure')),
    'traced_inference': (True, _descriptor(
        'run the network as a frozen TorchScript trace: the same numbers in about half the CPU time per '
        'horizon; false = eager PyTorch', constraints='read on configure')),
    'random_seed': (-1, _descriptor("seed of the model's noise (GAN, one generator per stream), for "
                                    'reproducible output; -1 = random',
                                    low=-1, high=2**31 - 1, constraints='read on configure')),
    'fps': (30.0, _descriptor('output frame rate (Hz); frames are interpolated if it differs from the '
                              "model's", low=1.0, high=240.0, constraints='read on configure')),
    'planning': ('receding', _descriptor(
        'receding: while fresh input flows, every new seed frame re-plans the horizon and the output blends '
        'into it within replan_blend_s (played horizons otherwise); played: horizons always play whole',
        constraints='receding or played; read on configure')),
    'replan_blend_s': (0.1, _descriptor('receding mode: cross-fade from what plays into a new plan over this '
                                        'long', low=0.0, high=1.0, constraints='read on configure')),
    'horizon_s': (1.0, _descriptor('seconds of each prediction played before the next one is generated; '
                                   "at most the model's horizon", low=0.05, high=10.0,
                                   constraints='read on configure')),
    'generation_lead_s': (GENERATION_LEAD_S, _descriptor(
        'generate the next horizon when this much queued motion is left (latency vs. safety margin)',
        low=0.0, high=10.0, constraints='read on configure')),
    'max_frame_lag_s': (0.1, _descriptor('when the frame timer falls further behind the clock than this '
                                         '(starved CPU), the frames whose time has passed are skipped so the '
                                         'output stays on time (0 = never skip: the output lags)',
                                         low=0.0, high=10.0, constraints='read on configure')),
    'frame_thread_priority': (0, _descriptor(
        'real-time (SCHED_FIFO) priority of the frame thread (1-99), against other processes of higher '
        'priority on a robot; needs CAP_SYS_NICE or an rtprio limit (ulimit -r), else a warning and normal '
        'priority (0 = normal priority)', low=0, high=99, constraints='read on configure')),
    'frame_id': ('world', _descriptor('frame of the output and of accepted seeds (seeds with an empty '
                                      'frame_id are taken as this frame)', constraints='read on configure')),
    'default_label': ('', _descriptor("label on start-up; empty = walk if the model has it, else the model's "
                                      'first label with a stored seed window',
                                      constraints='read on configure')),
    'label': ('', _descriptor('current action label, changeable at run time (empty = default_label); '
                              'takes effect at the next horizon')),
    'blend_s': (BLEND_S, _descriptor(
        'a horizon seeded from real input that does not start where the output is eases in over this long '
        '(0 = off)', low=0.0, high=10.0, constraints='read on configure')),
    'max_blend_m': (2.0, _descriptor('a larger mismatch (any joint) is a real jump and is not blended',
                                     low=0.0, high=1000.0, constraints='read on configure')),
    'motion_matching': (True, _descriptor(
        "run-time guards on the model's motion-matching database (real frames per label): after a label "
        'switch, and when the own roll-out drifts from real motion, seed from the nearest real window of '
        'the label; false = the bare network', constraints='read on configure')),
    'match_on_switch': (True, _descriptor('guard: after a label switch, seed from the nearest real window of '
                                          'the new label', constraints='read on configure')),
    'max_pose_distance_m': (0.045, _descriptor(
        'guard: a horizon whose median nearest-pose distance to real poses of the label exceeds this has '
        'drifted and is re-anchored (0 = never by pose)', low=0.0, high=10.0,
        constraints='read on configure')),
    'speed_tolerance': (0.25, _descriptor(
        "guard: a horizon whose limb speed is off the label's mean real limb speed by more than this "
        'fraction has drifted (0 = never by speed)', low=0.0, high=100.0, constraints='read on configure')),
    'match_blend_s': (MATCH_BLEND_S, _descriptor(
        'a horizon re-anchored on real motion eases in over this long', low=0.0, high=10.0,
        constraints='read on configure')),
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
    'max_input_bytes': (65536, _descriptor('serialized input messages larger than this are dropped unread',
                                           low=64, high=2**31 - 1, constraints='read on configure')),
    'max_input_rate_hz': (500.0, _descriptor('messages per second accepted per input topic (bursts up to a '
                                             'tenth of a second of it); more are dropped unread '
                                             '(0 = no limit)',
                                             low=0.0, high=1.0e6, constraints='read on configure')),
    'max_inference_failures': (10, _descriptor('inference failing this many times in a row deactivates the '
                                               'node (the reason is logged)', low=1, high=1000000,
                                               constraints='read on configure')),
    'diagnostics_period_s': (1.0, _descriptor('period of the /diagnostics status (0 = none)', low=0.0,
                                              high=60.0, constraints='read on configure')),
    'seed_qos_depth': (1, _descriptor('queue depth of the seed subscriptions', low=1, high=1000,
                                      constraints='read on configure')),
    'seed_qos_reliability': ('best_effort', _descriptor('seed subscription reliability (best_effort also '
                                                        'accepts reliable publishers)',
                                                        constraints='best_effort or reliable; read on '
                                                                    'configure')),
    'control_qos_depth': (10, _descriptor('queue depth of the control subscriptions (reliable)', low=1,
                                          high=1000, constraints='read on configure')),
    'output_qos_depth': (10, _descriptor('queue depth of the output publishers (reliable)', low=1,
                                         high=1000, constraints='read on configure')),
    'streams': ([''], _descriptor("skeleton streams served by one batched model call; [''] = one stream on "
                                  'the plain topic names, [a, b] = topics under a/ and b/',
                                  constraints='read on configure; names are topic tokens')),
    'marker_namespace': ('motion_synth', _descriptor('MarkerArray namespace (per stream: '
                                                     '<namespace>/<stream>)',
                                                     constraints='read on configure')),
    'warning_throttle_s': (2.0, _descriptor('at most one warning per kind of bad message per this many '
                                            'seconds', low=0.0, high=3600.0,
                                            constraints='read on configure')),
    **{name: (topic, _descriptor(f'topic name (relative names follow the namespace); default {topic}',
                                 constraints='read on configure'))
       for name, topic in TOPIC_PARAMETERS.items()},
}


def horizon_problem(horizon_s: float, predictor) -> str | None:
    """Return why ``horizon_s`` does not fit the predictor's horizon, or None."""
    if 1 <= int(round(horizon_s * predictor.fps)) <= predictor.future_frames:
        return None
    return (f'horizon_s {horizon_s:g} is outside the model horizon: 1 frame '
            f'({1 / predictor.fps:.3g} s) to {predictor.future_frames / predictor.fps:g} s')


#: parameters that act while the node runs; every other one is read on configure
RUN_TIME_PARAMETERS = ('label',)

STREAM_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')


def streams_problem(streams: list) -> str | None:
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
    traced_inference: bool
    random_seed: int
    fps: float
    planning: str
    replan_blend_s: float
    horizon_s: float
    generation_lead_s: float
    max_frame_lag_s: float
    frame_thread_priority: int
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
    max_input_bytes: int
    max_input_rate_hz: float
    max_inference_failures: int
    diagnostics_period_s: float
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


def parameter_problem(name: str, value, label_names=None, predictor=None) -> str | None:
    """Return why ``value`` of parameter ``name`` is unusable, or None.

    ``label_names``: the loaded model's labels (a ``label`` is checked against them once known);
    ``predictor``: the loaded model (``horizon_s`` is checked against its horizon once known).
    """
    if name in TOPIC_PARAMETERS and not value:
        return 'topic names must not be empty'
    if name == 'device' and not DEVICE_PATTERN.match(str(value)):
        return f'device {value!r} is not cpu, cuda, cuda:N or mps'
    if name == 'seed_qos_reliability' and value not in SEED_RELIABILITIES:
        return f'seed_qos_reliability {value!r} is not best_effort or reliable'
    if name == 'planning' and value not in PLANNING_MODES:
        return f'planning {value!r} is not receding or played'
    if name == 'frame_id' and not value:
        return 'frame_id must not be empty'
    if name == 'streams':
        return streams_problem(list(value) if value is not None else [])
    if name == 'label' and value and label_names is not None and value not in label_names:
        return f'unknown label {value!r}; valid labels: {", ".join(label_names)}'
    if name == 'horizon_s' and predictor is not None:
        return horizon_problem(value, predictor)
    return None
