"""BVH motion capture (any skeleton, joint count and frame rate) -> clips, parsed with bvhio.

- Joints: every ROOT/JOINT in file order (depth first, so parents come
  first). Each ``End Site`` with a non-zero offset becomes an extra joint
  named ``<parent>_end`` right after its parent (head top, finger and toe
  tips carry motion information); ``end_sites=False`` drops them.
- bvhio parses the hierarchy (names, offsets, channels, end sites); the
  motion values are converted here, vectorised, with bvhio's semantics:
  position channels replace the offset, Euler rotations compose intrinsically
  in channel order, degrees; then forward kinematics (numpy).
- Axes: BVH is y-up; the character is taken to face +z (CMU, Mixamo), so
  REP-103 x (forward) = BVH z, y (left) = BVH x, z (up) = BVH y. Other
  conventions: ``up`` and ``forward`` arguments (e.g. ``forward='-z'``).
- Units: ``scale`` metres per BVH unit; None guesses it from the rest-pose
  size (the largest extent, i.e. height or arm span) among metres,
  centimetres, millimetres and inches, picking the one nearest a 1.7 m human.
- Left/right pairs and the heading pair (hips, else shoulders) come from the
  joint names (``LeftUpLeg``/``RightUpLeg``, ``l_hip``/``r_hip``, ...).

bvhio reads a file with fewer frame lines than its header announces by
waiting forever, so the file's structure is checked here first.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from motion_synth_node.data.clip import Clip
from motion_synth_node.data.labels import label_from_path, take_from_path
from motion_synth_node.data.timeline import nominal_fps
from motion_synth_node.errors import MotionDataError
from motion_synth_node.skeleton import Skeleton, heading_joints_from_names, mirror_pairs_from_names

#: metres per unit for the unit guess
UNITS = {'m': 1.0, 'cm': 0.01, 'mm': 0.001, 'inch': 0.0254}
TYPICAL_SIZE_M = 1.7
_AXES = {'x': 0, 'y': 1, 'z': 2}
_AXES_UPPER = 'XYZ'


@dataclass(frozen=True)
class BvhSummary:
    """What the structural check found: counts, frame time, joints with end sites, motion values (F, C)."""

    joints: int
    channels: int
    frames: int
    frame_time: float
    end_site_of: frozenset
    values: np.ndarray


def check_bvh(path: Path, text: str) -> BvhSummary:
    """Validate the structure of BVH ``text``; MotionDataError names the file, line and problem."""
    lines = text.splitlines()
    stack, pending, joints, channels, end_site_of = [], None, 0, 0, set()
    number = 0
    tokens_of = [line.split() for line in lines]
    if not any(tokens_of) or next(t for t in tokens_of if t)[0] != 'HIERARCHY':
        raise MotionDataError(f'{path}: not a BVH file (does not start with HIERARCHY)')
    motion_line = None
    for number, tokens in enumerate(tokens_of, start=1):
        if not tokens:
            continue
        head = tokens[0]
        if head in ('ROOT', 'JOINT'):
            if len(tokens) < 2:
                raise MotionDataError(f'{path}: line {number}: {head} without a name')
            if head == 'ROOT' and joints:
                raise MotionDataError(f'{path}: line {number}: more than one ROOT '
                                      '(one skeleton per file)')
            pending = ' '.join(tokens[1:])
            joints += 1
        elif head == 'End':
            if not stack:
                raise MotionDataError(f'{path}: line {number}: End Site outside a joint')
            end_site_of.add(stack[-1])
            pending = None
        elif head == '{':
            stack.append(pending)
            pending = None
        elif head == '}':
            if not stack:
                raise MotionDataError(f'{path}: line {number}: unmatched closing brace')
            stack.pop()
        elif head == 'CHANNELS':
            try:
                count = int(tokens[1])
            except (IndexError, ValueError):
                raise MotionDataError(f'{path}: line {number}: bad CHANNELS line') from None
            if count != len(tokens) - 2:
                raise MotionDataError(f'{path}: line {number}: CHANNELS says {count} '
                                      f'but lists {len(tokens) - 2}')
            channels += count
        elif head == 'MOTION':
            motion_line = number
            break
    if motion_line is None or stack:
        raise MotionDataError(f'{path}: truncated or malformed hierarchy '
                              f'(no MOTION section after line {number})')
    if joints == 0:
        raise MotionDataError(f'{path}: the hierarchy has no joints')
    rest = [(n, t) for n, t in enumerate(tokens_of[motion_line:], start=motion_line + 1) if t]
    try:
        if rest[0][1][0] != 'Frames:' or rest[1][1][:2] != ['Frame', 'Time:']:
            raise IndexError
        frames, frame_time = int(rest[0][1][1]), float(rest[1][1][2])
    except (IndexError, ValueError):
        raise MotionDataError(f'{path}: MOTION must be followed by "Frames: N" '
                              'and "Frame Time: T"') from None
    if frames <= 0:
        raise MotionDataError(f'{path}: the clip has no frames (Frames: {frames})')
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise MotionDataError(f'{path}: Frame Time must be positive, got {frame_time}')
    data = rest[2:]
    if len(data) < frames:
        raise MotionDataError(f'{path}: truncated: the header says {frames} frames, '
                              f'the file has {len(data)}')
    for n, tokens in data[:frames]:
        if len(tokens) != channels:
            raise MotionDataError(f'{path}: line {n}: {len(tokens)} values, '
                                  f'the hierarchy has {channels} channels')
    try:  # fast C parse; at a non-number it stops early, warns or raises (numpy versions differ)
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', DeprecationWarning)
            numbers = np.fromstring(' '.join(lines[n - 1] for n, _ in data[:frames]), sep=' ')
    except ValueError:
        numbers = np.zeros(0)
    if numbers.size != frames * channels:
        try:
            numbers = np.array([tokens for _, tokens in data[:frames]]).astype(np.float64)
        except ValueError:
            raise MotionDataError(f'{path}: non-numeric motion values') from None
    numbers = numbers.reshape(frames, channels)
    if not np.isfinite(numbers).all():
        row = int(np.nonzero(~np.isfinite(numbers).all(axis=1))[0][0])
        raise MotionDataError(f'{path}: NaN or infinite value in frame {row}')
    return BvhSummary(joints, channels, frames, frame_time, frozenset(end_site_of), numbers)


def axes_rotation(up: str = 'y', forward: str = 'z') -> np.ndarray:
    """Return R (3, 3) with p_rep103 = R @ p_source for a source frame with the given up/forward axes."""
    def unit(axis):
        axis = axis.strip().lower()
        sign = -1.0 if axis.startswith('-') else 1.0
        if axis.lstrip('+-') not in _AXES:
            raise MotionDataError(f'axis must be x, y or z with an optional sign, got {axis!r}')
        vector = np.zeros(3)
        vector[_AXES[axis.lstrip('+-')]] = sign
        return vector
    up_vector, forward_vector = unit(up), unit(forward)
    if abs(up_vector @ forward_vector) > 0:
        raise MotionDataError(f'up {up!r} and forward {forward!r} must be different axes')
    left = np.cross(up_vector, forward_vector)
    return np.stack([forward_vector, left, up_vector])


def guess_scale(size: float) -> float:
    """Return metres per unit (from :data:`UNITS`) making a skeleton of ``size`` units nearest 1.7 m."""
    if not size > 0:
        return 1.0
    return min(UNITS.values(), key=lambda scale: abs(np.log(size * scale / TYPICAL_SIZE_M)))


def _bvhio():
    """Import bvhio, quiet about its own ``import glm`` deprecation notice."""
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', PendingDeprecationWarning)
        import bvhio
    return bvhio


def _euler_matrices(order: str, degrees: np.ndarray) -> np.ndarray:
    """Intrinsic Euler angles (F, k) in degrees, axes ``order`` (e.g. 'ZXY') -> matrices (F, 3, 3)."""
    radians = np.radians(degrees)
    result = None
    for k, axis in enumerate(order):
        cos, sin = np.cos(radians[:, k]), np.sin(radians[:, k])
        matrix = np.zeros((len(radians), 3, 3))
        i = _AXES_UPPER.index(axis)
        a, b = (i + 1) % 3, (i + 2) % 3
        matrix[:, i, i] = 1.0
        matrix[:, a, a], matrix[:, a, b] = cos, -sin
        matrix[:, b, a], matrix[:, b, b] = sin, cos
        result = matrix if result is None else result @ matrix
    return result


def _channel_motion(path, layout, summary) -> dict:
    """Return id(joint) -> (local position (F, 3), local rotation (F, 3, 3) or None) from the values.

    BVH semantics as in bvhio: position channels replace the joint's offset;
    rotation channels compose intrinsically in the order listed (``Zrotation
    Xrotation Yrotation`` is R = Rz Rx Ry), angles in degrees.
    """
    values, frames = summary.values, summary.frames
    motion, column = {}, 0
    for joint in layout:
        position = np.tile(np.array(joint.Offset, dtype=np.float64), (frames, 1))
        order, angles = '', []
        for channel in joint.Channels:
            kind = channel[1:].lower()
            axis = channel[:1].upper()
            if kind not in ('position', 'rotation') or axis not in _AXES_UPPER:
                raise MotionDataError(f'{path}: joint {joint.Name!r} has unknown channel {channel!r}')
            if kind == 'position':
                position[:, _AXES_UPPER.index(axis)] = values[:, column]
            else:
                order += axis
                angles.append(values[:, column])
            column += 1
        rotation = _euler_matrices(order, np.stack(angles, axis=1)) if order else None
        motion[id(joint)] = (position, rotation)
    return motion


def read_bvh(path: str | Path, end_sites: bool = True):
    """Parse ``path``: (names, parents, positions (F, J, 3) in BVH axes and units, fps, rest pose (J, 3))."""
    bvhio = _bvhio()
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise MotionDataError(f'{path}: cannot read: {error}') from None
    summary = check_bvh(path, text)
    try:  # bvhio parses the hierarchy; the motion values (checked above) are converted here, vectorised
        container = bvhio.readAsBvh(str(path), loadKeyFrames=False)
    except (SyntaxError, ValueError, IndexError) as error:
        raise MotionDataError(f'{path}: malformed BVH: {error}') from None
    layout = [joint for joint, _, _ in container.Root.layout()]
    channel_motion = _channel_motion(path, layout, summary)
    parent_of = {id(child): id(joint) for joint in layout for child in joint.Children}
    names, parents, rests, rotations, positions_local = [], [], [], [], []
    index_of = {}
    for joint in layout:
        parent = index_of[parent_of[id(joint)]] if id(joint) in parent_of else -1
        index_of[id(joint)] = len(names)
        names.append(joint.Name)
        parents.append(parent)
        rests.append(np.array(joint.Offset))
        local_position, local_rotation = channel_motion[id(joint)]
        rotations.append(local_rotation)
        positions_local.append(local_position)
        if end_sites and joint.Name in summary.end_site_of and not joint.Children:
            offset = np.array(joint.EndSite)
            if np.linalg.norm(offset) > 1e-9:
                names.append(f'{joint.Name}_end')
                parents.append(index_of[id(joint)])
                rests.append(offset)
                rotations.append(None)
                positions_local.append(np.broadcast_to(offset, (summary.frames, 3)))
    if len(set(names)) != len(names):
        seen = {}
        for i, name in enumerate(names):
            seen[name] = seen.get(name, 0) + 1
            if seen[name] > 1:
                names[i] = f'{name}_{seen[name]}'
    frames = summary.frames
    world_pos = np.zeros((frames, len(names), 3))
    world_rot = np.zeros((frames, len(names), 3, 3))
    rest_world = np.zeros((len(names), 3))
    for j, parent in enumerate(parents):
        local_rotation = rotations[j] if rotations[j] is not None else np.eye(3)
        if parent < 0:
            world_pos[:, j] = positions_local[j]
            world_rot[:, j] = local_rotation
            continue
        moved = np.einsum('fab,fb->fa', world_rot[:, parent], positions_local[j])
        world_pos[:, j] = world_pos[:, parent] + moved
        world_rot[:, j] = world_rot[:, parent] @ local_rotation
        rest_world[j] = rest_world[parent] + rests[j]
    return names, parents, world_pos, nominal_fps(1.0 / summary.frame_time), rest_world


def load_bvh(path: str | Path, label: str | None = None, take: str | None = None,
             scale: float | None = None, up: str = 'y', forward: str = 'z', end_sites: bool = True) -> Clip:
    """Load a BVH file as a Clip in metres, REP-103 axes; see the module doc for the conventions."""
    path = Path(path)
    names, parents, positions, fps, rest = read_bvh(path, end_sites=end_sites)
    if scale is None:
        scale = guess_scale(float((rest.max(axis=0) - rest.min(axis=0)).max()))
    rotation = axes_rotation(up, forward)
    positions = (positions @ rotation.T) * scale
    pairs = mirror_pairs_from_names(names)
    skeleton = Skeleton(names, parents, mirror_pairs=pairs,
                        heading_joints=heading_joints_from_names(names, pairs, rest))
    return Clip(positions=positions.astype(np.float32), fps=fps, label=label or label_from_path(path),
                skeleton=skeleton, source=str(path), take=take or take_from_path(path))


def bvh_scale_guess(path: str | Path) -> tuple[float, str]:
    """Return the guessed metres per unit of a BVH file and the unit's name (for ``data inspect``)."""
    bvhio = _bvhio()
    path = Path(path)
    check_bvh(path, path.read_text())
    root = bvhio.readAsBvh(str(path), loadKeyFrames=False).Root
    rest = {id(root): np.zeros(3)}
    points = [np.zeros(3)]
    for joint, _, _ in root.layout():
        for child in joint.Children:
            rest[id(child)] = rest[id(joint)] + np.array(child.Offset)
            points.append(rest[id(child)])
        if not joint.Children:
            points.append(rest[id(joint)] + np.array(joint.EndSite))
    points = np.array(points)
    scale = guess_scale(float((points.max(axis=0) - points.min(axis=0)).max()))
    return scale, next(name for name, value in UNITS.items() if value == scale)
