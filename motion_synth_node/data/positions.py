"""Bring your own data: joint positions in CSV or NPZ with a skeleton JSON beside them.

Skeleton JSON: ``<stem>.skeleton.json`` next to the data file, else
``skeleton.json`` in its folder::

    {"joint_names": ["pelvis", "spine", "head", "l_hip", "l_knee", "r_hip", "r_knee"],
     "parents": [-1, 0, 1, 0, 3, 0, 5],
     "fps": 30,                      # required unless the data has times or fps
     "scale": 1.0,                   # metres per unit (0.01 for centimetres)
     "up": "z", "forward": "x",      # source axes (default REP-103: z up, x forward)
     "mirror_pairs": [["l_hip", "r_hip"], ["l_knee", "r_knee"]],   # optional, else from names
     "heading_joints": ["l_hip", "r_hip"],                         # optional, else from names
     "label": "walk", "cyclic": false}                             # optional

CSV: a header row, then one row per frame; columns ``<joint>/x``,
``<joint>/y``, ``<joint>/z`` for every skeleton joint (``<joint>_x`` also
accepted; any order), optionally ``time`` (seconds). NPZ (read without
pickle): ``positions`` (T, J, 3) in skeleton order, optionally ``fps`` (scalar),
``times`` (T,), ``joint_names`` (J,) to check the order. Times that are not
evenly spaced are resampled linearly to their median step.
"""
from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path

import numpy as np

from motion_synth_node.config_file import is_number
from motion_synth_node.data.bvh import _AXES, axes_rotation
from motion_synth_node.data.clip import Clip
from motion_synth_node.data.labels import label_from_path, take_from_path
from motion_synth_node.data.timeline import interpolate, nominal_fps
from motion_synth_node.errors import MotionDataError
from motion_synth_node.json_file import read_json
from motion_synth_node.skeleton import Skeleton, heading_joints_from_names, mirror_pairs_from_names
from motion_synth_node.skeleton_messages import coordinate_names, split_coordinate_name

_SKELETON_KEYS = {'joint_names', 'parents', 'mirror_pairs', 'heading_joints', 'fps', 'scale', 'up',
                  'forward', 'label', 'cyclic', 'take'}


def skeleton_json_path(path: str | Path) -> Path:
    """Return the skeleton JSON that describes data file ``path``; MotionDataError if there is none."""
    path = Path(path)
    for candidate in (path.with_name(path.stem + '.skeleton.json'), path.with_name('skeleton.json')):
        if candidate.is_file():
            return candidate
    raise MotionDataError(f'{path}: no skeleton description beside it ({path.stem}.skeleton.json or '
                          'skeleton.json); see docs/data.md')


def _indices(value, names, where, what):
    """Joint names or indices -> indices; MotionDataError for unknown joints and non-joint entries."""
    if not isinstance(value, list | tuple):
        raise MotionDataError(f'{where}: {what} must be a list of joint names or indices, got {value!r}')
    result = []
    for item in value:
        if isinstance(item, str):
            if item not in names:
                raise MotionDataError(f'{where}: {what} names unknown joint {item!r}')
            result.append(names.index(item))
        elif isinstance(item, int) and not isinstance(item, bool):
            if not 0 <= item < len(names):
                raise MotionDataError(f'{where}: {what} joint index {item} is out of range for '
                                      f'{len(names)} joints')
            result.append(item)
        else:
            raise MotionDataError(f'{where}: {what} entries must be joint names or indices, got {item!r}')
    return result


def _pair(value, names, where, what):
    """Two joints (names or indices) -> a tuple of two indices; MotionDataError otherwise."""
    if not isinstance(value, list | tuple) or len(value) != 2:
        must = 'pairs of two joints' if what == 'mirror_pairs' else 'two joints'
        raise MotionDataError(f'{where}: {what} must be {must}, got {value!r}')
    return tuple(_indices(value, names, where, what))


def positive_number(value, where, what):
    """Return ``value`` as a float if it is a finite number > 0 (not a bool); MotionDataError otherwise."""
    if not is_number(value) or value <= 0:
        raise MotionDataError(f'{where}: {what} must be a positive number, got {value!r}')
    return float(value)


def _check_fields(path: Path, data: dict) -> dict:
    """Return the checked fps, scale, up, forward, label, cyclic and take of a skeleton JSON."""
    fields = {}
    for key in ('fps', 'scale'):
        if data.get(key) is not None:  # null: as if absent
            fields[key] = positive_number(data[key], path, key)
    for key in ('up', 'forward'):
        if key in data:
            value = data[key]
            if not isinstance(value, str) or value.strip().lower().lstrip('+-') not in _AXES:
                raise MotionDataError(f'{path}: {key} must be x, y or z with an optional sign, got {value!r}')
            fields[key] = value
    try:
        axes_rotation(fields.get('up', 'z'), fields.get('forward', 'x'))
    except MotionDataError as error:
        raise MotionDataError(f'{path}: {error}') from None
    for key in ('label', 'take'):
        if data.get(key) is not None:
            if not isinstance(data[key], str) or not data[key].strip():
                raise MotionDataError(f'{path}: {key} must be a non-empty string, got {data[key]!r}')
            fields[key] = data[key]
    if 'cyclic' in data:
        if not isinstance(data['cyclic'], bool):
            raise MotionDataError(f'{path}: cyclic must be true or false, got {data["cyclic"]!r}')
        fields['cyclic'] = data['cyclic']
    return fields


def read_skeleton_json(path: Path) -> tuple[Skeleton, dict]:
    """Return the Skeleton and the other fields (fps, scale, axes, label, cyclic) of a skeleton JSON."""
    data = read_json(path, 'skeleton JSON')
    if not isinstance(data, dict) or 'joint_names' not in data or 'parents' not in data:
        raise MotionDataError(f'{path}: a skeleton JSON needs "joint_names" and "parents"')
    unknown = set(data) - _SKELETON_KEYS
    if unknown:
        raise MotionDataError(f'{path}: unknown keys {sorted(unknown)}; known: {sorted(_SKELETON_KEYS)}')
    if not isinstance(data['joint_names'], list) or not data['joint_names'] \
            or not all(isinstance(n, str) for n in data['joint_names']):
        raise MotionDataError(f'{path}: joint_names must be a non-empty list of strings, '
                              f'got {data["joint_names"]!r}')
    names = list(data['joint_names'])
    if not isinstance(data['parents'], list) or not all(
            isinstance(p, int) and not isinstance(p, bool) for p in data['parents']):
        raise MotionDataError(f'{path}: parents must be a list of joint indices (-1 for the root), '
                              f'got {data["parents"]!r}')
    fields = _check_fields(path, data)
    if 'mirror_pairs' in data:
        if not isinstance(data['mirror_pairs'], list):
            raise MotionDataError(f'{path}: mirror_pairs must be a list of joint pairs, '
                                  f'got {data["mirror_pairs"]!r}')
        pairs = [_pair(pair, names, path, 'mirror_pairs') for pair in data['mirror_pairs']]
    else:
        pairs = mirror_pairs_from_names(names)
    guessed = 'heading_joints' not in data
    if guessed:
        heading = heading_joints_from_names(names, pairs)
    else:
        heading = _pair(data['heading_joints'], names, path, 'heading_joints') \
            if data['heading_joints'] else None
    try:
        skeleton = Skeleton(names, data['parents'], mirror_pairs=pairs, heading_joints=heading)
    except (ValueError, TypeError) as error:
        raise MotionDataError(f'{path}: bad skeleton: {error}') from None
    if guessed:
        fields['heading'] = 'guessed'
    return skeleton, fields


def _read_csv(path: Path, skeleton: Skeleton):
    try:
        with path.open(newline='') as handle:
            rows = list(csv.reader(handle))
    except (OSError, UnicodeDecodeError) as error:
        raise MotionDataError(f'{path}: cannot read: {error}') from None
    rows = [row for row in rows if any(cell.strip() for cell in row)]
    if not rows:
        raise MotionDataError(f'{path}: empty file (no header row)')
    header = [cell.strip() for cell in rows[0]]
    if len(rows) < 2:
        raise MotionDataError(f'{path}: the clip has no frames (header only)')
    columns, times_column = {}, None
    for index, name in enumerate(header):
        if name.lower() in ('time', 't', 'seconds'):
            times_column = index
            continue
        if name.lower() == 'frame':
            continue
        parsed = split_coordinate_name(name, separators='/' if '/' in name else '_')
        if parsed is None:
            raise MotionDataError(f'{path}: column {name!r} is not <joint>/x, <joint>/y, <joint>/z or time')
        joint, axis = parsed
        if joint not in skeleton.joint_names:
            raise MotionDataError(f'{path}: column {name!r} names unknown joint {joint!r}; '
                                  f'skeleton joints: {", ".join(skeleton.joint_names)}')
        if (skeleton.index(joint), axis) in columns:
            raise MotionDataError(f'{path}: column {name!r} repeats a coordinate')
        columns[(skeleton.index(joint), axis)] = index
    missing = sorted({skeleton.joint_names[j] for j in range(skeleton.num_joints) for a in range(3)
                      if (j, a) not in columns})
    if missing:
        raise MotionDataError(f'{path}: no columns for joints {missing}')
    for number, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise MotionDataError(f'{path}: line {number} has {len(row)} values, the header {len(header)} '
                                  '(truncated?)')
    try:
        table = np.array([[float(cell) for cell in row] for row in rows[1:]])
    except ValueError as error:
        raise MotionDataError(f'{path}: non-numeric value: {error}') from None
    positions = np.zeros((len(table), skeleton.num_joints, 3))
    for (joint, axis), index in columns.items():
        positions[:, joint, axis] = table[:, index]
    times = table[:, times_column] if times_column is not None else None
    return positions, times, None


def _read_npz(path: Path, skeleton: Skeleton):
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {key: archive[key] for key in archive.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise MotionDataError(f'{path}: cannot read NPZ (truncated or not an .npz?): {error}') from None
    if 'positions' not in arrays:
        raise MotionDataError(f'{path}: no "positions" array (found: {sorted(arrays)})')
    positions = arrays['positions']
    if not np.issubdtype(positions.dtype, np.number):
        raise MotionDataError(f'{path}: "positions" is not numeric ({positions.dtype})')
    if positions.ndim != 3 or positions.shape[2] != 3:
        raise MotionDataError(f'{path}: "positions" must be (T, J, 3), got {positions.shape}')
    if 'joint_names' in arrays:
        names = [str(n) for n in arrays['joint_names']]
        unknown = [n for n in names if n not in skeleton.joint_names]
        if unknown:
            raise MotionDataError(f'{path}: unknown joints {unknown}; skeleton joints: '
                                  f'{", ".join(skeleton.joint_names)}')
        if len(names) != positions.shape[1]:
            raise MotionDataError(f'{path}: {len(names)} joint_names for {positions.shape[1]} joints')
        if names != list(skeleton.joint_names):
            if sorted(names) != sorted(skeleton.joint_names):
                missing = sorted(set(skeleton.joint_names) - set(names))
                raise MotionDataError(f'{path}: no data for joints {missing}')
            positions = positions[:, [names.index(n) for n in skeleton.joint_names]]
    times = None
    if 'times' in arrays:
        times = arrays['times']
        if not np.issubdtype(times.dtype, np.number) or times.ndim != 1:
            raise MotionDataError(f'{path}: "times" must be numbers (T,), got {times.dtype} {times.shape}')
        times = times.astype(np.float64)
    fps = None
    if 'fps' in arrays:
        value = arrays['fps']
        if not np.issubdtype(value.dtype, np.number) or np.issubdtype(value.dtype, np.bool_) \
                or value.size != 1:
            raise MotionDataError(f'{path}: "fps" must be one positive number, got {value!r}')
        fps = positive_number(value.reshape(-1)[0].item(), path, '"fps"')
    return positions.astype(np.float64), times, fps


def load_positions(path: str | Path, label: str | None = None, take: str | None = None) -> Clip:
    """Load a CSV or NPZ of joint positions described by its skeleton JSON (see the module doc)."""
    path = Path(path)
    skeleton, fields = read_skeleton_json(skeleton_json_path(path))
    reader = _read_npz if path.suffix.lower() == '.npz' else _read_csv
    positions, times, fps = reader(path, skeleton)
    if positions.shape[0] == 0:
        raise MotionDataError(f'{path}: the clip has no frames')
    if 'heading' in fields and positions.shape[1] == skeleton.num_joints:
        # a guessed heading pair must not be degenerate in the data (first frame as the rest pose)
        heading = heading_joints_from_names(skeleton.joint_names, skeleton.mirror_pairs, positions[0])
        skeleton = Skeleton(skeleton.joint_names, skeleton.parents, skeleton.mirror_pairs, heading)
    if positions.shape[1] != skeleton.num_joints:
        raise MotionDataError(f'{path}: {positions.shape[1]} joints in the data, {skeleton.num_joints} '
                              'in the skeleton JSON')
    if not np.isfinite(positions).all():
        frame = int(np.nonzero(~np.isfinite(positions).all(axis=(1, 2)))[0][0])
        raise MotionDataError(f'{path}: NaN or infinite positions (first at frame {frame})')
    if times is not None:
        positions, fps = _uniform(path, positions, times, skeleton)
    fps = fps or fields.get('fps')
    if not fps:
        raise MotionDataError(f'{path}: no frame rate: give "fps" in the skeleton JSON, a time column '
                              'or an fps array')
    rotation = axes_rotation(fields.get('up', 'z'), fields.get('forward', 'x'))
    positions = positions @ rotation.T * fields.get('scale', 1.0)
    return Clip(positions=positions.astype(np.float32), fps=float(fps),
                label=label or fields.get('label') or label_from_path(path), skeleton=skeleton,
                source=str(path), take=take or fields.get('take') or take_from_path(path),
                cyclic=fields.get('cyclic', False))


def _uniform(path, positions, times, skeleton=None):
    """Return positions at even steps of the median time step, and that rate."""
    times = np.asarray(times, dtype=np.float64)
    if len(times) != len(positions):
        raise MotionDataError(f'{path}: {len(times)} times for {len(positions)} frames')
    if len(times) < 2:
        return positions, None
    steps = np.diff(times)
    if not np.isfinite(times).all() or (steps <= 0).any():
        raise MotionDataError(f'{path}: times must increase strictly')
    step = float(np.median(steps))
    if np.abs(steps - step).max() > 1e-3 * step:
        count = int(np.floor((times[-1] - times[0]) / step + 1e-6)) + 1
        positions = interpolate(positions, times - times[0], np.arange(count) * step, skeleton)
    return positions, nominal_fps(1.0 / step)


def save_positions(clip: Clip, path: str | Path) -> Path:
    """Write ``clip`` as CSV or NPZ (by suffix) plus ``<stem>.skeleton.json``, in metres, REP-103."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = clip.skeleton.joint_names
    if path.suffix.lower() == '.npz':
        np.savez(path, positions=clip.positions, fps=np.float64(clip.fps), joint_names=np.array(names))
    elif path.suffix.lower() == '.csv':
        with path.open('w', newline='') as handle:
            writer = csv.writer(handle)
            writer.writerow(coordinate_names(names))
            writer.writerows(frame.reshape(-1).tolist() for frame in clip.positions.astype(np.float64))
    else:
        raise MotionDataError(f'{path}: save as .csv or .npz')
    description = {**clip.skeleton.to_dict(), 'fps': clip.fps, 'label': clip.label, 'cyclic': clip.cyclic}
    path.with_name(path.stem + '.skeleton.json').write_text(json.dumps(description, indent=1))
    return path
