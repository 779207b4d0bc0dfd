"""DeepMimic motion files (as shipped in ``pybullet_data/data/motions/``) -> clips.

A DeepMimic motion is JSON: ``Loop`` (``wrap`` = cyclic, ``none``) and
``Frames``, each ``[duration, root position (3), root quaternion (4, w x y z),
then one entry per moving URDF joint in file order: a quaternion (4, w x y z)
for a spherical joint, an angle (1, radians) for a revolute one]``. Positions
are computed with our own forward kinematics of ``humanoid/humanoid.urdf`` at
pybullet's scale 0.25 (metres; checked against pybullet to < 1 mm in the
tests) and converted from DeepMimic's y-up frame to REP-103 (x forward, y
left, z up).

The humanoid skeleton has 15 joints: the URDF's links, without ``base`` (a
duplicate of the root link, joined to it by a fixed joint with zero offset),
the root link renamed ``pelvis``; a joint's position is its link frame's
origin, so ``neck`` is the base of the head and the wrists are end effectors.
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from motion_synth_node.data.clip import Clip
from motion_synth_node.data.labels import label_from_path, take_from_path
from motion_synth_node.data.timeline import interpolate, nominal_fps
from motion_synth_node.data.urdf import JOINT_DOFS, UrdfModel
from motion_synth_node.errors import MotionDataError
from motion_synth_node.json_file import read_json
from motion_synth_node.skeleton import Skeleton

#: pybullet's globalScaling for the DeepMimic humanoid (URDF units -> metres)
HUMANOID_SCALE = 0.25
#: rotation taking DeepMimic's y-up frame (x forward, z right) to REP-103 (x forward, y left, z up)
Y_UP_TO_REP103 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_ROOT_LINK_RENAMES = {'root': 'pelvis'}


def pybullet_data_path() -> Path:
    """Return the installed ``pybullet_data`` folder."""
    try:
        import pybullet_data
    except ImportError:
        raise MotionDataError('pybullet is not installed (pip install pybullet) so its clips are '
                              'unavailable') from None
    return Path(pybullet_data.getDataPath())


def pybullet_clip_paths() -> list[Path]:
    """Return the humanoid DeepMimic clips in pybullet_data, ``walker/`` included (not the dog)."""
    motions = pybullet_data_path() / 'data' / 'motions'
    paths = sorted(motions.glob('humanoid3d_*.txt')) + sorted((motions / 'walker').glob('*.txt'))
    if not paths:
        raise MotionDataError(f'{motions}: no humanoid DeepMimic clips found')
    return paths


def humanoid_urdf_path() -> Path:
    """Return pybullet_data's ``humanoid/humanoid.urdf``."""
    return pybullet_data_path() / 'humanoid' / 'humanoid.urdf'


@lru_cache(maxsize=4)
def _humanoid(urdf_path: str, scale: float) -> tuple[UrdfModel, Skeleton, tuple[str, ...]]:
    """Return the URDF model, its Skeleton and the URDF link behind each skeleton joint."""
    model = UrdfModel.load(urdf_path, scale=scale)
    joint_of_child = {joint.child: joint for joint in model.joints}
    # the base link is dropped when a fixed joint with zero offset attaches the root link to it
    first = joint_of_child.get(model.links[1]) if len(model.links) > 1 else None
    drop_base = (first is not None and first.parent == model.base and first.type == 'fixed'
                 and not first.origin_xyz.any())
    links = model.links[1:] if drop_base else model.links
    index = {link: i for i, link in enumerate(links)}
    parents = [-1]
    for link in links[1:]:
        parent = joint_of_child[link].parent
        parents.append(index[parent])
    names = [_ROOT_LINK_RENAMES.get(link, link) if i == 0 else link for i, link in enumerate(links)]
    mirror_pairs = [(names.index(name), names.index('right_' + name[5:]))
                    for name in names if name.startswith('left_') and 'right_' + name[5:] in names]
    heading = ((names.index('left_hip'), names.index('right_hip'))
               if {'left_hip', 'right_hip'} <= set(names) else None)
    skeleton = Skeleton(names, parents, mirror_pairs=mirror_pairs, heading_joints=heading)
    return model, skeleton, tuple(links)


def humanoid_skeleton(urdf_path: str | Path | None = None, scale: float = HUMANOID_SCALE) -> Skeleton:
    """Return the 15-joint skeleton of the DeepMimic humanoid."""
    return _humanoid(str(urdf_path or humanoid_urdf_path()), float(scale))[1]


def read_deepmimic(path: str | Path) -> tuple[np.ndarray, bool]:
    """Return the raw frames (N, D) float64 and whether the motion loops; MotionDataError on bad files."""
    path = Path(path)
    data = read_json(path, 'DeepMimic JSON')
    if not isinstance(data, dict) or 'Frames' not in data:
        raise MotionDataError(f'{path}: not a DeepMimic motion (no "Frames" list)')
    frames = data['Frames']
    if not isinstance(frames, list) or not frames:
        raise MotionDataError(f'{path}: "Frames" is empty; the clip has no frames')
    widths = {len(frame) if isinstance(frame, list) else -1 for frame in frames}
    if len(widths) != 1:
        raise MotionDataError(f'{path}: frames have different lengths {sorted(widths)}')
    try:
        array = np.array(frames, dtype=np.float64)
    except (TypeError, ValueError):
        raise MotionDataError(f'{path}: "Frames" holds non-numeric values') from None
    if not np.isfinite(array).all():
        row = int(np.nonzero(~np.isfinite(array).all(axis=1))[0][0])
        raise MotionDataError(f'{path}: NaN or infinite value in frame {row}')
    loop = str(data.get('Loop', 'none')).lower()
    if loop not in ('wrap', 'none', 'clamp'):
        raise MotionDataError(f'{path}: unknown "Loop" value {data.get("Loop")!r} (expected wrap or none)')
    return array, loop == 'wrap'


def _quaternions(values, path, what):
    """(N, 4) w x y z -> Rotation; MotionDataError on zero quaternions."""
    norms = np.linalg.norm(values, axis=1)
    if (norms < 1e-6).any():
        raise MotionDataError(f'{path}: zero quaternion for {what} in frame {int(np.argmax(norms < 1e-6))}')
    return Rotation.from_quat(values, scalar_first=True)


def _check_width(frames, model, source):
    """MotionDataError unless frames are (N, 8 + values of the moving joints)."""
    moving = model.moving_joints
    expected = 8 + sum(JOINT_DOFS[joint.type] for joint in moving)
    if frames.ndim != 2 or frames.shape[1] != expected:
        raise MotionDataError(f'{source}: frames have {frames.shape[-1]} values, the humanoid needs '
                              f'{expected} (duration, root position 3, root quaternion 4, then '
                              + ', '.join(f'{j.name} {JOINT_DOFS[j.type]}' for j in moving) + ')')


def _spans(model):
    """Yield (first column, width, name) of the root position, root rotation and every moving joint."""
    yield 1, 3, 'root position'
    yield 4, 4, 'the root'
    column = 8
    for joint in model.moving_joints:
        yield column, JOINT_DOFS[joint.type], joint.name
        column += JOINT_DOFS[joint.type]


def close_loop(frames: np.ndarray, urdf_path: str | Path | None = None, scale: float = HUMANOID_SCALE,
               source: str = '<frames>') -> np.ndarray:
    """Make a cyclic motion's last frame repeat its first pose; return new frames (N, D).

    The stored loops do not close exactly (the last pose differs from the
    first by up to 0.28 m at a joint in the pybullet clips), which would put a
    jump at every cycle seam. The mismatch of every joint rotation, of the
    root's tilt (its rotation without the yaw about up) and of the root height
    is spread over the cycle: frame t gets slerp(identity, delta, t / (N - 1)).
    The root's ground position and yaw are left alone: cycles are chained by
    moving each one onto the previous one's last frame (``repeat_cycles``).
    Rotations, so bones stay rigid.
    """
    from scipy.spatial.transform import Slerp
    model = _humanoid(str(urdf_path or humanoid_urdf_path()), float(scale))[0]
    count = len(frames)
    if count < 3:
        return frames
    weight = np.arange(count) / (count - 1)
    result = frames.copy()

    def towards(delta):  # slerp from the identity (weight 0) to delta (weight 1)
        return Slerp([0.0, 1.0], Rotation.concatenate([Rotation.identity(), delta]))

    for start, width, name in _spans(model):
        values = frames[:, start:start + width]
        if width == 3:  # root position: close the height only (DeepMimic y is up)
            result[:, start + 1] += weight * (values[0, 1] - values[-1, 1])
        elif width == 1:
            result[:, start] += weight * (values[0, 0] - values[-1, 0])
        else:
            rotations = _quaternions(values, source, name)
            if name == 'the root':  # remove yaw about y: twist/swing split, keep the tilt (swing)
                quat = rotations.as_quat(scalar_first=True)
                twist = np.stack([quat[:, 0], np.zeros(count), quat[:, 2], np.zeros(count)], axis=1)
                twist = Rotation.from_quat(twist / np.linalg.norm(twist, axis=1, keepdims=True),
                                           scalar_first=True)
                tilt = twist.inv() * rotations
                corrected = twist * (towards(tilt[0] * tilt[-1].inv())(weight) * tilt)
            else:
                corrected = towards(rotations[0] * rotations[-1].inv())(weight) * rotations
            result[:, start:start + 4] = corrected.as_quat(scalar_first=True)
    return result


def deepmimic_fk(frames: np.ndarray, urdf_path: str | Path | None = None, scale: float = HUMANOID_SCALE,
                 source: str = '<frames>', y_up: bool = False) -> tuple[np.ndarray, dict]:
    """Forward kinematics of DeepMimic frames (N, D).

    Returns joint positions (N, J, 3) in metres, REP-103 frame (or DeepMimic's
    y-up frame when ``y_up``), and link name -> (position (N, 3), rotation
    (N, 3, 3)) of every URDF link frame in the same frame.
    """
    model, skeleton, links = _humanoid(str(urdf_path or humanoid_urdf_path()), float(scale))
    moving = model.moving_joints
    _check_width(frames, model, source)
    base_rotation = _quaternions(frames[:, 4:8], source, 'the root').as_matrix()
    rotations, column = {}, 8
    for joint in moving:
        if joint.type == 'spherical':
            rotations[joint.name] = _quaternions(frames[:, column:column + 4], source, joint.name).as_matrix()
            column += 4
        else:
            angle = frames[:, column:column + 1]
            rotations[joint.name] = Rotation.from_rotvec(angle * joint.axis).as_matrix()
            column += 1
    world = model.forward_kinematics(frames[:, 1:4], base_rotation, rotations)
    if not y_up:
        world = {link: (position @ Y_UP_TO_REP103.T, Y_UP_TO_REP103 @ rotation)
                 for link, (position, rotation) in world.items()}
    positions = np.stack([world[link][0] for link in links], axis=1)
    return positions, world


def load_deepmimic(path: str | Path, label: str | None = None, take: str | None = None,
                   urdf_path: str | Path | None = None, scale: float = HUMANOID_SCALE,
                   close_loops: bool = True) -> Clip:
    """Load one DeepMimic humanoid motion file as a Clip at its own frame rate.

    Frames of unequal duration are resampled to the median frame duration
    (slerp of the joint rotations, so bones stay rigid). Cyclic clips are
    loop-closed (:func:`close_loop`) unless ``close_loops`` is False. The
    label comes from the file name unless given.
    """
    path = Path(path)
    frames, cyclic = read_deepmimic(path)
    _check_width(frames, _humanoid(str(urdf_path or humanoid_urdf_path()), float(scale))[0], path)
    durations = frames[:-1, 0]
    if len(frames) > 1 and (durations <= 0).any():
        raise MotionDataError(f'{path}: frame {int(np.argmax(durations <= 0))} has a non-positive duration')
    period = float(np.median(durations)) if len(frames) > 1 else 1.0 / 30.0
    if len(frames) > 1 and np.abs(durations - period).max() > 1e-3 * period:
        times = np.concatenate([[0.0], np.cumsum(durations)])
        count = int(round(times[-1] / period)) + 1
        period = times[-1] / (count - 1)
        frames = _resample_frames(frames, times, np.linspace(0.0, times[-1], count), urdf_path, scale, path)
    if cyclic and close_loops:
        frames = close_loop(frames, urdf_path, scale, source=str(path))
    positions, _ = deepmimic_fk(frames, urdf_path, scale, source=str(path))
    skeleton = humanoid_skeleton(urdf_path, scale)
    fps = nominal_fps(1.0 / period)  # durations are stored rounded (0.033332 s for 30 fps)
    return Clip(positions=positions.astype(np.float32), fps=fps,
                label=label or label_from_path(path), skeleton=skeleton, source=str(path),
                take=take or take_from_path(path), cyclic=cyclic)


def _resample_frames(frames, times, new_times, urdf_path, scale, path):
    """Resample DeepMimic frames (N, D) at ``new_times``: slerp for rotations, linear for the rest."""
    from scipy.spatial.transform import Slerp
    model = _humanoid(str(urdf_path or humanoid_urdf_path()), float(scale))[0]
    result = np.empty((len(new_times), frames.shape[1]))
    result[:, 0] = np.diff(new_times, append=new_times[-1])
    for start, width, name in _spans(model):
        values = frames[:, start:start + width]
        if width == 4:
            rotations = Slerp(times, _quaternions(values, path, name))(new_times)
            result[:, start:start + 4] = rotations.as_quat(scalar_first=True)
        else:
            result[:, start:start + width] = interpolate(values, times, new_times)
    return result
