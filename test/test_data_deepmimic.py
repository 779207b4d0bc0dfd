"""DeepMimic loader on the real pybullet clips: FK against pybullet, skeleton, plausibility, bad files."""
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from motion_synth_node.data import load_clips, pybullet_clip_paths
from motion_synth_node.data.canonical import canonicalize, heading_frame
from motion_synth_node.data.deepmimic import (
    deepmimic_fk,
    humanoid_skeleton,
    humanoid_urdf_path,
    load_deepmimic,
    read_deepmimic,
)
from motion_synth_node.errors import MotionDataError

EXPECTED_JOINTS = ('pelvis', 'chest', 'neck', 'right_hip', 'right_knee', 'right_ankle', 'right_shoulder',
                   'right_elbow', 'right_wrist', 'left_hip', 'left_knee', 'left_ankle', 'left_shoulder',
                   'left_elbow', 'left_wrist')
EXPECTED_LABELS = {'backflip', 'cartwheel', 'crawl', 'dance_a', 'dance_b', 'getup_facedown', 'getup_faceup',
                   'jump', 'kick', 'punch', 'roll', 'run', 'spin', 'spinkick', 'walk', 'turn_left',
                   'turn_right'}


@pytest.fixture(scope='module')
def clips():
    return {clip.take: clip for clip in load_clips(['pybullet'])}


def test_pybullet_clip_paths_lists_the_humanoid_clips_only():
    names = [path.name for path in pybullet_clip_paths()]
    assert len(names) == 20
    assert 'laikago_walk.txt' not in names
    assert {'0walk_forward.txt', 'turn_left0.txt', 'turn_right1.txt', 'humanoid3d_walk.txt'} <= set(names)


def test_every_clip_has_the_15_joint_skeleton_and_a_label(clips):
    assert len(clips) == 20
    assert {clip.label for clip in clips.values()} == EXPECTED_LABELS
    walker_labels = {take: clips[take].label for take in
                     ('0walk_forward', 'turn_left0', 'turn_left1', 'turn_right0', 'turn_right1')}
    assert walker_labels == {'0walk_forward': 'walk', 'turn_left0': 'turn_left', 'turn_left1': 'turn_left',
                             'turn_right0': 'turn_right', 'turn_right1': 'turn_right'}
    for clip in clips.values():
        assert clip.skeleton.joint_names == EXPECTED_JOINTS
        assert clip.positions.shape[1:] == (15, 3) and clip.positions.dtype == np.float32
        assert clip.fps in (16.0, 24.0, 30.0, 60.0), (clip.take, clip.fps)
    skeleton = humanoid_skeleton()
    assert skeleton.parents[skeleton.index('right_wrist')] == skeleton.index('right_elbow')
    assert skeleton.heading_joints == (skeleton.index('left_hip'), skeleton.index('right_hip'))
    names = skeleton.joint_names
    assert {(names[a], names[b]) for a, b in skeleton.mirror_pairs} == {
        ('left_' + part, 'right_' + part) for part in ('hip', 'knee', 'ankle', 'shoulder', 'elbow', 'wrist')}
    assert clips['humanoid3d_walk'].cyclic and not clips['humanoid3d_kick'].cyclic


def test_own_forward_kinematics_matches_pybullet_direct_within_1mm():
    pybullet = pytest.importorskip('pybullet')
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(str(humanoid_urdf_path()), globalScaling=0.25, useFixedBase=True,
                                 flags=pybullet.URDF_MAINTAIN_LINK_ORDER, physicsClientId=client)
        link_names = [pybullet.getJointInfo(body, j, physicsClientId=client)[12].decode()
                      for j in range(pybullet.getNumJoints(body, physicsClientId=client))]
        assert link_names[1:] == list(EXPECTED_JOINTS[1:])  # link 0 is the root (our pelvis)
        worst, checked = 0.0, 0
        for path in pybullet_clip_paths():
            frames, _ = read_deepmimic(path)
            ours, _ = deepmimic_fk(frames, y_up=True)
            for index in range(0, len(frames), 5):
                frame = frames[index]
                # some stored quaternions are not unit length (|q| down to 0.8); pybullet does not
                # normalise them (it scales bones), the DeepMimic convention and our FK do
                quaternion = frame[4:8] / np.linalg.norm(frame[4:8])
                pybullet.resetBasePositionAndOrientation(body, frame[1:4], [*quaternion[1:], quaternion[0]],
                                                         physicsClientId=client)
                column = 8
                for joint in range(len(link_names)):
                    kind = pybullet.getJointInfo(body, joint, physicsClientId=client)[2]
                    if kind == pybullet.JOINT_SPHERICAL:
                        w, x, y, z = frame[column:column + 4] / np.linalg.norm(frame[column:column + 4])
                        pybullet.resetJointStateMultiDof(body, joint, [x, y, z, w], physicsClientId=client)
                        column += 4
                    elif kind == pybullet.JOINT_REVOLUTE:
                        pybullet.resetJointState(body, joint, frame[column], physicsClientId=client)
                        column += 1
                reference = np.array([pybullet.getLinkState(body, j, computeForwardKinematics=True,
                                                            physicsClientId=client)[4]
                                      for j in range(len(link_names))])
                worst = max(worst, float(np.abs(reference - ours[index]).max()))
                checked += 1
    finally:
        pybullet.disconnect(client)
    assert checked > 250
    assert worst < 1e-3, f'FK differs from pybullet by {worst * 1000:.3f} mm'


def test_yup_to_rep103_conversion_is_a_proper_rotation():
    frames, _ = read_deepmimic(pybullet_clip_paths()[0])
    y_up, _ = deepmimic_fk(frames[:3], y_up=True)
    rep, _ = deepmimic_fk(frames[:3])
    np.testing.assert_allclose(rep[..., 0], y_up[..., 0], atol=1e-9)   # x forward stays
    np.testing.assert_allclose(rep[..., 1], -y_up[..., 2], atol=1e-9)  # y left = -z (DeepMimic z is right)
    np.testing.assert_allclose(rep[..., 2], y_up[..., 1], atol=1e-9)   # z up = y


def test_bone_lengths_constant_over_time_within_1_percent(clips):
    for clip in clips.values():
        lengths = clip.skeleton.bone_lengths(clip.positions.astype(np.float64))
        spread = (lengths.max(axis=0) - lengths.min(axis=0)) / lengths.mean(axis=0)
        assert spread.max() < 0.01, (clip.take, spread.max())
        assert lengths.min() > 0.05


def _head_offset():
    root = ET.fromstring(humanoid_urdf_path().read_bytes().rstrip(b'\x00 \r\n\t'))
    neck = next(link for link in root.findall('link') if link.get('name') == 'neck')
    return 0.25 * np.array([float(v) for v in neck.find('inertial/origin').get('xyz').split()])


def test_standing_heights_are_human(clips):
    offset = _head_offset()  # the head is the neck link's sphere, centred above the neck joint
    # upright walking clips (every frame) and the standing first frames of jump and backflip
    for take, frames_used in (('humanoid3d_walk', None), ('0walk_forward', None), ('turn_left0', None),
                              ('turn_right1', None), ('humanoid3d_jump', 1), ('humanoid3d_backflip', 1)):
        frames, _ = read_deepmimic(clips[take].source)
        _, links = deepmimic_fk(frames[:frames_used])
        position, rotation = links['neck']
        head = position + rotation @ offset
        assert 1.4 < head[:, 2].min() and head[:, 2].max() < 2.0, (take, head[:, 2].min(), head[:, 2].max())
        positions = clips[take].positions[:frames_used]
        skeleton = clips[take].skeleton
        feet = positions[:, [skeleton.index('left_ankle'), skeleton.index('right_ankle')]]
        assert -0.05 < feet[..., 2].min() < 0.15, take  # ankles reach the ground (z = 0)
        assert 0.6 < positions[:, 0, 2].mean() < 1.1, take  # pelvis height


def test_walking_speed_and_heading_before_root_removal(clips):
    for take in ('humanoid3d_walk', '0walk_forward'):
        clip = clips[take]
        travel = clip.positions[-1, 0, :2] - clip.positions[0, 0, :2]
        speed = np.linalg.norm(travel) / clip.duration
        assert 0.5 < speed < 2.0, (take, speed)
        _, yaw = heading_frame(clip.positions, clip.skeleton)
        facing = np.array([np.cos(yaw.mean()), np.sin(yaw.mean())])
        assert facing @ travel / np.linalg.norm(travel) > 0.9  # walks forward: x forward, y left
    run = clips['humanoid3d_run']
    assert 2.0 < np.linalg.norm(run.positions[-1, 0, :2] - run.positions[0, 0, :2]) / run.duration < 6.0


def test_turns_turn_the_right_way_about_z_up(clips):
    for take, sign in (('turn_left0', 1), ('turn_left1', 1), ('turn_right0', -1), ('turn_right1', -1)):
        clip = clips[take]
        _, yaw = heading_frame(clip.positions, clip.skeleton)
        turned = np.angle(np.exp(1j * (yaw[-1] - yaw[0])))
        assert sign * turned > 0.3, (take, turned)


def _write(tmp_path, name, data):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


@pytest.fixture()
def good_motion():
    return json.loads(pybullet_clip_paths()[-1].read_text())


def test_bad_deepmimic_files_raise_errors_naming_file_and_problem(tmp_path, good_motion):
    text = json.dumps(good_motion)
    cases = {
        'truncated.txt': (text[: len(text) // 2], 'truncated'),
        'empty.txt': ({'Loop': 'wrap', 'Frames': []}, 'no frames'),
        'not_motion.txt': ({'hello': 1}, 'Frames'),
        'ragged.txt': ({'Loop': 'wrap', 'Frames': [good_motion['Frames'][0], good_motion['Frames'][1][:-2]]},
                       'different lengths'),
        'wrong_width.txt': ({'Loop': 'wrap', 'Frames': [f[:-1] for f in good_motion['Frames']]}, '43 values'),
        'nan.txt': (text.replace(str(good_motion['Frames'][3][5]), 'NaN', 1), 'NaN'),
        'text_values.txt': ({'Loop': 'none', 'Frames': [['a'] * 44]}, 'non-numeric'),
        'bad_loop.txt': ({'Loop': 'sometimes', 'Frames': good_motion['Frames']}, 'Loop'),
        'zero_quat.txt': ({'Loop': 'none',
                           'Frames': [f[:8] + [0, 0, 0, 0] + f[12:] for f in good_motion['Frames']]},
                          'zero quaternion for chest'),
    }
    for name, (data, message) in cases.items():
        path = _write(tmp_path, name, data)
        with pytest.raises(MotionDataError, match=message) as caught:
            load_deepmimic(path)
        assert name in str(caught.value), name


def test_nonuniform_frame_durations_are_resampled_to_the_median(tmp_path, good_motion):
    frames = good_motion['Frames']
    frames[5][0] = 2 * frames[5][0]  # one frame lasts twice as long
    clip = load_deepmimic(_write(tmp_path, 'uneven_walk.txt', good_motion))
    assert clip.fps == 30.0 and clip.num_frames == len(frames) + 1


def test_cyclic_clips_are_loop_closed_without_moving_bones(clips):
    worst_raw = 0.0
    for clip in clips.values():
        if not clip.cyclic:
            continue
        raw = load_deepmimic(clip.source, close_loops=False)
        ends_raw, _, _ = canonicalize(raw.positions[[0, -1]].astype(np.float64), 0, raw.skeleton)
        worst_raw = max(worst_raw, float(np.abs(ends_raw[0] - ends_raw[1]).max()))
        # the same pose (in its own heading frame) at both ends of the cycle
        local_first, _, _ = canonicalize(clip.positions[[0]].astype(np.float64), 0, clip.skeleton)
        local_last, _, _ = canonicalize(clip.positions[[-1]].astype(np.float64), 0, clip.skeleton)
        assert np.abs(local_first - local_last).max() < 1e-3, clip.take
        np.testing.assert_allclose(clip.positions[0], raw.positions[0], atol=1e-6)  # first frame untouched
        np.testing.assert_allclose(clip.skeleton.bone_lengths(clip.positions),
                                   raw.skeleton.bone_lengths(raw.positions), rtol=1e-4)
    assert worst_raw > 0.1  # the stored loops do not close by themselves
