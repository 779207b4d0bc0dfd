"""`motion-synth data inspect` and `motion-synth data prepare`."""
import subprocess
import sys

from motion_synth_node.cli import main
from motion_synth_node.data.prepared import PreparedDataset

SMALL_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -90 0
    }
  }
  JOINT RightUpLeg
  {
    OFFSET -10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -90 0
    }
  }
  JOINT Head
  {
    OFFSET 0 60 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 20 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.008333333
0 95 0 0 0 0 0 0 0 0 0 0 0 0 0
0 95 1 0 0 0 0 0 0 0 0 0 0 0 0
0 95 2 0 0 0 0 0 0 0 0 0 0 0 0
"""


def test_inspect_reads_every_pybullet_clip(capsys):
    assert main(['data', 'inspect', 'pybullet']) == 0
    out = capsys.readouterr().out
    assert out.count('label: ') == 20
    assert '20 clips' in out and '17 labels' in out and '1 distinct skeleton' in out
    assert 'skeleton: 15 joints, 14 bones, 6 left/right pairs, heading from left_hip/right_hip' in out
    assert 'label: turn_left  take: turn_left1  cyclic: yes' in out
    assert 'fps: 16  frames: 29' in out  # backflip at its own rate


def test_inspect_lists_each_take_of_a_bag(tmp_path, capsys):
    """A bag export of three labels reads back as its takes, each with its control_label (it was an error)."""
    bag = str(tmp_path / 'session_bag')
    assert main(['bag', 'export', 'pybullet', bag, '--label', 'jump', '--label', 'run']) == 0
    capsys.readouterr()
    assert main(['data', 'inspect', bag]) == 0
    out = capsys.readouterr().out
    assert 'label: jump  take: session_bag_1' in out and 'label: run  take: session_bag_2' in out
    assert '2 clips' in out and '2 labels: jump, run' in out


def test_inspect_a_folder_of_bvh_with_a_bad_file(tmp_path, capsys):
    (tmp_path / 'stand_01.bvh').write_text(SMALL_BVH)
    (tmp_path / 'broken.bvh').write_text(SMALL_BVH[:-40])
    assert main(['data', 'inspect', str(tmp_path), '--joints']) == 1
    captured = capsys.readouterr()
    assert 'fps: 120  frames: 3' in captured.out and 'BVH units: 0.01 m/unit (cm)' in captured.out
    assert 'LeftUpLeg_end' in captured.out and 'label: stand' in captured.out
    assert 'broken.bvh' in captured.err and 'truncated' in captured.err
    assert '1 of 2 files could not be read' in captured.err


def test_inspect_missing_path_is_a_clean_error(capsys):
    assert main(['data', 'inspect', '/no/such/motion.bvh']) == 1
    assert 'motion-synth data: error: /no/such/motion.bvh: no such file' in capsys.readouterr().err


def test_prepare_writes_the_dataset_training_reads(tmp_path):
    out = tmp_path / 'prepared'
    result = subprocess.run([sys.executable, '-m', 'motion_synth_node.cli', 'data', 'prepare',
                             'config/data/pybullet.yaml', '--out', str(out)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'train: 1590 windows (795 mirrored) from 17 takes' in result.stdout
    assert 'windows: 100%' in result.stderr  # tqdm progress bar
    dataset = PreparedDataset.load(out)
    assert dataset.split('train').windows.shape == (1590, 90, 15, 3)
    assert dataset.meta['config']['seed_frames'] == 30


def test_prepare_bad_config_is_a_clean_error(tmp_path, capsys):
    config = tmp_path / 'bad.yaml'
    config.write_text('sources: [pybullet]\nstride: 0\n')
    assert main(['data', 'prepare', str(config), '--out', str(tmp_path / 'x')]) == 1
    assert 'stride must be a positive integer' in capsys.readouterr().err


def test_inspect_json_output(tmp_path, capsys):
    import json
    (tmp_path / 'stand_01.bvh').write_text(SMALL_BVH)
    assert main(['data', 'inspect', str(tmp_path / 'stand_01.bvh'), 'pybullet', '--json']) == 0
    entries = json.loads(capsys.readouterr().out)
    assert len(entries) == 21
    assert entries[0]['bvh_units'] == {'metres_per_unit': 0.01, 'unit': 'cm'} and entries[0]['fps'] == 120
    assert entries[0]['skeleton']['joint_names'][:2] == ['Hips', 'LeftUpLeg']
    walk = next(e for e in entries if e['take'] == 'humanoid3d_walk')
    assert walk['label'] == 'walk' and walk['cyclic'] and len(walk['skeleton']['joint_names']) == 15


def test_prepare_overrides(tmp_path, capsys):
    out = tmp_path / 'k1'
    assert main(['data', 'prepare', 'config/data/pybullet.yaml', '--out', str(out), '--no-progress',
                 '--set', 'rollout_windows=1', '--set', 'stride=3', '--set', 'mirror_splits=[]']) == 0
    dataset = PreparedDataset.load(out)
    assert dataset.window_frames == 60 and not dataset.split('train').mirrored.any()
    assert dataset.meta['config']['stride'] == 3
    assert main(['data', 'prepare', 'config/data/pybullet.yaml', '--out', str(out), '--set', 'strid=3']) == 1
    assert "unknown key 'strid'" in capsys.readouterr().err
    assert main(['data', 'prepare', 'config/data/pybullet.yaml', '--set', 'stride']) == 1
    assert 'expected KEY=VALUE' in capsys.readouterr().err
