"""``motion-synth demo --out DIR``: the node, a seed publisher and a client, end to end, as a GIF.

Starts the installed ``motion_synth_node`` executable (the shipped default
model unless ``--checkpoint``) and the ``seed_publisher`` as real processes
(the seed: ``--seed-clip``, else the pybullet clip of ``--seed-label`` for a
model of the pybullet skeleton, else real frames of that label from the
model's own motion database, written to ``DIR/seed_clip.npz``), listens to ``synthesized/pose_array`` like any
client, switches through a few labels on ``control_label`` once the seed has
stopped, and writes what was streamed:

- ``DIR/motion.gif``: a 3D stick figure (camera follows the root), with time,
  label and phase in the title;
- ``DIR/summary.json`` (also printed): rate, jitter, stamp regularity,
  frames, the label timeline and per-label motion statistics;
- ``DIR/frames.npz`` (receive times, stamps, positions), ``DIR/node.log``,
  ``DIR/seed_publisher.log``.
"""
from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np

from motion_synth_node import skeleton_messages
from motion_synth_node.cli import POSITIVE, output_folder
from motion_synth_node.errors import MotionSynthError
from motion_synth_node.ros_client import BackgroundNode, executable, start_process_group, stop_process_group
from motion_synth_node.shutdown_signal import ShutdownSignal

DEFAULT_LABELS = 'walk,run,jump'
# A frame whose root velocity is this far off the phase's median root velocity is a jump: the output
# re-anchoring onto a new input track (the seed's own world placement), at once or eased in fast.
JUMP_SPEED_M_S = 5.0


def register(subparsers):
    """Add ``motion-synth demo``."""
    parser = subparsers.add_parser(
        'demo', help='run the node with a seed publisher, switch labels, write a GIF and a summary',
        description='Run motion_synth_node (default model) and seed_publisher, listen to '
                    'synthesized/pose_array, switch labels, and write DIR/motion.gif and DIR/summary.json.')
    parser.add_argument('--out', default='out/demo', metavar='DIR', type=output_folder,
                        help='output directory (default: out/demo)')
    parser.add_argument('--checkpoint', default='', help="model checkpoint ('' = the shipped default)")
    parser.add_argument('--labels', default=DEFAULT_LABELS,
                        help='labels to switch through after the seed, comma-separated '
                             f'(default: {DEFAULT_LABELS})')
    parser.add_argument('--seed-seconds', type=POSITIVE, default=4.0,
                        help='seconds of real seed input before the labels (default: 4)')
    parser.add_argument('--seed-label', default='',
                        help="label of the seed input ('' = walk if the model has it, else its first label)")
    parser.add_argument('--seed-clip', default='', metavar='FILE',
                        help="motion file to seed with, of the model's skeleton (default: the pybullet clip "
                             'of --seed-label for a pybullet-skeleton model, else real frames of that label '
                             "from the model's motion database)")
    parser.add_argument('--label-seconds', type=POSITIVE, default=6.0, help='seconds per label (default: 6)')
    parser.add_argument('--gif-fps', type=POSITIVE, default=10.0, help='GIF frame rate (default: 10)')
    parser.add_argument('--startup-timeout', type=POSITIVE, default=60.0,
                        help='seconds to wait for the first frame (default: 60)')
    parser.set_defaults(func=run_demo)


def seed_input(predictor, label: str, clip_path: str, out: Path) -> tuple[str, str]:
    """Return (seed label, motion file for the seed publisher; '' = its pybullet clip of the label).

    MotionSynthError where the seed cannot fit the model: a ``clip_path`` of another skeleton, or a
    model of another skeleton than pybullet's with no motion database of ``label`` to seed from.
    """
    from motion_synth_node.data import pybullet_clip_paths
    from motion_synth_node.data.deepmimic import humanoid_skeleton
    from motion_synth_node.data.labels import label_from_path
    from motion_synth_node.data.positions import save_positions
    from motion_synth_node.seed_publisher import find_clip

    names = list(predictor.skeleton.joint_names)
    label = label or ('walk' if 'walk' in predictor.label_names else predictor.label_names[0])
    if label not in predictor.label_names:
        raise MotionSynthError(f'unknown seed label {label!r}; the model has: '
                               f'{", ".join(predictor.label_names)}')
    if clip_path:
        clip = find_clip(clip_path, label)
        if list(clip.skeleton.joint_names) != names:
            raise MotionSynthError(f'{clip_path}: its skeleton ({clip.skeleton.num_joints} joints: '
                                   f'{", ".join(clip.skeleton.joint_names[:4])}, ...) is not the model\'s '
                                   f'({len(names)} joints: {", ".join(names[:4])}, ...)')
        return label, str(clip_path)
    if list(humanoid_skeleton().joint_names) == names \
            and any(label_from_path(path) == label for path in pybullet_clip_paths()):
        return label, ''                     # the seed publisher's own pybullet clip of the label
    db = getattr(predictor, 'motion_db', None)
    if db is None or not db.has_label(label):
        raise MotionSynthError(f"the model's skeleton ({len(names)} joints) is not the pybullet clips' "
                               f'and it holds no real {label} motion to seed with: give --seed-clip FILE '
                               'of its skeleton')
    return label, str(save_positions(db.first_clip(label), out / 'seed_clip.npz'))


class StreamListener(BackgroundNode):
    """An rclpy client: records synthesized/pose_array, publishes control labels."""

    def __init__(self):
        from geometry_msgs.msg import PoseArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        super().__init__('motion_synth_demo')
        self._string = String
        self._lock = threading.Lock()
        self.frames: list[tuple[float, float, np.ndarray]] = []     # (receive time, stamp, (J, 3))
        self.seed_times: list[float] = []                           # receive times of seed frames
        self.node.create_subscription(PoseArray, 'synthesized/pose_array', self._on_frame,
                                      QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.node.create_subscription(PoseArray, 'seed/pose_array', self._on_seed,
                                      QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.label_publisher = self.node.create_publisher(String, 'control_label', 10)

    def _on_frame(self, message):
        stamp = skeleton_messages.stamp_to_seconds(message.header.stamp)
        try:
            positions = skeleton_messages.pose_array_to_positions(message, None).astype(np.float32)
        except skeleton_messages.MessageError:
            return
        with self._lock:
            self.frames.append((time.monotonic(), stamp, positions))

    def _on_seed(self, message):
        with self._lock:
            self.seed_times.append(time.monotonic())

    def count(self) -> int:
        """Return the number of frames received so far."""
        with self._lock:
            return len(self.frames)

    def publish_label(self, label: str):
        """Publish ``label`` on control_label."""
        self.label_publisher.publish(self._string(data=label))


def run_demo(args) -> int:
    """Handle ``motion-synth demo``."""
    from motion_synth_node.synthesizer import load_synthesis_predictor

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    labels = [label.strip() for label in args.labels.split(',') if label.strip()]
    node_args = ['--ros-args', '-p', f'checkpoint:={args.checkpoint}'] if args.checkpoint else []
    # Ctrl-C (once or twice) ends the schedule early; what was received is still written
    ShutdownSignal(interrupt=True)
    listener = StreamListener()
    node = start_process_group(executable('motion_synth_node') + node_args, out / 'node.log')
    seeder = None
    schedule = []                      # (phase name, start receive time)
    try:                  # the client closes last: where Fast DDS can deadlock (ros_teardown)
        try:
            predictor = load_synthesis_predictor(args.checkpoint)   # labels, skeleton (while the node starts)
            unknown = [label for label in labels if label not in predictor.label_names]
            if unknown:
                raise MotionSynthError(f'unknown labels {", ".join(unknown)}; the model has: '
                                       f'{", ".join(predictor.label_names)}')
            seed_label, seed_clip = seed_input(predictor, args.seed_label, args.seed_clip, out)
            # start the clip once both the node and this client are matched (DDS drops earlier messages)
            seed_args = ['--ros-args', '-p', f'label:={seed_label}', '-p',
                         f'seed_duration_s:={args.seed_seconds}', '-p', 'min_subscribers:=2'] \
                + (['-p', f'clip:={seed_clip}'] if seed_clip else [])
            deadline = time.monotonic() + args.startup_timeout
            while listener.count() == 0:
                if node.poll() is not None or time.monotonic() > deadline:
                    raise MotionSynthError('the node streamed nothing; see ' + str(out / 'node.log') + ':\n'
                                           + (out / 'node.log').read_text()[-2000:])
                time.sleep(0.05)
            schedule.append(('start (stored seed window)', listener.frames[0][0]))
            source = seed_clip or 'pybullet clip'
            print(f'node streaming; seeding it with real {seed_label} motion ({source}) for '
                  f'{args.seed_seconds:g} s', flush=True)
            seeder = start_process_group(executable('seed_publisher') + seed_args, out / 'seed_publisher.log')
            deadline = time.monotonic() + args.startup_timeout
            while not listener.seed_times:
                if seeder.poll() is not None or time.monotonic() > deadline:
                    raise MotionSynthError('the seed publisher published nothing; see '
                                           + str(out / 'seed_publisher.log'))
                time.sleep(0.02)
            schedule.append((f'{seed_label} (seed input)', listener.seed_times[0]))
            time.sleep(args.seed_seconds + 0.5)
            for label in labels:
                print(f'label -> {label}', flush=True)
                listener.publish_label(label)
                schedule.append((label, time.monotonic()))
                time.sleep(args.label_seconds)
            end = time.monotonic()
        except KeyboardInterrupt:
            end = time.monotonic()
            print('interrupted: stopping the node and the seed publisher', flush=True)
        finally:
            codes = {'seed_publisher': stop_process_group(seeder) if seeder else None,
                     'motion_synth_node': stop_process_group(node)}
        if schedule:
            write_outputs(out, listener, end, schedule, predictor, codes, args)
    finally:
        listener.close()
    return 0


def write_outputs(out: Path, listener: StreamListener, end: float, schedule, predictor, codes, args):
    """Write DIR/frames.npz, motion.gif and summary.json of the frames received until ``end``."""
    frames = [frame for frame in listener.frames if frame[0] <= end]
    if len(frames) < 2:
        raise MotionSynthError('too few frames received to make a demo')
    summary = summarize(frames, schedule, predictor, codes, args)
    summary['seed_frames_sent'] = len(listener.seed_times)
    summary['realism'] = label_realism(frames, schedule, predictor, summary['rate_hz_stamps'])
    received = np.array([f[0] for f in frames]) - frames[0][0]
    np.savez_compressed(out / 'frames.npz', receive_time_s=received, stamp_s=np.array([f[1] for f in frames]),
                        positions=np.stack([f[2] for f in frames]))
    write_gif(out / 'motion.gif', frames, schedule, predictor.skeleton, fps=args.gif_fps,
              stream_fps=summary['rate_hz_stamps'])
    (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    print(json.dumps(summary, indent=2))
    print(f'wrote {out / "motion.gif"} and {out / "summary.json"}')


def _phase(schedule, received: float) -> str:
    current = schedule[0][0]
    for label, start in schedule:
        if received >= start:
            current = label
    return current


def summarize(frames, schedule, predictor, exit_codes, args) -> dict:
    """Return rate, jitter, stamp regularity and per-label motion statistics of the received frames.

    ``stamp_step_max_error`` is the largest distance of a stamp step from the
    1/fps grid; ``frames_missing`` counts grid slots with no frame (the node
    skips the frames whose time has passed when it got no CPU for a while).

    Per phase, ``root_travel_m`` (net ground displacement of the root) and
    ``mean_joint_speed_m_s`` leave out jumps (``jumps`` frames, ``jump_m`` metres
    of root displacement): frames whose root velocity is over JUMP_SPEED_M_S
    off the phase's median, where the output re-anchors onto the seed's placement.
    """
    received = np.array([f[0] for f in frames])
    stamps = np.array([f[1] for f in frames])
    positions = np.stack([f[2] for f in frames])                        # (F, J, 3)
    intervals = np.diff(received)
    stamp_steps = np.diff(stamps)
    stream_fps = float(np.median(1.0 / stamp_steps))
    grid_steps = np.maximum(np.round(stamp_steps * stream_fps), 1.0)              # frames per step
    grid_error = np.abs(stamp_steps - grid_steps / stream_fps)                   # s off the 1/fps grid
    phases = []
    for index, (label, start) in enumerate(schedule):
        stop = schedule[index + 1][1] if index + 1 < len(schedule) else received[-1] + 1e-9
        mask = (received >= start) & (received < stop)
        chunk = positions[mask]
        if len(chunk) < 2:
            phases.append({'label': label, 'frames': int(mask.sum())})
            continue
        steps = np.diff(chunk, axis=0)                                            # (F-1, J, 3) m/frame
        root_steps = steps[:, 0, :2]                                              # (F-1, 2)
        off = np.linalg.norm(root_steps - np.median(root_steps, axis=0), axis=-1) * stream_fps
        moving = off <= JUMP_SPEED_M_S                                            # (F-1,) not a jump
        speed = np.linalg.norm(steps[moving], axis=-1).mean(axis=1)               # (F',) m/frame
        phases.append({
            'label': label,
            'start_s': round(float(start - received[0]), 3),
            'frames': int(mask.sum()),
            'root_travel_m': round(float(np.linalg.norm(root_steps[moving].sum(axis=0))), 3),
            'mean_joint_speed_m_s': round(float(speed.mean() * stream_fps), 3) if speed.size else 0.0,
            'root_height_m': round(float(chunk[:, 0, 2].mean()), 3),
            'jumps': int((~moving).sum()),
            'jump_m': round(float(np.linalg.norm(root_steps[~moving], axis=-1).sum()), 3),
        })
    return {
        'frames': int(len(frames)),
        'duration_s': round(float(received[-1] - received[0]), 3),
        'joints': int(positions.shape[1]),
        'rate_hz_received': round(float((len(frames) - 1) / (received[-1] - received[0])), 3),
        'rate_hz_stamps': round(float(1.0 / np.median(stamp_steps)), 3),
        'jitter_ms': {
            'receive_interval_std': round(float(intervals.std() * 1e3), 3),
            'receive_interval_p95': round(float(np.percentile(intervals, 95) * 1e3), 3),
            'receive_interval_max': round(float(intervals.max() * 1e3), 3),
            'stamp_step_max_error': round(float(grid_error.max() * 1e3), 6),
        },
        'frames_missing': int((grid_steps - 1).sum()),
        'labels': phases,
        'model': {'name': getattr(predictor, 'name', type(predictor).__name__),
                  'checkpoint': args.checkpoint or 'shipped default',
                  'labels': list(predictor.label_names), 'fps': predictor.fps},
        'exit_codes': exit_codes,
    }


def label_realism(frames, schedule, predictor, stream_fps: float) -> dict:
    """Return per label phase how human the streamed frames are (``evaluation/realism.py`` definitions).

    On the last half of each label phase (after the switch has settled), from
    the frames received over ROS: ``pose_mm`` (median nearest-pose distance to
    the real training frames of the label), ``speed_ratio`` and
    ``pelvis_ratio`` (generated / real of the label). The real frames are the
    model's training data (its checkpoint's data config); ``error`` says why
    when they cannot be prepared here.
    """
    from motion_synth_node.errors import ConfigError, MotionDataError
    from motion_synth_node.evaluation.realism import frames_realism, reference_for_predictor

    try:
        reference = reference_for_predictor(predictor)
    except (MotionDataError, ConfigError, OSError) as error:
        return {'error': f'no real reference motion: {error}'}
    received = np.array([f[0] for f in frames])
    positions = np.stack([f[2] for f in frames])
    phases = []
    for index, (label, start) in enumerate(schedule):
        if label not in reference.speed:
            continue                                     # the stored seed / the seed input phases
        stop = schedule[index + 1][1] if index + 1 < len(schedule) else received[-1] + 1e-9
        chunk = positions[(received >= start) & (received < stop)]
        chunk = chunk[len(chunk) // 2:]
        if len(chunk) < 2:
            phases.append({'label': label, 'frames_measured': int(len(chunk))})
            continue
        values = frames_realism(chunk, label, reference, stream_fps)
        phases.append({'label': label, 'frames_measured': int(len(chunk)),
                       **{key: round(value, 3) for key, value in values.items()}})
    return {'measured_on': 'last half of each label phase, against the real training frames of the label',
            'labels': phases}


def write_gif(path: Path, frames, schedule, skeleton, fps: float = 10.0, stream_fps: float = 30.0):
    """Write the received frames as an animated GIF of a 3D stick figure (camera follows the root)."""
    from motion_synth_node.render import animate

    step = max(1, int(round(stream_fps / fps)))
    start = frames[0][0]
    titles = [f't = {received - start:5.1f} s   {_phase(schedule, received)}'
              for received, _, _ in frames[::step]]
    animate(path, np.stack([frame[2] for frame in frames]), skeleton, titles, every=step, gif_fps=fps)
