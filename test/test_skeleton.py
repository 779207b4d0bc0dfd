"""Skeleton topology, JSON round trip, validation, and left/right pairs found from joint names."""
import json

import numpy as np
import pytest

from motion_synth_node.data.deepmimic import humanoid_skeleton
from motion_synth_node.skeleton import Skeleton, heading_joints_from_names, mirror_pairs_from_names


def test_humanoid_skeleton_bones_mirror_and_json_round_trip():
    skeleton = humanoid_skeleton()
    assert skeleton.num_joints == 15 and len(skeleton.bones) == 14
    assert (skeleton.index('right_hip'), skeleton.index('right_knee')) in skeleton.bones
    permutation = skeleton.mirror_permutation()
    assert sorted(permutation.tolist()) == list(range(15))
    assert (permutation[permutation] == np.arange(15)).all()
    assert permutation[skeleton.index('left_elbow')] == skeleton.index('right_elbow')
    assert permutation[skeleton.index('chest')] == skeleton.index('chest')
    copy = Skeleton.from_json(skeleton.to_json())
    assert copy == skeleton and hash(copy) == hash(skeleton)
    assert Skeleton.from_dict(json.loads(json.dumps(skeleton.to_dict()))) == skeleton
    positions = np.random.default_rng(0).normal(size=(4, 15, 3))
    lengths = skeleton.bone_lengths(positions)
    assert lengths.shape == (4, 14)
    parent, child = skeleton.bones[3]
    expected = np.linalg.norm(positions[:, child] - positions[:, parent], axis=-1)
    np.testing.assert_allclose(lengths[:, 3], expected)
    with pytest.raises(KeyError, match='pelvis'):
        skeleton.index('head')


@pytest.mark.parametrize(('names', 'parents', 'message'), [
    ([], [], 'at least one joint'),
    (['a', 'a'], [-1, 0], 'not unique'),
    (['a', 'b'], [-1], '1 parents for 2 joints'),
    (['a', 'b'], [0, -1], 'joint 0 must be the root'),
    (['a', 'b', 'c'], [-1, 2, 0], 'parents must precede'),
])
def test_invalid_skeletons_are_rejected(names, parents, message):
    with pytest.raises(ValueError, match=message):
        Skeleton(names, parents)


def test_out_of_range_pairs_and_bad_dicts_are_rejected():
    with pytest.raises(ValueError, match='out of range'):
        Skeleton(['a', 'b'], [-1, 0], mirror_pairs=[(0, 5)])
    with pytest.raises(ValueError, match='bad skeleton description'):
        Skeleton.from_dict({'joint_names': ['a']})


@pytest.mark.parametrize(('names', 'pairs', 'heading'), [
    (['Hips', 'LeftUpLeg', 'LeftLeg', 'RightUpLeg', 'RightLeg', 'Spine', 'LeftArm', 'RightArm'],
     [('LeftUpLeg', 'RightUpLeg'), ('LeftLeg', 'RightLeg'), ('LeftArm', 'RightArm')],
     ('LeftUpLeg', 'RightUpLeg')),
    (['root', 'lhipjoint', 'LHipJoint', 'RHipJoint', 'LThumb', 'RThumb'],
     [('LHipJoint', 'RHipJoint'), ('LThumb', 'RThumb')], ('LHipJoint', 'RHipJoint')),
    (['pelvis', 'l_hip', 'r_hip', 'knee_l', 'knee_r', 'Foot.L', 'Foot.R'],
     [('l_hip', 'r_hip'), ('knee_l', 'knee_r'), ('Foot.L', 'Foot.R')], ('l_hip', 'r_hip')),
    (['mixamorig:Hips', 'mixamorig:LeftShoulder', 'mixamorig:RightShoulder'],
     [('mixamorig:LeftShoulder', 'mixamorig:RightShoulder')],
     ('mixamorig:LeftShoulder', 'mixamorig:RightShoulder')),
    (['Root', 'Left', 'Lumbar', 'Rib'], [], None),  # no false pairs from capital L/R words
])
def test_mirror_and_heading_pairs_from_names(names, pairs, heading):
    found = mirror_pairs_from_names(names)
    assert [(names[a], names[b]) for a, b in found] == pairs
    result = heading_joints_from_names(names, found)
    assert (None if result is None else (names[result[0]], names[result[1]])) == heading


def test_heading_pair_skips_pairs_that_sit_on_the_root():
    names = ['Hips', 'LHipJoint', 'LeftUpLeg', 'RHipJoint', 'RightUpLeg', 'LeftShoulder', 'RightShoulder']
    rest = np.array([[0, 0, 0], [0, 0, 0], [0.1, 0, -0.1], [0, 0, 0], [-0.1, 0, -0.1], [0.2, 0, 0.5],
                     [-0.2, 0, 0.5]])
    pairs = mirror_pairs_from_names(names)
    assert heading_joints_from_names(names, pairs) == (1, 3)  # by name alone: the hip joints
    assert heading_joints_from_names(names, pairs, rest) == (2, 4)  # they coincide: the up-legs
    assert heading_joints_from_names(names, pairs, rest[[0, 1, 1, 3, 3, 5, 6]]) == (5, 6)
