"""Offline replay of a recorded bag through the Synthesizer, scored against what really happened (ROS-free).

:func:`read_recording` takes from a bag what the node would receive — the
seed stream (PoseArray or JointState, converted by the same
``skeleton_messages`` rules as the node), ``control_label`` and
``control_vector`` — plus the node's recorded output (``synthesized/*``)
where present. Bad messages are dropped and counted by reason as the node
does; damaged files, unknown types and skeletons of another joint count
become lines in ``problems``.

:func:`replay` drives a :class:`~motion_synth_node.synthesizer.Synthesizer`
(the node's roll-out core) over the recording at its recorded timing on a
simulated clock: seeds are pushed with their header stamps and received at
their log time, labels switch when they were sent, and every ``stride_s``
of bag time one horizon is generated, as the node does. Deterministic
(seeded noise) and as fast as the model runs.

:func:`score` compares each prediction seeded from real input with the
recorded seed stream over the predicted second (MPJPE and angle error per
horizon, bone error, energy ratio, NPSS, and pose realism: the distance of
each predicted pose to the nearest real pose of the recording, via
``pose_match``; :data:`SCORERS` lists them), and the recorded output with the
recorded seed at the output's stamps (plus the realism of every output frame).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from motion_synth_node import skeleton_messages as sm
from motion_synth_node.bag.storage import BagError, open_bag
from motion_synth_node.data.timeline import interpolate, jump_steps
from motion_synth_node.evaluation import metrics
from motion_synth_node.seed_buffer import InputRejected
from motion_synth_node.synthesizer import (
    BLEND_S,
    GENERATION_LEAD_S,
    MATCH_BLEND_S,
    SOURCE_INPUT,
    Synthesizer,
)

SEED_SUFFIXES = {'seed/pose_array': sm.POSE_ARRAY, 'seed/joint_states': sm.JOINT_STATE}
OUTPUT_SUFFIXES = {'synthesized/pose_array': sm.POSE_ARRAY, 'synthesized/joint_states': sm.JOINT_STATE,
                   'synthesized/trajectory': sm.JOINT_TRAJECTORY}
NOT_SCORED_SUFFIXES = ('synthesized/markers',)
#: truth frames further apart than this many model frames are a gap: no truth inside it
GAP_FRAMES = 3.0
#: a label change shows from the node's next horizon, which it makes ``generation_lead_s`` before the queue
#: runs out and eases in over up to ``match_blend_s`` (a horizon matched on the switch; both the node's
#: defaults): output frames logged within one horizon and this long of a change are counted, not scored
SWITCH_SETTLE_S = GENERATION_LEAD_S + MATCH_BLEND_S


@dataclass
class Stream:
    """Skeleton frames of a topic in recorded order: header stamps (s), log times (s), positions (F, J, 3)."""

    topic: str
    msgtype: str
    stamps: np.ndarray
    log_times: np.ndarray
    frames: np.ndarray
    dropped: Counter = field(default_factory=Counter)

    @property
    def count(self) -> int:
        """Number of usable frames."""
        return len(self.stamps)


@dataclass
class Trajectories:
    """Recorded ``synthesized/trajectory``: per message start stamp (s), offsets (H,) s, frames (H, J, 3)."""

    topic: str
    stamps: list = field(default_factory=list)
    offsets: list = field(default_factory=list)
    frames: list = field(default_factory=list)
    dropped: Counter = field(default_factory=Counter)


@dataclass
class Recording:
    """What a bag holds for the evaluation (see :func:`read_recording`)."""

    path: str
    storage: str
    topics: dict                       # name -> {'type', 'messages', 'use'}
    problems: list[str]
    seed: Stream | None
    labels: list[tuple[float, str]]    # (log time s, label)
    vectors: list[tuple[float, np.ndarray]]
    output: Stream | None = None
    trajectories: Trajectories | None = None
    skeleton: object = None

    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the real motion: (stamps (F,) strictly increasing, frames (F, J, 3)) of the seed stream."""
        if self.seed is None or not self.seed.count:
            return np.zeros(0), np.zeros((0, 0, 3))
        order = np.argsort(self.seed.stamps, kind='stable')
        stamps, frames = self.seed.stamps[order], self.seed.frames[order]
        keep = np.concatenate([[True], np.diff(stamps) > 0])            # duplicates: the first one recorded
        return stamps[keep], frames[keep]


def _namespace_of(topic: str, suffixes) -> str | None:
    for suffix in suffixes:
        if topic == suffix or topic.endswith('/' + suffix):
            return topic[:len(topic) - len(suffix)]
    return None


def _pick_seed_topic(topics: dict, seed_topic: str | None) -> tuple[list[str], str]:
    """Return (candidate seed topics, best first; their namespace prefix)."""
    skeleton_topics = {name: t.msgtype for name, t in topics.items() if t.msgtype in sm.SKELETON_TYPES}
    if seed_topic is not None:
        name = seed_topic if seed_topic.startswith('/') else '/' + seed_topic
        if name not in skeleton_topics:
            raise BagError(f'no PoseArray or JointState topic {name!r}; skeleton topics: '
                           f'{sorted(skeleton_topics) or "none"}')
        prefix = _namespace_of(name, SEED_SUFFIXES)
        return [name], prefix if prefix is not None else name.rpartition('/')[0] + '/'
    seeds = sorted((n for n in skeleton_topics if _namespace_of(n, SEED_SUFFIXES) is not None),
                   key=lambda n: (skeleton_topics[n] != sm.POSE_ARRAY, n))
    if seeds:
        return seeds, _namespace_of(seeds[0], SEED_SUFFIXES)
    others = sorted(n for n in skeleton_topics if _namespace_of(n, OUTPUT_SUFFIXES) is None)
    if len(others) == 1:
        return others, '/'
    if others:
        raise BagError(f'no seed/pose_array or seed/joint_states topic and several skeleton topics '
                       f'{others}: name one (--seed-topic)')
    outputs = {_namespace_of(n, OUTPUT_SUFFIXES) for n in skeleton_topics} - {None}
    return [], outputs.pop() if len(outputs) == 1 else '/'     # no seed: the recorded output's namespace


def read_recording(path, skeleton, seed_topic: str | None = None, frame_id: str | None = None) -> Recording:
    """Read seed, controls and the node's recorded output of the bag at ``path`` for a model's ``skeleton``.

    ``frame_id``: the node's frame; skeleton messages in another are dropped
    (default: the frame most of a topic's messages carry). BagError when the
    file cannot be read at all; everything short of that is a line in
    ``problems`` and partial data.
    """
    with open_bag(path) as bag:
        problems = list(bag.problems)
        candidates, prefix = _pick_seed_topic(bag.topics, seed_topic)
        wanted = {'control_label': sm.STRING, 'control_vector': sm.FLOAT32_MULTI_ARRAY}
        roles = {}
        for name, topic in bag.topics.items():
            if name in candidates:
                roles[name] = 'seed candidate'
            elif name.startswith(prefix) and name[len(prefix):] in wanted \
                    and topic.msgtype == wanted[name[len(prefix):]]:
                roles[name] = name[len(prefix):]
            elif name.startswith(prefix) and name[len(prefix):] in OUTPUT_SUFFIXES \
                    and topic.msgtype == OUTPUT_SUFFIXES[name[len(prefix):]]:
                roles[name] = name[len(prefix):]
        report = {name: {'type': topic.msgtype, 'messages': topic.count, 'use': roles.get(name, 'not used')}
                  for name, topic in sorted(bag.topics.items())}
        for name, topic in bag.topics.items():
            if name not in roles:
                if topic.msgtype not in bag_types():
                    report[name]['use'] = 'unknown message type: ignored'
                    problems.append(f'{name}: message type {topic.msgtype} unknown (not a standard ROS 2 '
                                    'type): ignored')
                elif name.rsplit('/', 1)[-1] in wanted and topic.msgtype == wanted[name.rsplit('/', 1)[-1]]:
                    report[name]['use'] = f'not used (outside the seed namespace {prefix})'
                    problems.append(f"{name}: outside the seed stream's namespace {prefix}: a node there "
                                    f'does not hear it, so the replay does not use it')
                elif _namespace_of(name, NOT_SCORED_SUFFIXES) is None:
                    report[name]['use'] = 'not used (extra topic)'
        streams = {name: _StreamBuilder(name, bag.topics[name].msgtype, skeleton, frame_id)
                   for name in roles if roles[name] in ('seed candidate', 'synthesized/pose_array',
                                                        'synthesized/joint_states')}
        trajectories = None
        labels, vectors = [], []
        for name, msgtype, log_ns, raw in bag.messages(topics=list(roles)):
            role, seconds = roles[name], log_ns * 1e-9
            try:
                message = bag.deserialize(raw, msgtype)
            except Exception as error:  # noqa: BLE001 - a damaged message of any kind
                if name in streams:
                    streams[name].dropped['undecodable'] += 1
                else:
                    problems.append(f'{name}: an undecodable message at {seconds:.3f} s '
                                    f'({type(error).__name__}) dropped')
                continue
            if name in streams:
                streams[name].add(message, seconds)
            elif role == 'control_label':
                labels.append((seconds, message.data.strip()))
            elif role == 'control_vector':
                vectors.append((seconds, np.asarray(message.data, dtype=np.float64)))
            elif role == 'synthesized/trajectory':
                trajectories = trajectories or Trajectories(name)
                try:
                    frames = sm.trajectory_to_frames(message, skeleton)
                except sm.MessageError as error:
                    trajectories.dropped[error.reason] += 1
                    continue
                trajectories.stamps.append(_stamp(message.header.stamp, seconds))
                trajectories.offsets.append(sm.trajectory_offsets(message))
                trajectories.frames.append(frames)
        problems += [line for line in bag.problems if line not in problems]   # found while reading
    seed, elsewhere = None, []
    for name in candidates:
        stream = streams[name].build()
        # only a seed of the namespace whose controls and output were taken (a node there hears those)
        here = seed_topic is not None or _namespace_of(name, SEED_SUFFIXES) in (prefix, None)
        if stream.count and seed is None and here:
            seed = stream
            report[name]['use'] = 'seed (fed to the synthesizer, ground truth)'
        elif not here:
            report[name]['use'] = 'seed of another namespace (--seed-topic picks it)'
            elsewhere += [name] if stream.count else []
        else:
            report[name]['use'] = ('seed: another seed topic was used' if stream.count else
                                   'seed: no usable message')
        if not stream.count:
            problems.append(f'{name}: none of {sum(stream.dropped.values())} messages usable '
                            f'({_reasons(stream.dropped)})' + streams[name].notes())
        elif stream.dropped:
            problems.append(f'{name}: {sum(stream.dropped.values())} of '
                            f'{stream.count + sum(stream.dropped.values())} messages dropped '
                            f'({_reasons(stream.dropped)})' + streams[name].notes())
    if seed is None:
        problems.append('no usable seed stream: nothing to replay, no ground truth' + (
            f' (the seed topics of {prefix} have no usable message; --seed-topic picks one of '
            f'{", ".join(elsewhere)})' if elsewhere else ''))
    elif seed_topic is None:
        others = sorted({_namespace_of(n, SEED_SUFFIXES) for n in candidates} - {prefix} - {None})
        if others:
            problems.append(f'seed streams in several namespaces ({", ".join([prefix, *others])}): '
                            f'{seed.topic} replayed; --seed-topic picks another')
    output = None
    for role in ('synthesized/pose_array', 'synthesized/joint_states'):   # the first with a usable message
        name = next((n for n, r in roles.items() if r == role), None)
        if name is not None and output is None:
            built = streams[name].build()
            if built.dropped:
                problems.append(f'{name}: {sum(built.dropped.values())} messages dropped '
                                f'({_reasons(built.dropped)})')
            output = built if built.count else None
    if trajectories is not None and trajectories.dropped:
        dropped = sum(trajectories.dropped.values())
        problems.append(f'{trajectories.topic}: {dropped} of {dropped + len(trajectories.frames)} messages '
                        f'dropped ({_reasons(trajectories.dropped)})' + ('' if trajectories.frames else
                                                                          ': no recorded horizon to score'))
    return Recording(path=str(path), storage=bag.storage, topics=report, problems=problems, seed=seed,
                     labels=labels, vectors=vectors, output=output, trajectories=trajectories,
                     skeleton=skeleton)


def bag_types() -> set[str]:
    """Return the message types the typestore knows (standard ROS 2 Kilted types)."""
    from motion_synth_node.bag.storage import typestore

    return set(typestore().fielddefs)


def _reasons(counter: Counter) -> str:
    return ', '.join(f'{count} {reason}' for reason, count in counter.most_common())


def _stamp(stamp, fallback: float) -> float:
    return sm.stamp_to_seconds(stamp) if sm.stamp_is_set(stamp) else fallback


class _StreamBuilder:
    """Collects one skeleton topic's frames, dropping (and counting) what the node would drop.

    The node accepts seeds in its ``frame_id`` (and with an empty one) only; a
    bag does not record that parameter, so the frame kept is ``frame_id`` when
    given, else the one most of the topic's messages carry (a stray first
    message does not decide it). Messages in other frames are dropped.
    """

    def __init__(self, topic: str, msgtype: str, skeleton, frame_id: str | None = None):
        self.topic, self.msgtype, self.skeleton = topic, msgtype, skeleton
        self.frame_id = frame_id or None
        self.stamps, self.log_times, self.frames, self.frame_ids = [], [], [], []
        self.dropped = Counter()
        self.first_error = None

    def add(self, message, log_time: float):
        try:
            frame = sm.skeleton_positions(message, self.msgtype, self.skeleton, finite=True)
        except sm.MessageError as error:
            self.dropped[error.reason] += 1
            self.first_error = self.first_error or f'first: {error}'
            return
        self.stamps.append(_stamp(message.header.stamp, log_time))
        self.log_times.append(log_time)
        self.frames.append(frame)
        self.frame_ids.append(message.header.frame_id)

    def kept_frame_id(self) -> tuple[str | None, bool]:
        """Return (the frame whose messages are kept (None: no message names one), whether it was a tie).

        A tie for the most messages goes to ``world`` (the node's default frame) where it is one of
        them, else to the frame seen first.
        """
        if self.frame_id:
            return self.frame_id, False
        named = Counter(frame_id for frame_id in self.frame_ids if frame_id)
        if not named:
            return None, False
        most = max(named.values())
        tied = [frame_id for frame_id, count in named.items() if count == most]    # in order of first sight
        return ('world' if 'world' in tied else tied[0]), len(tied) > 1

    def _refused(self) -> tuple[list[bool], Counter]:
        """Return (per parsed message: kept?, frame -> messages refused for being in it)."""
        kept, _ = self.kept_frame_id()
        keep = [not frame_id or frame_id == kept for frame_id in self.frame_ids]
        return keep, Counter(frame_id for frame_id, ok in zip(self.frame_ids, keep, strict=True) if not ok)

    def notes(self) -> str:
        """Return '; first: ...' naming the first unparsable message and the frames refused ('' if none)."""
        _, other = self._refused()
        frames = None
        if other:
            kept, tie = self.kept_frame_id()
            why = ('--frame-id' if self.frame_id else
                   'a tie for the most messages; --frame-id picks another' if tie else
                   'the frame most messages carry; --frame-id picks another')
            frames = (f'frame {kept!r} kept ({why}), '
                      + ', '.join(f'{count} in {frame!r}' for frame, count in other.items()) + ' dropped')
        return ''.join(f'; {note}' for note in (self.first_error, frames) if note)

    def build(self) -> Stream:
        keep, other = self._refused()
        dropped = self.dropped + Counter({'frame_id': sum(other.values())})
        joints = self.skeleton.num_joints
        frames = [frame for frame, ok in zip(self.frames, keep, strict=True) if ok]
        frames = np.stack(frames) if frames else np.zeros((0, joints, 3))
        pick = np.asarray(keep, dtype=bool)
        return Stream(self.topic, self.msgtype, np.asarray(self.stamps, np.float64)[pick],
                      np.asarray(self.log_times, np.float64)[pick], frames.astype(np.float64), dropped)


# -- replay ------------------------------------------------------------------------------------------
@dataclass
class Prediction:
    """One horizon generated during the replay."""

    time: float                # bag time (log clock, s) it was generated at
    source: str                # SOURCE_INPUT, SOURCE_FEEDBACK or SOURCE_STORED
    label: str | None
    anchor: float | None       # stamp (s) of the last real seed frame (input-seeded horizons)
    seed: np.ndarray           # (T_s, J, 3)
    frames: np.ndarray         # (H, J, 3) at the model fps, frame i at anchor + (i + 1) / fps


@dataclass
class Replay:
    """Predictions of a replay and the input the synthesizer refused."""

    predictions: list[Prediction]
    rejected: Counter
    restarts: int
    stride_s: float


def replay(recording: Recording, predictor, stride_s: float | None = None, random_seed: int = 0,
           default_label: str | None = None, blend_s: float = BLEND_S) -> Replay:
    """Drive a Synthesizer over the recording at its recorded timing; one horizon every ``stride_s``.

    ``stride_s`` defaults to the model's horizon (T_f / fps), what the node
    does with its default ``horizon_s``. Seeds go in by log time with their
    header stamps; labels and control vectors when they were sent. ``blend_s``
    as the node's parameter (its default 0.3: input-seeded horizons ease in
    from the previous output; 0 scores the model's raw predictions).
    """
    seed = recording.seed
    if seed is None or not seed.count:
        raise BagError(f'{recording.path}: no usable seed stream to replay')
    clock = {'now': 0.0}
    synthesizer = Synthesizer(predictor, horizon_frames=predictor.future_frames, default_label=default_label,
                              blend_frames=int(round(blend_s * predictor.fps)), clock=lambda: clock['now'],
                              random_seed=random_seed)
    stride_s = float(stride_s or predictor.future_frames / predictor.fps)
    events = [(t, 0, i) for i, t in enumerate(seed.log_times)]
    events += [(t, 1, i) for i, (t, _) in enumerate(recording.labels)]
    events += [(t, 2, i) for i, (t, _) in enumerate(recording.vectors)]
    events.sort()
    rejected: Counter = Counter()
    predictions = []
    start, end = events[0][0], events[-1][0]
    cursor = 0
    latest_stamp = None
    for step in range(int(np.floor((end - start) / stride_s)) + 2):
        now = start + step * stride_s
        while cursor < len(events) and events[cursor][0] <= now:
            time, kind, index = events[cursor]
            cursor += 1
            clock['now'] = time
            try:
                if kind == 0:
                    synthesizer.push_seed(seed.frames[index], seed.stamps[index], received=time)
                    latest_stamp = seed.stamps[index]
                elif kind == 1:
                    synthesizer.set_label(recording.labels[index][1])
                else:
                    synthesizer.set_control(recording.vectors[index][1])
            except InputRejected as error:
                rejected[error.reason] += 1
        clock['now'] = now
        horizon = synthesizer.next_horizon(now=now)
        source = horizon.sources[0]
        predictions.append(Prediction(time=now, source=source, label=horizon.labels[0],
                                      anchor=latest_stamp if source == SOURCE_INPUT else None,
                                      seed=horizon.seeds[0], frames=horizon.frames[0]))
    return Replay(predictions, rejected, synthesizer.seed_restarts(), stride_s)


# -- scoring -----------------------------------------------------------------------------------------
def truth_at(stamps: np.ndarray, frames: np.ndarray, times: np.ndarray, max_gap_s: float,
             jumps: np.ndarray, skeleton=None):
    """Return (frames (K, J, 3) at ``times``, valid (K,): inside the recording, off gaps, off jumps).

    ``jumps`` (F - 1,): :func:`~motion_synth_node.data.timeline.jump_steps` of the recording,
    computed once by the caller (a tracker reset or clips joined without a gap: no real motion in
    between). Between recorded frames the package's one interpolation
    (:func:`~motion_synth_node.data.timeline.interpolate`); with ``skeleton`` it keeps the bone
    lengths (a fast limb's bones do not shorten between frames).
    """
    times = np.asarray(times, dtype=np.float64)
    if len(stamps) < 2:
        return np.zeros((len(times), *frames.shape[1:])), np.zeros(len(times), bool)
    upper = np.clip(np.searchsorted(stamps, times, side='left'), 1, len(stamps) - 1)
    lower = upper - 1
    span = stamps[upper] - stamps[lower]
    values = interpolate(frames, stamps, times, skeleton)
    tolerance = 1e-6
    valid = (times >= stamps[0] - tolerance) & (times <= stamps[-1] + tolerance) \
        & (span <= max_gap_s + tolerance) & ~jumps[lower]          # a 10 Hz step of 3 frames is no gap
    return values, valid


@dataclass
class ScoreInput:
    """What a scorer sees: N scored predictions and the recording's real poses."""

    generated: np.ndarray      # (N, T_f, J, 3) predicted frames
    truth: np.ndarray          # (N, T_f, J, 3) what really happened at their times
    seeds: np.ndarray          # (N, T_s, J, 3) the seed windows given to the model
    skeleton: object
    fps: float
    real_poses: object         # pose_match.PoseBank of every real frame of the recording (label 'recording')


def _mpjpe_rows(data: ScoreInput) -> dict:
    curve = metrics.mpjpe(data.generated, data.truth)
    return {f'mpjpe_mm@{ms}ms': value for ms, value in metrics.at_horizons(curve, data.fps).items()}


def _angle_rows(data: ScoreInput) -> dict:
    curve = metrics.angle_error(data.generated, data.truth, data.skeleton)
    return {f'angle_error_deg@{ms}ms': value for ms, value in metrics.at_horizons(curve, data.fps).items()}


def _bone_rows(data: ScoreInput) -> dict:
    return {'bone_error_pct': metrics.bone_length_error(data.generated, data.seeds[:, 0], data.skeleton)}


def _energy_rows(data: ScoreInput) -> dict:
    try:
        return {'energy_ratio': metrics.energy_ratio(data.generated, data.truth, data.fps)}
    except ValueError:          # the real motion stood still
        return {'energy_ratio': float('nan')}


def _npss_rows(data: ScoreInput) -> dict:
    try:
        return {'npss': metrics.npss(metrics.joint_angles(data.generated, data.skeleton),
                                     metrics.joint_angles(data.truth, data.skeleton))}
    except ValueError:
        return {'npss': float('nan')}


def _pose_realism_rows(data: ScoreInput) -> dict:
    distance, _ = data.real_poses.nearest(RECORDING, data.generated)
    return {'nearest_real_pose_mm': float(distance.mean()),
            'nearest_real_pose_mm_p95': float(np.percentile(distance, 95))}


#: Row makers of the prediction table, in order: ScoreInput -> {metric key: value}. A new quantity is
#: one more entry here and one more line in evaluate.PREDICTION_ROWS.
SCORERS = (_mpjpe_rows, _angle_rows, _bone_rows, _energy_rows, _npss_rows, _pose_realism_rows)
#: the scorers that also make sense for the hold-last-frame baseline (it is made of real poses)
BASELINE_SCORERS = (_mpjpe_rows, _angle_rows)
RECORDING = 'recording'


def real_pose_bank(recording: Recording, fps: float):
    """Return a pose_match.PoseBank of every real frame of the recording (its seed stream), mirrored too."""
    from motion_synth_node.pose_match import PoseBank

    _, frames = recording.truth()
    return PoseBank.from_sequences(recording.skeleton, fps, {RECORDING: frames})


def served_labels(recording: Recording, predictor) -> list[tuple[float, str]]:
    """Return (log time s, label) of each label the node serves from then on, the first at -inf.

    As the node and :func:`replay` apply them: the synthesizer's default label until the first
    ``control_label`` or ``control_vector`` it accepts (refused ones change nothing); a blend serves
    its heaviest label (the one its guards follow).
    """
    synthesizer = Synthesizer(predictor, horizon_frames=predictor.future_frames)
    served = [(-np.inf, synthesizer.default_label)]
    events = sorted([(t, 0, i) for i, (t, _) in enumerate(recording.labels)]
                    + [(t, 1, i) for i, (t, _) in enumerate(recording.vectors)])
    for time, kind, index in events:
        try:
            if kind == 0:
                synthesizer.set_label(recording.labels[index][1])
            else:
                synthesizer.set_control(recording.vectors[index][1])
        except InputRejected:
            continue
        label = synthesizer.label() or synthesizer.label_names[int(np.argmax(synthesizer.control()))]
        if label != served[-1][1]:
            served.append((time, label))
    return served


def label_realism(output: Stream, served: list[tuple[float, str]], motion_db, transition_s: float) -> dict:
    """Nearest-pose distance (mm) of each output frame to the real frames of the label served, per label.

    ``served``: (log time s, label) from :func:`served_labels`. Frames logged within ``transition_s``
    (the model's horizon: the node switches from its next horizon) after a change, or of a label
    without real frames in ``motion_db``, are counted, not scored.
    """
    times = np.array([t for t, _ in served], dtype=np.float64)
    current = np.searchsorted(times, output.log_times, side='right') - 1                # (F,) into served
    switching = (current > 0) & (output.log_times - times[np.maximum(current, 0)] < transition_s)
    known = set(motion_db.pose_bank.labels) if len(motion_db.segments) else set()
    per_label, not_scored = {}, Counter()
    if switching.any():
        not_scored[f'within {transition_s:g} s of a label change'] = int(switching.sum())
    for index in np.unique(current[~switching]):
        rows = np.flatnonzero((current == index) & ~switching)
        label = served[index][1]
        if label not in known:
            not_scored[f'label {label!r} has no real frames in the model'] += len(rows)
            continue
        distance, _ = motion_db.pose_bank.nearest(label, output.frames[rows])
        per_label.setdefault(label, []).append(distance)
    by_label = {}
    for label, parts in sorted(per_label.items()):
        distance = np.concatenate(parts)
        by_label[label] = {'frames': len(distance), 'nearest_pose_mm_median': float(np.median(distance)),
                           'nearest_pose_mm_p95': float(np.percentile(distance, 95))}
    return {'by_label': by_label, 'not_scored': dict(not_scored)}


def score_predictions(result: Replay, recording: Recording, skeleton, fps: float) -> dict:
    """Score every input-seeded prediction whose predicted second the recording covers.

    Returns counts, ``model`` and ``hold_last_seed`` (zero-velocity on the same
    windows) metric dicts, per-frame MPJPE curves, and per-prediction errors.
    """
    stamps, frames = recording.truth()
    jumps, max_gap = jump_steps(stamps, frames), GAP_FRAMES / fps
    sources = Counter(p.source for p in result.predictions)
    scored, unscored = [], Counter()
    for prediction in result.predictions:
        if prediction.source != SOURCE_INPUT:
            unscored[f'seeded from {prediction.source}'] += 1
            continue
        times = prediction.anchor + (np.arange(len(prediction.frames)) + 1) / fps
        truth, valid = truth_at(stamps, frames, times, max_gap, jumps, skeleton)
        if not valid.all():
            unscored['future not covered by the recording (its end, a gap or a jump)'] += 1
            continue
        scored.append((prediction, truth))
    summary = {'predictions': len(result.predictions), 'sources': dict(sources), 'scored': len(scored),
               'not_scored': dict(unscored)}
    if not scored:
        return summary
    generated = np.stack([p.frames for p, _ in scored])
    truth = np.stack([t for _, t in scored])
    seeds = np.stack([p.seed for p, _ in scored])
    hold = np.repeat(seeds[:, -1:], generated.shape[1], axis=1)
    bank = real_pose_bank(recording, fps)
    model = ScoreInput(generated, truth, seeds, skeleton, fps, bank)
    baseline = ScoreInput(hold, truth, seeds, skeleton, fps, bank)
    summary['model'] = {key: value for scorer in SCORERS for key, value in scorer(model).items()}
    summary['hold_last_seed'] = {key: value for scorer in BASELINE_SCORERS
                                 for key, value in scorer(baseline).items()}
    summary['mpjpe_curve_mm'] = {'model': metrics.mpjpe(generated, truth).tolist(),
                                 'hold_last_seed': metrics.mpjpe(hold, truth).tolist()}
    summary['per_prediction'] = [
        {'time_s': float(p.time - recording.seed.log_times[0]), 'label': p.label,
         'mpjpe_mm@1000ms': float(1000.0 * np.linalg.norm(p.frames - t, axis=-1).mean(axis=-1)[-1])}
        for p, t in scored]
    summary['example'] = {'seed': seeds[len(seeds) // 2], 'generated': generated[len(seeds) // 2],
                          'truth': truth[len(seeds) // 2]}
    return summary


def output_lag(output: Stream, stamps: np.ndarray, frames: np.ndarray, jumps: np.ndarray, fps: float,
               max_lag_s: float = 1.0, skeleton=None) -> dict:
    """Return the shift (s) of the real motion that the output matches best, and the median error there.

    lag L > 0: the output at stamp s shows best what really happened at s - L
    (it trails the input). Searched over -max_lag_s..max_lag_s in 1/fps steps
    by median MPJPE over the frames valid at every shift; ``mpjpe_mm_median_at_0`` is the median over
    the same frames at no shift, the figure to set beside the one at the lag.
    """
    lags = np.arange(-round(max_lag_s * fps), round(max_lag_s * fps) + 1) / fps
    truths = [truth_at(stamps, frames, output.stamps - lag, GAP_FRAMES / fps, jumps, skeleton)
              for lag in lags]
    valid = np.logical_and.reduce([v for _, v in truths])
    if not valid.any():
        return {}
    medians = [float(np.median(1000.0 * np.linalg.norm(output.frames[valid] - truth[valid], axis=-1)
                               .mean(axis=-1))) for truth, _ in truths]
    best = int(np.argmin(medians))
    return {'lag_s': float(lags[best]), 'mpjpe_mm_median_at_lag': medians[best],
            'mpjpe_mm_median_at_0': medians[int(np.flatnonzero(np.isclose(lags, 0.0))[0])]}


def score_output(recording: Recording, skeleton, fps: float, predictor=None) -> dict | None:
    """Score the node's recorded output (None if absent).

    Its rate and missing frames; against the recorded seed at its stamps where there is one; each
    frame against the real poses of the label served when it was logged (:func:`label_realism`)
    where ``predictor`` has a motion database.
    """
    stamps, frames = recording.truth()
    jumps, max_gap = jump_steps(stamps, frames), GAP_FRAMES / fps
    result = {}
    output = recording.output
    if output is not None and output.count:
        truth, valid = truth_at(stamps, frames, output.stamps, max_gap, jumps, skeleton)
        steps = np.diff(np.sort(output.stamps))
        rate = float(1.0 / np.median(steps)) if len(steps) else float('nan')
        grid = np.maximum(np.round(steps * rate), 1.0) if len(steps) else np.zeros(0)
        entry = {'topic': output.topic, 'frames': output.count, 'scored': int(valid.sum()),
                 'rate_hz_stamps': rate, 'frames_missing': int((grid - 1).sum()),
                 'duration_s': float(output.log_times[-1] - output.log_times[0]) if output.count > 1 else 0.0}
        if valid.any():
            scored = 1000.0 * np.linalg.norm(output.frames[valid] - truth[valid], axis=-1).mean(axis=-1)
            entry.update({'mpjpe_mm_mean': float(scored.mean()), 'mpjpe_mm_median': float(np.median(scored)),
                          'mpjpe_mm_p95': float(np.percentile(scored, 95)),
                          'timeline': {'time_s': (output.stamps[valid] - stamps[0]).tolist(),
                                       'mpjpe_mm': scored.tolist()}})
            entry.update(output_lag(output, stamps, frames, jumps, fps, skeleton=skeleton))
        elif len(frames):
            entry['note'] = 'no output frame lies inside the recorded seed stream (another clock?)'
        else:
            entry['note'] = 'no seed stream was recorded: no ground truth for the output'
        if len(frames) > 1:      # realism of every output frame, where there is ground truth or not
            distance, _ = real_pose_bank(recording, fps).nearest(RECORDING, output.frames)
            entry.update({'nearest_real_pose_mm': float(distance.mean()),
                          'nearest_real_pose_mm_p95': float(np.percentile(distance, 95))})
        motion_db = getattr(predictor, 'motion_db', None)
        if motion_db is not None:
            entry['label_realism'] = label_realism(output, served_labels(recording, predictor), motion_db,
                                                   transition_s=predictor.future_frames / fps
                                                   + SWITCH_SETTLE_S)
        result['stream'] = entry
    trajectories = recording.trajectories
    if trajectories is not None and trajectories.frames:
        curves, points = [], []
        for stamp, offsets, horizon in zip(trajectories.stamps, trajectories.offsets, trajectories.frames,
                                           strict=True):
            truth, valid = truth_at(stamps, frames, stamp + offsets, max_gap, jumps, skeleton)
            if valid.all():
                curves.append(1000.0 * np.linalg.norm(horizon - truth, axis=-1).mean(axis=-1))
                points.append(np.asarray(offsets, dtype=np.float64))
        entry = {'topic': trajectories.topic, 'messages': len(trajectories.frames), 'scored': len(curves),
                 'dropped': dict(trajectories.dropped)}
        if curves:
            width = min(len(c) for c in curves)
            curve = np.mean([c[:width] for c in curves], axis=0)          # point k at time_from_start k
            offsets = np.mean([o[:width] for o in points], axis=0)
            # on the predictions' grid: frame i at (i + 1) / fps after the message's stamp
            grid = np.arange(1, int(np.floor(offsets[-1] * fps + 1e-6)) + 1) / fps
            aligned = np.interp(grid, offsets, curve)
            entry['mpjpe_curve_mm'] = aligned.tolist()
            entry['mpjpe_mm'] = metrics.at_horizons(aligned, fps)
        result['trajectory'] = entry
    return result or None
