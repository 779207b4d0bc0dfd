"""Clips -> a rosbag2 bag of the node's seed topics, at their real timing (ROS-free, rosbags).

Each clip is played once (a cyclic clip is continued cycle after cycle, its
travel carried on, until ``min_seconds``) as ``seed/pose_array`` and
``seed/joint_states`` frames stamped start + k / fps (header stamp = log
time), and ``control_label`` gets the clip's label whenever it changes. Clips
follow one another after ``gap_s`` of silence, longer than the node's
seed timeout, so each starts a fresh seed track. The skeleton goes beside the
data as ``skeleton.json`` (what ``motion-synth prepare`` reads a bag with).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from motion_synth_node import skeleton_messages as sm
from motion_synth_node.bag import storage
from motion_synth_node.data.rosbag import MAX_GAP_S
from motion_synth_node.errors import MotionSynthError

SEED_POSE_ARRAY = '/seed/pose_array'
SEED_JOINT_STATES = '/seed/joint_states'
CONTROL_LABEL = '/control_label'


@dataclass
class ExportSummary:
    """What was written: the bag, its frames and label changes, and the span of time in seconds."""

    path: Path
    storage: str
    clips: int
    frames: int
    labels: list[tuple[float, str]]
    start_s: float
    end_s: float


def clip_frames(clip, min_seconds: float) -> np.ndarray:
    """Return (F, J, 3): the clip once, a cyclic clip continued until at least ``min_seconds``."""
    from motion_synth_node.data.timeline import ClipLoop

    count = clip.num_frames
    if clip.cyclic:
        count = max(count, int(np.ceil(min_seconds * clip.fps)))
    loop = ClipLoop(clip, loop=clip.cyclic)
    return np.stack([loop.next() for _ in range(count)])


def _topic(namespace: str, name: str) -> str:
    namespace = namespace.strip('/')
    return f'/{namespace}{name}' if namespace else name


def export_clips(clips, out, storage_name: str = 'mcap', pose_array: bool = True, joint_states: bool = True,
                 min_seconds: float = 6.0, gap_s: float = 2.0, start_s: float | None = None,
                 namespace: str = '', frame_id: str = 'world', overwrite: bool = False) -> ExportSummary:
    """Write ``clips`` (one skeleton) as a bag at ``out`` (see the module doc); ``start_s``: first stamp."""
    if not clips:
        raise MotionSynthError('no clips to export')
    if not (pose_array or joint_states):
        raise MotionSynthError('nothing to write: enable PoseArray and/or JointState')
    # the reader parts a stream where a step is over MAX_GAP_S and 10 median steps (data.rosbag._parts)
    shortest = max(MAX_GAP_S, 10.0 / min(float(clip.fps) for clip in clips))
    if len(clips) > 1 and gap_s <= shortest:
        raise MotionSynthError(f'a gap of {gap_s:g} s between clips is too short: over {shortest:g} s '
                               f'(over {MAX_GAP_S:g} s and 10 frames of the slowest clip) parts them into '
                               'takes when read back and starts a fresh seed track in the node; shorter, '
                               'the clips are joined by a jump or read as one take')
    skeleton = clips[0].skeleton
    for clip in clips[1:]:
        if clip.skeleton.joint_names != skeleton.joint_names:
            raise MotionSynthError(f'{clip.source}: another skeleton than {clips[0].source}; '
                                   'export them apart')
    types = storage.bag_message_types()
    store = storage.typestore()
    names = sm.joint_state_names(skeleton)
    string_type = store.types[sm.STRING]
    start_s = float(time.time() if start_s is None else start_s)
    writer = storage.create_writer(out, storage_name, overwrite=overwrite)
    frames_written, labels = 0, []
    with writer:
        writer.set_custom_data('motion_synth_node.skeleton', json.dumps(skeleton.to_dict()))
        seed_qos = storage.qos_profile(reliable=True, depth=10)
        poses = storage.add_topic(writer, _topic(namespace, SEED_POSE_ARRAY), sm.POSE_ARRAY, seed_qos) \
            if pose_array else None
        joints = storage.add_topic(writer, _topic(namespace, SEED_JOINT_STATES), sm.JOINT_STATE, seed_qos) \
            if joint_states else None
        control = storage.add_topic(writer, _topic(namespace, CONTROL_LABEL), sm.STRING,
                                    storage.qos_profile(reliable=True, depth=10))
        now = start_s
        for clip in clips:
            if not labels or labels[-1][1] != clip.label:
                stamp_ns = int(round(now * 1e9))
                writer.write(control, stamp_ns, store.serialize_cdr(string_type(data=clip.label), sm.STRING))
                labels.append((now, clip.label))
            frames = clip_frames(clip, min_seconds)
            for index, frame in enumerate(frames):
                seconds = now + index / clip.fps
                stamp = sm.seconds_to_time(types, seconds)
                stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
                if poses is not None:
                    message = sm.build_pose_array(types, frame, stamp, frame_id)
                    writer.write(poses, stamp_ns, store.serialize_cdr(message, sm.POSE_ARRAY))
                if joints is not None:
                    message = sm.build_joint_state(types, frame, names, stamp, frame_id)
                    writer.write(joints, stamp_ns, store.serialize_cdr(message, sm.JOINT_STATE))
            frames_written += len(frames)
            end = now + (len(frames) - 1) / clip.fps
            now = end + gap_s
    Path(out, 'skeleton.json').write_text(json.dumps({**skeleton.to_dict(), 'fps': clips[0].fps}, indent=1))
    return ExportSummary(Path(out), storage_name, len(clips), frames_written, labels, start_s, end)
