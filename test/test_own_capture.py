"""The recipe on a user's own capture: another skeleton (BVH), one label, long takes, time-based splits.

The capture is made by benchmarks/own_mocap_capture.py (pybullet walking clips chained into long
takes, inverse kinematics onto a Mixamo-like skeleton, written with bvhio); `motion-synth data
prepare`, `train` and `evaluate` run on it unchanged with config/data/own_mocap_walk.yaml.
"""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from motion_synth_node.checkpoint import load_predictor
from motion_synth_node.cli import main
from motion_synth_node.data import load_clips
from motion_synth_node.data.bvh import load_bvh
from motion_synth_node.data.prepared import PreparedDataset
from motion_synth_node.data.timeline import resample
from motion_synth_node.demo import seed_input
from motion_synth_node.errors import MotionSynthError
from motion_synth_node.seed_publisher import find_clip
from motion_synth_node.synthesizer import load_synthesis_predictor

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config' / 'data' / 'own_mocap_walk.yaml'
TINY = ['model.generator.hidden=16', 'model.critic.hidden=16', 'model.classifier.hidden=16',
        'training.batch_size=8', 'training.num_threads=1', 'training.sample_every=0']


def _capture_module():
    spec = importlib.util.spec_from_file_location('own_mocap_capture',
                                                  REPO / 'benchmarks' / 'own_mocap_capture.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope='module')
def capture(tmp_path_factory):
    folder = tmp_path_factory.mktemp('own_mocap')
    paths = _capture_module().make_capture(folder, seconds=(30.0, 16.0), seed=3)
    return folder, paths


def test_the_capture_is_a_long_bvh_of_another_skeleton_that_reproduces_its_motion(capture):
    capture_module = _capture_module()
    folder, paths = capture
    assert [p.name for p in paths] == ['walk_01.bvh', 'walk_02.bvh']
    clip = load_bvh(paths[0])
    assert clip.label == 'walk' and clip.fps == 60.0 and clip.duration == pytest.approx(30.0, abs=0.05)
    names = clip.skeleton.joint_names
    assert len(names) == 20 and names[0] == 'Hips' and 'LeftFoot_end' in names and 'pelvis' not in names
    assert len(clip.skeleton.mirror_pairs) == 8
    assert [names[i] for i in clip.skeleton.heading_joints] == ['LeftUpLeg', 'RightUpLeg']
    # the written rotations reproduce the composed joint positions (scale guessed from centimetres)
    clips = {c.take: c for c in load_clips(['pybullet']) if c.take in capture_module.CLIPS}
    composed, skeleton = capture_module.compose_take(clips, 30.0, seed=4)
    order = [names.index(capture_module.NAMES[name]) for name in skeleton.joint_names]
    back = resample(clip, 30.0).positions[:len(composed), order]
    error = np.linalg.norm(back - composed[:len(back)], axis=-1)
    assert error.mean() < 0.002 and error.max() < 0.05
    assert np.linalg.norm(np.diff(composed[:, 0, :2], axis=0), axis=1).sum() > 20.0   # it walks, 30 m


def test_prepare_train_and_evaluate_run_unchanged_with_time_based_splits(capture, tmp_path):
    folder, _ = capture
    config = tmp_path / 'my_mocap.yaml'         # what a user does: copy the config, point it at the files
    settings = yaml.safe_load(CONFIG.read_text())
    config.write_text(yaml.safe_dump({**settings, 'sources': [str(folder)]}))
    prepared = tmp_path / 'prepared'
    assert main(['data', 'prepare', str(config), '--out', str(prepared), '--no-progress']) == 0
    dataset = PreparedDataset.load(prepared)
    assert dataset.label_names == ['walk'] and dataset.skeleton.num_joints == 20
    takes = {name: {dataset.meta['takes'][k] for k in dataset.split(name).takes}
             for name in ('train', 'val', 'test')}
    assert takes == {'train': {'walk_01'}, 'val': {'walk_01'}, 'test': {'walk_02'}}   # val cut by time
    assert all(len(dataset.split(name).windows) > 0 for name in ('train', 'val', 'test'))

    run = tmp_path / 'run'
    assert main(['train', str(REPO / 'config' / 'train' / 'attention_wgan_gp.yaml'), '--out', str(run),
                 '--no-progress', '--set', f'data={prepared}', '--set', 'training.steps=3',
                 '--set', 'training.warmup_steps=2', *[f'--set={item}' for item in TINY]]) == 0
    predictor = load_predictor(run / 'model.safetensors')
    assert predictor.label_names == ['walk']
    assert predictor.skeleton.joint_names == dataset.skeleton.joint_names

    # the demo seeds this skeleton with real motion of its own data (the pybullet clip would be dropped)
    served = load_synthesis_predictor(str(run / 'model.safetensors'))
    label, seed_clip = seed_input(served, '', '', tmp_path)
    clip = find_clip(seed_clip, label)
    assert label == 'walk' and clip.skeleton.joint_names == dataset.skeleton.joint_names
    travel = np.linalg.norm(clip.positions[-1, 0, :2] - clip.positions[0, 0, :2])
    assert clip.num_frames >= 60 and travel > 1.0
    with pytest.raises(MotionSynthError, match='20 joints: Hips'):
        seed_input(served, '', find_clip('', 'walk').source, tmp_path)     # the 15-joint pybullet walk

    results = tmp_path / 'results'
    assert main(['evaluate', '--checkpoint', f'gan={run / "model.safetensors"}',
                 '--baseline', 'zero_velocity',
                 '--data', str(config), '--config', str(REPO / 'config/eval/quick.yaml'),
                 '--out', str(results), '--no-progress']) == 0
    document = json.loads((results / 'results.json').read_text())
    assert document['data']['takes'] == ['walk_02']                        # measured on the held-out take
    for group in ('gan', 'zero_velocity'):
        numbers = document['groups'][group]['metrics']
        assert all(numbers[f'mpjpe_mm@{ms}ms']['mean'] > 0 for ms in (80, 160, 320, 400, 560, 1000))
        assert np.isfinite(numbers['energy_ratio@3s']['mean'])
