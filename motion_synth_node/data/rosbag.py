"""rosbag2 recordings of skeleton topics -> clips, read with rosbags (no rclpy, no ROS install).

A bag (a folder with ``metadata.yaml``, sqlite3 or mcap storage) holds
skeletons in this package's wire conventions: ``geometry_msgs/PoseArray``
(``poses[i].position`` is joint i) or ``sensor_msgs/JointState`` (names
``<joint>/x``, ``<joint>/y``, ``<joint>/z``). The skeleton comes from a JSON
as for CSV/NPZ data (``skeleton.json`` inside the bag folder, or
``<bag>.skeleton.json`` beside it; see ``positions``). Frame times are the
header stamps (the recording time where a stamp is zero); uneven times are
resampled to their median step, and a silence over ``MAX_GAP_S`` or a jump
parts the stream into takes (:func:`load_rosbag_takes`). A ``control_label`` topic
(``std_msgs/String``, as the node reads and ``bag export`` writes) labels the
frames recorded after each of its messages, and each change of label starts a
take; without one, the label is the skeleton JSON's or the folder name.
Positions are taken as REP-103 metres unless the skeleton JSON says otherwise
(``scale``, ``up``, ``forward``). Messages are read by the same rules as the
node's (``skeleton_messages``: duplicate names refused, any name order); a
damaged bag is refused for training (``motion-synth bag eval`` reads what it
can of one).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from motion_synth_node.data.bvh import axes_rotation
from motion_synth_node.data.clip import Clip
from motion_synth_node.data.labels import label_from_path
from motion_synth_node.data.positions import _uniform, read_skeleton_json
from motion_synth_node.data.timeline import jump_steps
from motion_synth_node.errors import MotionDataError
from motion_synth_node.skeleton import Skeleton, heading_joints_from_names
from motion_synth_node.skeleton_messages import (
    JOINT_STATE,
    POSE_ARRAY,
    STRING,
    MessageError,
    skeleton_positions,
    stamp_is_set,
    stamp_to_seconds,
)

#: a silence longer than this (s; and than 10 frame steps) in a bag's skeleton stream parts two takes
MAX_GAP_S = 0.5
#: the last name of the String topic whose messages label the frames recorded after them
LABEL_TOPIC = 'control_label'


def bag_folder(path: str | Path) -> Path | None:
    """Return the rosbag2 folder ``path`` is or belongs to (its metadata.yaml, .mcap, .db3), else None."""
    path = Path(path)
    if path.is_dir() and (path / 'metadata.yaml').is_file():
        return path
    if path.is_file() and (path.name == 'metadata.yaml' or path.suffix.lower() in ('.mcap', '.db3')) \
            and (path.parent / 'metadata.yaml').is_file():
        return path.parent
    return None


def _skeleton_for(folder: Path):
    for candidate in (folder / 'skeleton.json', folder.with_name(folder.name + '.skeleton.json')):
        if candidate.is_file():
            return read_skeleton_json(candidate)
    raise MotionDataError(f'{folder}: no skeleton description for this bag (skeleton.json inside it or '
                          f'{folder.name}.skeleton.json beside it); see docs/data.md')


def _pick_topic(folder, topics, topic):
    supported = {t.name: t.msgtype for t in topics if t.msgtype in (POSE_ARRAY, JOINT_STATE)}
    if topic is not None:
        if topic not in supported:
            raise MotionDataError(f'{folder}: no PoseArray or JointState topic {topic!r}; '
                                  f'skeleton topics: {sorted(supported) or "none"}')
        return topic
    for msgtype in (POSE_ARRAY, JOINT_STATE):
        names = sorted(t for t, kind in supported.items() if kind == msgtype)
        if len(names) == 1:
            return names[0]
        if len(names) > 1:
            raise MotionDataError(f'{folder}: several {msgtype} topics {names}; name one (`data inspect '
                                  '--topic`, `rosbag_topic:` in a data config), or list them in '
                                  '`rosbag_topic:` to read each as a stream of its own')
    raise MotionDataError(f'{folder}: no PoseArray or JointState topic; topics: '
                          f'{sorted(t.name for t in topics) or "none"}')


def _pick_label_topic(folder, topics, skeleton_topic: str) -> str | None:
    """Return the ``control_label`` String topic that labels ``skeleton_topic``, else None.

    The one whose namespace holds the skeleton topic's (``/control_label`` holds every topic), the
    deepest such where there are several (one per stream of a multi-stream recording); label topics
    of which none does: an error naming them.
    """
    names = sorted(t.name for t in topics if t.msgtype == STRING and t.name.rsplit('/', 1)[-1] == LABEL_TOPIC)
    if not names:
        return None
    holding = [n for n in names if skeleton_topic.startswith(n.rsplit('/', 1)[0] + '/')]
    depth = max((n.count('/') for n in holding), default=0)
    deepest = [n for n in holding if n.count('/') == depth]
    if len(deepest) != 1:
        raise MotionDataError(f'{folder}: {LABEL_TOPIC} topic(s) {names}, none in the namespace of '
                              f'{skeleton_topic}: whose labels they are is unclear; name the label in the '
                              'data config instead (labels: {<bag>: label})')
    return deepest[0]


def load_rosbag(path: str | Path, topic: str | None = None, label: str | None = None,
                take: str | None = None) -> Clip:
    """Load the skeleton topic of a rosbag2 recording as one Clip (see the module doc).

    MotionDataError where the stream has gaps (:func:`load_rosbag_takes` reads each part).
    """
    clips = load_rosbag_takes(path, topic, label, take)
    if len(clips) > 1:
        raise MotionDataError(f'{bag_folder(path) or path}: the stream parts into {len(clips)} takes '
                              f'({", ".join(c.take for c in clips)}) at gaps over {MAX_GAP_S:g} s, jumps or '
                              f'changes of its {LABEL_TOPIC}; load them with load_clips (data configs and '
                              '`motion-synth data` do)')
    return clips[0]


def load_rosbag_streams(path: str | Path, topics: list[str], label: str | None = None) -> list[Clip]:
    """Load each of ``topics`` that a rosbag2 recording holds as its own stream of takes.

    The several skeleton topics of one recording (one per performer or robot of a multi-stream
    session), each read as :func:`load_rosbag_takes` reads one, with the label topic of its own
    namespace, all in one pass over the bag; the takes of topic ``/alice/seed/pose_array`` of bag
    ``session`` are ``session/alice/seed/pose_array`` (``..._1``, ``..._2`` where it parts). Listed
    topics the bag lacks are skipped; a bag with none of them is an error naming its skeleton topics.
    """
    folder = _bag_folder_of(path)
    twice = sorted({topic for topic in topics if list(topics).count(topic) > 1})
    if twice:
        raise MotionDataError(f'{folder}: rosbag_topic lists {", ".join(twice)} more than once')

    def chosen(bag_topics) -> list[str]:
        present = {t.name for t in bag_topics if t.msgtype in (POSE_ARRAY, JOINT_STATE)}
        listed = [topic for topic in topics if topic in present]
        if not listed:
            raise MotionDataError(f'{folder}: none of the rosbag_topic topics {list(topics)}; skeleton '
                                  f'topics: {sorted(present) or "none"}')
        return listed

    skeleton, fields = _skeleton_for(folder)
    clips = []
    for stream in _read_streams(folder, skeleton, label, chosen):    # a loop: the warnings' stacklevel
        clips += _stream_clips(folder, stream, skeleton, fields, label, folder.name + stream.topic)
    return clips


def load_rosbag_takes(path: str | Path, topic: str | None = None, label: str | None = None,
                      take: str | None = None) -> list[Clip]:
    """Load the skeleton topic of a rosbag2 recording as clips, one per part between gaps.

    A gap is a silence over :data:`MAX_GAP_S` (and over 10 frame steps): several takes in one bag
    (``bag export`` leaves 2 s between clips) or a stream that stopped; a jump (a joint faster than
    ``timeline.MAX_JOINT_SPEED_M_S``: a tracker reset) parts the stream too. The parts become takes
    ``<take>_1``, ``<take>_2``, ... (one part keeps ``<take>``); shorter silences are dropped
    messages, filled by interpolation. A part of one frame is left out.

    Labels: ``label`` where given (all frames); else a ``control_label`` topic's messages, each
    labelling the frames logged after it (a change of label parts the stream too; frames before the
    first message take the skeleton JSON's ``label``, or are left out with a warning where it has
    none); else the skeleton JSON's ``label`` or the folder name.
    """
    folder = _bag_folder_of(path)
    skeleton, fields = _skeleton_for(folder)
    stream, = _read_streams(folder, skeleton, label,
                            lambda bag_topics: [_pick_topic(folder, bag_topics, topic)])
    return _stream_clips(folder, stream, skeleton, fields, label, take)


def _bag_folder_of(path) -> Path:
    folder = bag_folder(path)
    if folder is None:
        raise MotionDataError(f'{path}: not a rosbag2 recording (no metadata.yaml)')
    return folder


@dataclass
class _Stream:
    """What a pass over a bag collected for one skeleton topic (lists in the order logged)."""

    topic: str
    label_topic: str | None
    times: list = field(default_factory=list)           # header stamps, s (log time where unset)
    log_times: list = field(default_factory=list)       # log time, ns
    frames: list = field(default_factory=list)          # (J, 3) positions as sent
    label_changes: list = field(default_factory=list)   # (log time ns, label) of each change


def _read_streams(folder: Path, skeleton: Skeleton, label: str | None, choose) -> list[_Stream]:
    """Read the skeleton topics ``choose(bag topics)`` names, and their label topics, in one pass.

    Without ``label`` each skeleton topic takes the ``control_label`` topic of its namespace. A
    damaged bag, or a message that is not a skeleton of ``skeleton``: MotionDataError.
    """
    from motion_synth_node.bag.storage import open_bag

    try:
        with open_bag(folder) as bag:
            if bag.problems:
                raise MotionDataError(f'{folder}: cannot read the bag: ' + '; '.join(bag.problems))
            topics = bag.topics.values()
            streams = [_Stream(topic, None if label else _pick_label_topic(folder, topics, topic))
                       for topic in choose(topics)]
            by_topic = {stream.topic: stream for stream in streams}
            by_label_topic = {}
            for stream in streams:
                if stream.label_topic:
                    by_label_topic.setdefault(stream.label_topic, []).append(stream)
            for name, msgtype, stamp, raw in bag.messages(topics=[*by_topic, *by_label_topic]):
                message = bag.deserialize(raw, msgtype)
                if name in by_label_topic:
                    text = message.data.strip()
                    for stream in by_label_topic[name]:
                        if text and (not stream.label_changes or stream.label_changes[-1][1] != text):
                            stream.label_changes.append((stamp, text))
                    continue
                stream = by_topic[name]
                try:
                    stream.frames.append(skeleton_positions(message, msgtype, skeleton, finite=False))
                except MessageError as error:
                    number = len(stream.frames)
                    raise MotionDataError(f'{folder}: message {number} of {name}: {error}') from None
                header = message.header.stamp
                stream.times.append(stamp_to_seconds(header) if stamp_is_set(header) else stamp * 1e-9)
                stream.log_times.append(stamp)
            if bag.problems:
                raise MotionDataError(f'{folder}: cannot read the bag: ' + '; '.join(bag.problems))
    except MotionDataError:
        raise
    except Exception as error:  # noqa: BLE001 - rosbags raises many types for damaged bags
        raise MotionDataError(f'{folder}: cannot read the bag: {type(error).__name__}: {error}') from None
    return streams


def _stream_clips(folder: Path, stream: _Stream, skeleton: Skeleton, fields: dict, label: str | None,
                  take: str | None) -> list[Clip]:
    """Return the takes of one stream read from a bag (see :func:`load_rosbag_takes`)."""
    topic, label_topic, label_changes = stream.topic, stream.label_topic, stream.label_changes
    if not stream.frames:
        raise MotionDataError(f'{folder}: topic {topic!r} has no messages; the clip has no frames')
    order = np.argsort(stream.times, kind='stable')
    times = np.asarray(stream.times)[order]
    positions = np.stack(stream.frames)[order]
    log_times = np.asarray(stream.log_times, dtype=np.int64)[order]
    keep = np.concatenate([[True], np.diff(times) > 0])  # drop repeated stamps
    times, positions, log_times = times[keep], positions[keep], log_times[keep]
    if not np.isfinite(positions).all():
        frame = int(np.nonzero(~np.isfinite(positions).all(axis=(1, 2)))[0][0])
        raise MotionDataError(f'{folder}: NaN or infinite positions in message {frame} of {topic}')
    if 'heading' in fields:  # a guessed heading pair must not be degenerate in the data
        heading = heading_joints_from_names(skeleton.joint_names, skeleton.mirror_pairs, positions[0])
        skeleton = Skeleton(skeleton.joint_names, skeleton.parents, skeleton.mirror_pairs, heading)
    if label_changes:
        fallback = label or fields.get('label')
    else:
        fallback = label or fields.get('label') or label_from_path(folder)
    frame_labels = _frame_labels(log_times, label_changes, fallback)
    parts = _parts(times, frame_labels, jump_steps(times, positions * float(fields.get('scale', 1.0))))
    if len(times) > 1 and all(stop - start < 2 for start, stop in parts):
        why = f'within {MAX_GAP_S:g} s of each other' + (' and under one label' if label_changes else '')
        raise MotionDataError(f'{folder}: no two messages of {topic} {why}')
    unlabelled = sum(stop - start for start, stop in parts if frame_labels[start] is None)
    if unlabelled:
        if unlabelled == len(times):
            raise MotionDataError(f'{folder}: every message of {topic} was logged before the first '
                                  f'{label_topic} message: no frame has a label')
        warnings.warn(f'{folder}: {unlabelled} frames of {topic} before its first {label_topic} message '
                      'are left out (no label; a "label" in the skeleton JSON labels them)', stacklevel=3)
    rotation = axes_rotation(fields.get('up', 'z'), fields.get('forward', 'x'))
    name = take or fields.get('take') or folder.name
    clips = []
    for number, (start, stop) in enumerate(parts, start=1):
        if (len(parts) > 1 and stop - start < 2) or frame_labels[start] is None:
            continue
        part, fps = _uniform(folder, positions[start:stop], times[start:stop], skeleton)
        fps = fps or fields.get('fps')
        if not fps:
            raise MotionDataError(f'{folder}: one message and no "fps" in the skeleton JSON: no frame rate')
        part = part @ rotation.T * float(fields.get('scale', 1.0))
        clips.append(Clip(positions=part.astype(np.float32), fps=float(fps), label=frame_labels[start],
                          skeleton=skeleton, source=str(folder),
                          take=name if len(parts) == 1 else f'{name}_{number}',
                          cyclic=bool(fields.get('cyclic', False))))
    return clips


def _frame_labels(log_times: np.ndarray, changes: list[tuple[int, str]],
                  fallback: str | None) -> list[str | None]:
    """Label of each frame (log times, ns): the last change logged at or before it, else ``fallback``."""
    if not changes:
        return [fallback] * len(log_times)
    change_times = np.array([stamp for stamp, _ in changes], dtype=np.int64)
    at = np.searchsorted(change_times, log_times, side='right') - 1
    return [changes[k][1] if k >= 0 else fallback for k in at.tolist()]


def _parts(times: np.ndarray, labels: list, jump: np.ndarray) -> list[tuple[int, int]]:
    """Return [start, stop) ranges of ``times`` (s, increasing) between gaps, jumps and label changes.

    A gap: a step over :data:`MAX_GAP_S` and 10 median steps; a jump: ``jump`` (F - 1,), from
    :func:`~motion_synth_node.data.timeline.jump_steps`; a change: ``labels[k] != labels[k + 1]``.
    """
    if len(times) < 2:
        return [(0, len(times))]
    steps = np.diff(times)
    gap = max(MAX_GAP_S, 10.0 * float(np.median(steps)))
    changed = np.array([a != b for a, b in zip(labels[:-1], labels[1:], strict=True)])
    cuts = np.flatnonzero((steps > gap) | jump | changed) + 1
    bounds = [0, *cuts.tolist(), len(times)]
    return list(zip(bounds[:-1], bounds[1:], strict=True))
