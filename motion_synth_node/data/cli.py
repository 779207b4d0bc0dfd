"""``motion-synth data inspect PATH...`` and ``motion-synth data prepare CONFIG [--out DIR]``."""
from __future__ import annotations

import sys
from pathlib import Path

from motion_synth_node.cli import POSITIVE, output_folder

DEFAULT_OUT = Path('data') / 'prepared'


def register(subparsers) -> None:
    """Add the ``data`` subcommand with ``inspect`` and ``prepare``."""
    parser = subparsers.add_parser('data', help='inspect motion files; prepare the dataset training reads',
                                   description='Motion data: inspect files, prepare datasets.')
    commands = parser.add_subparsers(dest='data_command', metavar='COMMAND')
    inspect = commands.add_parser(
        'inspect', help='print skeleton, fps, frames, duration and label of motion files',
        description='Print skeleton, frame rate, frames, duration, label and take of each motion file '
                    '(DeepMimic .txt, .bvh, .csv/.npz + skeleton JSON). A folder expands to the motion '
                    'files in it; the word "pybullet" to every humanoid clip shipped with pybullet.')
    inspect.add_argument('paths', nargs='+', metavar='PATH', help='file, folder, glob, or pybullet')
    inspect.add_argument('--bvh-scale', type=POSITIVE, default=None, metavar='M',
                         help='metres per BVH unit (default: guessed from the skeleton size)')
    inspect.add_argument('--topic', default=None, help='skeleton topic of rosbag2 recordings')
    inspect.add_argument('--joints', action='store_true', help='list every joint with its parent')
    inspect.add_argument('--json', action='store_true', help='print one JSON list of per-file facts instead')
    inspect.set_defaults(func=run_inspect)
    prepare = commands.add_parser(
        'prepare', help='write the prepared dataset (windows, splits, normaliser) training reads',
        description='Load, resample, split, window, canonicalise and mirror the clips of a data config '
                    '(config/data/*.yaml); write DIR/dataset.safetensors + DIR/dataset.json.')
    prepare.add_argument('config', metavar='CONFIG', help='data config YAML, e.g. config/data/pybullet.yaml')
    prepare.add_argument('--out', metavar='DIR', default=None, type=output_folder,
                         help=f'output directory (default: {DEFAULT_OUT}/<config name>)')
    prepare.add_argument('--set', dest='overrides', action='append', default=[], metavar='KEY=VALUE',
                         help='override a config value (YAML), e.g. stride=2 or split.seed=1; repeatable')
    prepare.add_argument('--no-progress', action='store_true', help='no progress bar')
    prepare.set_defaults(func=run_prepare)
    parser.set_defaults(func=lambda args: parser.print_help() or 2)


def _describe_skeleton(skeleton, joints: bool) -> list[str]:
    names = skeleton.joint_names
    heading = (f'{names[skeleton.heading_joints[0]]}/{names[skeleton.heading_joints[1]]}'
               if skeleton.heading_joints else 'none (yaw not removed)')
    lines = [f'  skeleton: {skeleton.num_joints} joints, {len(skeleton.bones)} bones, '
             f'{len(skeleton.mirror_pairs)} left/right pairs, heading from {heading}']
    if joints:
        for index, (name, parent) in enumerate(zip(names, skeleton.parents, strict=True)):
            lines.append(f'    {index:3d} {name:<24} parent {names[parent] if parent >= 0 else "-"}')
    else:
        lines.append(f'  joints: {", ".join(names)}')
    return lines


def _summary(path, clip, bvh_scale) -> dict:
    """Return the JSON-able facts ``inspect`` reports about one clip."""
    entry = {'path': str(path), 'label': clip.label, 'take': clip.take, 'cyclic': clip.cyclic,
             'fps': clip.fps, 'frames': clip.num_frames, 'duration_s': round(clip.duration, 6),
             'height_range_m': [round(float(clip.positions[..., 2].min()), 4),
                                round(float(clip.positions[..., 2].max()), 4)],
             'root_travel_m': round(float(((clip.positions[-1, 0, :2] - clip.positions[0, 0, :2]) ** 2).sum()
                                          ** 0.5), 4),
             'skeleton': clip.skeleton.to_dict()}
    if path.suffix.lower() == '.bvh':
        from motion_synth_node.data.bvh import bvh_scale_guess
        scale, name = (bvh_scale, 'given') if bvh_scale else bvh_scale_guess(path)
        entry['bvh_units'] = {'metres_per_unit': scale, 'unit': name}
    return entry


def _print_clip(path, clip, entry: dict, joints: bool, same_skeleton: bool) -> None:
    """Print one clip of ``data inspect`` (its :func:`_summary` ``entry``; the skeleton unless as above)."""
    print(path)
    units = entry.get('bvh_units')
    units = f', BVH units: {units["metres_per_unit"]:g} m/unit ({units["unit"]})' if units else ''
    print(f'  label: {clip.label}  take: {clip.take}  cyclic: {"yes" if clip.cyclic else "no"}')
    print(f'  fps: {clip.fps:g}  frames: {clip.num_frames}  duration: {clip.duration:.3f} s{units}')
    low, high = entry['height_range_m']
    print(f'  height range: {low:.3f} .. {high:.3f} m; root travel: {entry["root_travel_m"]:.3f} m')
    lines = ['  skeleton: same as above'] if same_skeleton else _describe_skeleton(clip.skeleton, joints)
    print('\n'.join(lines))


def run_inspect(args) -> int:
    """Handle ``motion-synth data inspect``; exit 1 if any file could not be read."""
    import json

    from motion_synth_node.data.loaders import expand_sources, load_takes
    from motion_synth_node.errors import MotionDataError

    files = expand_sources(args.paths)
    clips, entries, failures, shown = [], [], 0, None
    for path in files:
        try:
            takes = load_takes(path, bvh_scale=args.bvh_scale, rosbag_topic=args.topic)
        except MotionDataError as error:
            entries.append({'path': str(path), 'error': str(error)})
            print(f'{path}\n  error: {error}', file=sys.stderr)
            failures += 1
            continue
        except Exception as error:  # noqa: BLE001 - a loader bug on one file must not hide the others
            message = f'{path}: unexpected {type(error).__name__}: {error} (please report this file)'
            entries.append({'path': str(path), 'error': message})
            print(f'{path}\n  error: {message}', file=sys.stderr)
            failures += 1
            continue
        for clip in takes:                # a bag may hold several takes (gaps, jumps, label changes)
            clips.append(clip)
            entries.append(_summary(path, clip, args.bvh_scale))
            if not args.json:
                _print_clip(path, clip, entries[-1], args.joints, same_skeleton=clip.skeleton == shown)
                shown = clip.skeleton
    if args.json:
        print(json.dumps(entries, indent=1))
    elif clips:
        labels = sorted({clip.label for clip in clips})
        skeletons = len({(c.skeleton.joint_names, c.skeleton.parents) for c in clips})
        total = sum(clip.duration for clip in clips)
        print(f'\n{len(clips)} clips, {total:.1f} s, {len(labels)} labels: {", ".join(labels)}')
        print(f'{skeletons} distinct skeleton{"s" if skeletons != 1 else ""}'
              + (' (a dataset needs one: prepare will refuse mixed skeletons)' if skeletons > 1 else ''))
    if failures:
        print(f'{failures} of {len(files)} files could not be read', file=sys.stderr)
    return 1 if failures else 0


def run_prepare(args) -> int:
    """Handle ``motion-synth data prepare``."""
    from motion_synth_node.data.config import apply_overrides, load_data_config
    from motion_synth_node.data.prepared import prepare_dataset

    out = Path(args.out) if args.out else DEFAULT_OUT / Path(args.config).stem
    config = apply_overrides(load_data_config(args.config), args.overrides)
    dataset = prepare_dataset(config, progress=not args.no_progress)
    dataset.save(out)
    print(f'wrote {out}/dataset.safetensors and {out}/dataset.json')
    print(f'  {dataset.skeleton.num_joints} joints, {len(dataset.label_names)} labels, {dataset.fps:g} fps, '
          f'windows of {dataset.window_frames} frames ({dataset.seed_frames} seed + '
          f'{dataset.rollout_windows} x {dataset.future_frames} future)')
    for name, windows in dataset.splits.items():
        takes = dataset.meta['split'][name]['takes']
        print(f'  {name}: {len(windows)} windows ({int(windows.mirrored.sum())} mirrored) from '
              f'{len(takes)} takes')
    for note in dataset.meta['split'].get('notes', []):
        print(f'  note: {note}')
    return 0
