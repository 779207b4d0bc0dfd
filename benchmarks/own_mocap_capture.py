"""Make a long BVH "own capture" of one label on another skeleton, from the pybullet walking clips.

    python benchmarks/own_mocap_capture.py --out data/own_mocap_bvh            # 2 takes, 90 s and 70 s

Each take chains seeded-random pieces of the pybullet walking clips (walk,
0walk_forward, turn_left0/1, turn_right0/1): 2-5 cycles each, time-warped by
0.85-1.15, each piece moved rigidly onto the end of the previous one (like
``timeline.repeat_cycles``) with the pose mismatch eased out over 0.5 s. The
positions are then turned into joint rotations (inverse kinematics: each
joint's rotation aligns its rest bones with the observed ones) on a skeleton
with other names, end sites (head top, hands, toes: 20 joints once loaded),
centimetres, y-up and 60 fps, and written with bvhio. Every take is labelled
``walk`` by its file name (``walk_01.bvh``, ``walk_02.bvh``).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from motion_synth_node.data import load_clips
from motion_synth_node.data.canonical import heading_frame, to_local, to_world
from motion_synth_node.data.timeline import interpolate, repeat_cycles, resample

CLIPS = ('humanoid3d_walk', '0walk_forward', 'turn_left0', 'turn_left1', 'turn_right0', 'turn_right1')
#: pybullet joint -> BVH joint name (same tree; Mixamo-like names)
NAMES = {'pelvis': 'Hips', 'chest': 'Spine', 'neck': 'Neck',
         'right_hip': 'RightUpLeg', 'right_knee': 'RightLeg', 'right_ankle': 'RightFoot',
         'right_shoulder': 'RightArm', 'right_elbow': 'RightForeArm', 'right_wrist': 'RightHand',
         'left_hip': 'LeftUpLeg', 'left_knee': 'LeftLeg', 'left_ankle': 'LeftFoot',
         'left_shoulder': 'LeftArm', 'left_elbow': 'LeftForeArm', 'left_wrist': 'LeftHand'}
#: end sites (REP-103 metres in the rest pose, from the joint): head top, toes, finger tips
END_SITES = {'neck': (0.0, 0.0, 0.22), 'right_ankle': (0.12, 0.0, -0.02), 'left_ankle': (0.12, 0.0, -0.02),
             'right_wrist': (0.0, 0.0, -0.09), 'left_wrist': (0.0, 0.0, -0.09)}
REP_TO_BVH = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])   # BVH (x, y, z) = REP (y, z, x)
FPS_SOURCE = 30.0


def compose_take(clips: dict, seconds: float, seed: int, blend_frames: int = 15):
    """Return (T, 15, 3) REP-103 metres at 30 fps: random walking pieces chained for ``seconds``."""
    rng = np.random.default_rng(seed)
    skeleton = next(iter(clips.values())).skeleton
    motion = None
    while motion is None or len(motion) < seconds * FPS_SOURCE:
        clip = clips[CLIPS[rng.integers(len(CLIPS))]]
        tempo = rng.uniform(0.85, 1.15)                       # > 1 plays faster
        warped = resample(clip.with_positions(clip.positions, fps=clip.fps * tempo), FPS_SOURCE)
        piece = repeat_cycles(warped, int(rng.integers(2, 6)) * (warped.num_frames - 1) + 1).positions
        piece = piece.astype(np.float64)
        if motion is None:
            motion = piece
            continue
        origin, yaw = heading_frame(piece[0], skeleton)
        target_origin, target_yaw = heading_frame(motion[-1], skeleton)
        placed = to_world(to_local(piece, origin, yaw), target_origin, target_yaw)
        offset = motion[-1] - placed[0]                       # pose mismatch at the seam, eased out
        ease = np.clip(1.0 - np.arange(len(placed)) / blend_frames, 0.0, 1.0)[:, None, None]
        motion = np.concatenate([motion, (placed + ease * offset)[1:]])
    return motion[:int(seconds * FPS_SOURCE)], skeleton


def _rest_pose(motion, skeleton):
    """The take's first frame, turned to heading 0 with the root at the origin (a standing pose)."""
    origin, yaw = heading_frame(motion[0], skeleton)
    return to_local(motion[:1], origin, yaw)[0]


def inverse_kinematics(motion: np.ndarray, skeleton, rest: np.ndarray) -> np.ndarray:
    """Return global joint rotations (T, J) as scipy Rotations (matrices (T, J, 3, 3)) reproducing motion.

    A joint with several children aligns all its rest bones with the observed
    ones (least squares); one child: the smallest turn from where the parent
    carries the bone to where it is; no child: the parent's rotation.
    """
    frames, joints = motion.shape[:2]
    children = {j: [c for c, p in enumerate(skeleton.parents) if p == j] for j in range(joints)}
    glob = np.zeros((frames, joints, 3, 3))
    for j in range(joints):                                   # parents precede children
        parent = skeleton.parents[j]
        parent_rotation = np.broadcast_to(np.eye(3), (frames, 3, 3)) if parent < 0 else glob[:, parent]
        kids = children[j]
        if len(kids) >= 2:
            for t in range(frames):
                current = motion[t, kids] - motion[t, j]
                glob[t, j] = Rotation.align_vectors(current, rest[kids] - rest[j])[0].as_matrix()
        elif len(kids) == 1:
            carried = np.einsum('tij,j->ti', parent_rotation, rest[kids[0]] - rest[j])
            current = motion[:, kids[0]] - motion[:, j]
            axis = np.cross(carried, current)
            norm = np.linalg.norm(axis, axis=1, keepdims=True)
            cos = np.sum(carried * current, axis=1) / (np.linalg.norm(carried, axis=1)
                                                        * np.linalg.norm(current, axis=1))
            angle = np.arccos(np.clip(cos, -1.0, 1.0))[:, None]
            rotvec = np.where(norm > 1e-12, axis / np.maximum(norm, 1e-12) * angle, 0.0)
            glob[:, j] = np.einsum('tij,tjk->tik', Rotation.from_rotvec(rotvec).as_matrix(), parent_rotation)
        else:
            glob[:, j] = parent_rotation
    return glob


def write_bvh(path, motion: np.ndarray, skeleton, fps: float = 60.0) -> Path:
    """Write REP-103 metres (T, 15, 3) of the pybullet skeleton as a y-up centimetre BVH at ``fps``."""
    import bvhio
    import glm

    times = np.arange(len(motion)) / FPS_SOURCE
    motion = interpolate(motion, times, np.arange(int(times[-1] * fps) + 1) / fps, skeleton)
    rest = _rest_pose(motion, skeleton)
    glob = inverse_kinematics(motion, skeleton, rest)
    names = skeleton.joint_names
    joints = {}
    for j, name in enumerate(names):
        parent = skeleton.parents[j]
        offset = rest[j] - (rest[parent] if parent >= 0 else rest[j])
        joint = bvhio.BvhJoint(NAMES[name], glm.vec3(*(REP_TO_BVH @ offset * 100.0)))
        joint.Channels = (['Xposition', 'Yposition', 'Zposition'] if parent < 0 else []) + \
            ['Zrotation', 'Xrotation', 'Yrotation']
        if name in END_SITES:
            joint.EndSite = glm.vec3(*(REP_TO_BVH @ np.array(END_SITES[name]) * 100.0))
        local = glob[:, j] if parent < 0 else np.einsum('tji,tjk->tik', glob[:, parent], glob[:, j])
        quats = Rotation.from_matrix(REP_TO_BVH @ local @ REP_TO_BVH.T).as_quat()      # x, y, z, w
        positions = (motion[:, 0] @ REP_TO_BVH.T) * 100.0 if parent < 0 else np.zeros((len(motion), 3))
        joint.Keyframes = [bvhio.Pose(glm.vec3(*p), glm.quat(q[3], q[0], q[1], q[2]))
                           for p, q in zip(positions, quats, strict=True)]
        joints[j] = joint
        if parent >= 0:
            joints[parent].Children.append(joint)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    bvhio.writeBvh(str(path), bvhio.BvhContainer(joints[0], len(motion), 1.0 / fps), percision=4)
    return path


def make_capture(out_dir, seconds=(90.0, 70.0), seed: int = 0, fps: float = 60.0) -> list[Path]:
    """Write ``walk_<k>.bvh`` per entry of ``seconds`` into ``out_dir``; return the paths."""
    clips = {clip.take: clip for clip in load_clips(['pybullet']) if clip.take in CLIPS}
    paths = []
    for index, length in enumerate(seconds, start=1):
        motion, skeleton = compose_take(clips, length, seed + index)
        paths.append(write_bvh(Path(out_dir) / f'walk_{index:02d}.bvh', motion, skeleton, fps))
    return paths


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', required=True, help='folder for the BVH takes')
    parser.add_argument('--seconds', type=float, nargs='+', default=[90.0, 70.0], help='take lengths')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--fps', type=float, default=60.0)
    args = parser.parse_args(argv)
    for path in make_capture(args.out, args.seconds, args.seed, args.fps):
        print(path)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
