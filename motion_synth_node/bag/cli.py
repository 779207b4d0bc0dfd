"""``motion-synth bag export|eval|play|record``: rosbag2 recordings in, out and scored."""
from __future__ import annotations

from pathlib import Path

from motion_synth_node.cli import AT_LEAST_ONE, NON_NEGATIVE, POSITIVE, output_folder
from motion_synth_node.errors import MotionSynthError
from motion_synth_node.synthesizer import BLEND_S


def register(subparsers):
    """Add ``motion-synth bag`` and its subcommands."""
    parser = subparsers.add_parser(
        'bag', help='rosbag2 recordings: export clips, replay and score a bag, play and record live',
        description="Work with rosbag2 bags (mcap or sqlite3) of the node's topics, without ROS 2 tools.")
    commands = parser.add_subparsers(dest='bag_command', metavar='BAG_COMMAND')
    parser.set_defaults(func=lambda args: parser.print_help() or 2)

    export = commands.add_parser(
        'export', help='write clips as a bag of seed topics that `ros2 bag play` feeds the node with',
        description='Write clips (a motion file, a folder of them, a glob or "pybullet") as a rosbag2 bag: '
                    "seed/pose_array and seed/joint_states at the clips' real timing, control_label when "
                    'the label changes, skeleton.json beside the data.')
    export.add_argument('source', nargs='+', metavar='CLIP_OR_DATASET',
                        help='motion files, folders, globs, `pybullet`, or one data config YAML '
                             '(its sources, labels and BVH scale, as `motion-synth data prepare` reads them)')
    export.add_argument('--split', choices=('train', 'val', 'test'),
                        help='with a data config: only the clips (or time-cut parts) of this split')
    export.add_argument('out', metavar='OUT', help='bag folder to create')
    export.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap', help='default: mcap')
    export.add_argument('--label', action='append', default=[], metavar='LABEL',
                        help='only clips with this label (repeatable)')
    export.add_argument('--min-seconds', type=NON_NEGATIVE, default=6.0,
                        help='cyclic clips are continued (travel carried on) to at least this long '
                             '(default 6)')
    export.add_argument('--gap', type=NON_NEGATIVE, default=2.0,
                        help='seconds of silence between clips, over 0.5 (default 2)')
    export.add_argument('--start-time', type=float, help='stamp of the first frame, s since the epoch '
                                                        '(default: now)')
    export.add_argument('--namespace', default='', help='topic namespace (default: none)')
    export.add_argument('--frame-id', default='world')
    export.add_argument('--no-joint-states', action='store_true', help='write seed/pose_array only')
    export.add_argument('--no-pose-array', action='store_true', help='write seed/joint_states only')
    export.add_argument('--overwrite', action='store_true', help='replace OUT if it exists')
    export.set_defaults(func=run_export)

    evaluate = commands.add_parser(
        'eval', help='replay a bag offline through the synthesizer and score it (Markdown report)',
        description='Replay the seed stream and controls of BAG through the synthesizer at the recorded '
                    'timing (faster than real time, deterministic), score each prediction against what '
                    "really happened next, score the node's recorded output (synthesized/*) if the bag "
                    'holds it, and write results.json, report.md and plots to --out.')
    evaluate.add_argument('bag', metavar='BAG')
    evaluate.add_argument('--checkpoint', default='',
                          help="model ('' = the shipped default, 'zero_velocity' = the baseline)")
    evaluate.add_argument('--out', metavar='DIR', type=output_folder,
                          help='output directory (default: out/bag_eval/<bag name>)')
    evaluate.add_argument('--seed-topic', help='the seed topic (default: */seed/pose_array, else '
                                               '*/seed/joint_states, else the only skeleton topic)')
    evaluate.add_argument('--frame-id', metavar='FRAME',
                          help="the node's frame_id: skeleton messages in another frame are dropped, as "
                               "the node drops them (default: the frame most of the topic's messages carry)")
    evaluate.add_argument('--stride', type=POSITIVE,
                          help="seconds of bag time between horizons "
                               "(default: the model's horizon, as the node)")
    evaluate.add_argument('--random-seed', type=int, default=0, help="seed of the model's noise (default 0)")
    evaluate.add_argument('--blend-s', type=NON_NEGATIVE, default=BLEND_S,
                          help=f"as the node's blend_s (default {BLEND_S:g}): input-seeded horizons ease in "
                               "from the previous output; 0 scores the model's raw predictions")
    evaluate.add_argument('--threads', type=AT_LEAST_ONE, default=1, help='torch threads (default 1)')
    evaluate.set_defaults(func=run_eval)

    play = commands.add_parser(
        'play', help="publish a bag's topics through rclpy at the recorded rate",
        description='Publish the messages of BAG at their recorded timing (serialized, no conversion), '
                    'with the QoS they were recorded with.')
    play.add_argument('bag', metavar='BAG')
    play.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1)')
    play.add_argument('--loop', action='store_true', help='start again at the end')
    play.add_argument('--start-offset', type=NON_NEGATIVE, default=0.0,
                      help='skip this many seconds of the bag')
    play.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics (default: all)')
    play.add_argument('--clock', nargs='?', type=POSITIVE, const=100.0, default=None, metavar='HZ',
                      help='publish /clock (rosgraph_msgs/Clock) at HZ (default 100) for use_sim_time nodes')
    play.add_argument('--wait-for-subscribers', type=NON_NEGATIVE, default=0.0, metavar='SECONDS',
                      help='wait up to SECONDS for every topic to have --min-subscribers before starting')
    play.add_argument('--min-subscribers', type=AT_LEAST_ONE, default=1, metavar='N',
                      help='subscribers per topic to wait for (default 1)')
    play.set_defaults(func=run_play)

    record = commands.add_parser(
        'record', help='write chosen topics to a bag (mcap by default)',
        description='Subscribe to TOPICS and write every message, serialized as received, to the bag OUT '
                    'until SIGINT or --duration. Topic types are discovered on the ROS graph.')
    record.add_argument('out', metavar='OUT')
    record.add_argument('--topics', nargs='+', required=True, metavar='TOPIC[:TYPE]',
                        help='topics to record; TYPE (pkg/msg/Name) skips waiting for a publisher')
    record.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    record.add_argument('--duration', type=POSITIVE, help='stop after this many seconds')
    record.add_argument('--discovery-timeout', type=POSITIVE, default=10.0,
                        help='seconds to wait for the topics to appear (default 10)')
    record.add_argument('--use-sim-time', action='store_true', help='log times from /clock')
    record.add_argument('--overwrite', action='store_true')
    record.set_defaults(func=run_record)


def run_export(args) -> int:
    """Handle ``motion-synth bag export``."""
    from motion_synth_node.bag.export import export_clips

    clips = _export_clips(args.source, args.split)
    if args.label:
        clips = [clip for clip in clips if clip.label in args.label]
        if not clips:
            raise MotionSynthError(f'no clip labelled {", ".join(args.label)}')
    summary = export_clips(clips, args.out, args.storage, pose_array=not args.no_pose_array,
                           joint_states=not args.no_joint_states, min_seconds=args.min_seconds,
                           gap_s=args.gap, start_s=args.start_time, namespace=args.namespace,
                           frame_id=args.frame_id, overwrite=args.overwrite)
    print(f'wrote {summary.path} ({summary.storage}): {summary.clips} clips, {summary.frames} frames, '
          f'{summary.end_s - summary.start_s:.1f} s, '
          f'labels {" -> ".join(label for _, label in summary.labels)}')
    return 0


def _export_clips(sources: list[str], split: str | None) -> list:
    """Clips to export: loaded from ``sources``, or through a data config (then optionally one split)."""
    from motion_synth_node.data import load_clips
    from motion_synth_node.data.config import load_data_config
    from motion_synth_node.data.splits import split_clips

    if len(sources) == 1 and Path(sources[0]).suffix in ('.yaml', '.yml'):
        config = load_data_config(sources[0])
        clips = load_clips(config['sources'], labels=config['labels'], bvh_scale=config['bvh_scale'],
                           rosbag_topic=config['rosbag_topic'])
        if split is None:
            return clips
        chosen = split_clips(clips, config)[split]
        if not chosen:
            raise MotionSynthError(f'split {split!r} of {sources[0]} holds no clip')
        return chosen
    if split is not None:
        raise MotionSynthError('--split needs a data config (a .yaml) as the only source')
    return load_clips(sources)


def run_eval(args) -> int:
    """Handle ``motion-synth bag eval``."""
    import torch

    from motion_synth_node.bag.evaluate import evaluate_bag
    from motion_synth_node.synthesizer import load_synthesis_predictor

    torch.set_num_threads(max(1, args.threads))
    predictor = load_synthesis_predictor(args.checkpoint)
    out = Path(args.out) if args.out else Path('out', 'bag_eval', Path(args.bag).resolve().name)
    results = evaluate_bag(args.bag, predictor, out, stride_s=args.stride, seed_topic=args.seed_topic,
                           random_seed=args.random_seed, model_name=args.checkpoint or 'shipped default',
                           blend_s=args.blend_s, frame_id=args.frame_id)
    for line in results['problems']:
        print(f'warning: {line}')
    model = (results.get('predictions') or {}).get('model')
    if model:
        print('MPJPE (mm) ' + ', '.join(f'{key.split("@")[1]} {value:.0f}' for key, value in model.items()
                                        if key.startswith('mpjpe_mm@')))
    stream = (results.get('recorded_output') or {}).get('stream') or {}
    if 'mpjpe_mm_mean' in stream:
        print(f'recorded output {stream["topic"]}: MPJPE mean {stream["mpjpe_mm_mean"]:.0f} mm '
              f'over {stream["scored"]} frames')
    print(f'report: {out / "report.md"}')
    return 0


def run_play(args) -> int:
    """Handle ``motion-synth bag play``."""
    from motion_synth_node.bag.live import play_bag

    return play_bag(args.bag, rate=args.rate, loop=args.loop, start_offset_s=args.start_offset,
                    topics=args.topics, clock_hz=args.clock, wait_for_subscribers_s=args.wait_for_subscribers,
                    min_subscribers=args.min_subscribers)


def run_record(args) -> int:
    """Handle ``motion-synth bag record``."""
    from motion_synth_node.bag.live import record_bag

    return record_bag(args.out, args.topics, storage_name=args.storage, duration_s=args.duration,
                      discovery_timeout_s=args.discovery_timeout, use_sim_time=args.use_sim_time,
                      overwrite=args.overwrite)
