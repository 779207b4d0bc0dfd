"""``motion-synth demo``: node + seed publisher + client end to end, a GIF and a summary."""
import json
import os
import subprocess
import sys

from PIL import Image

# Set MOTION_SYNTH_TEST_CHECKPOINT=zero_velocity to try the plumbing without the shipped model.
CHECKPOINT = os.environ.get('MOTION_SYNTH_TEST_CHECKPOINT', '')
STARVED = 'frames to stay on time'          # the node's warning when its frame timer got no CPU


def run_demo(out):
    # 4 s per label: a switch acts from the next horizon (up to 1 s later) and that horizon eases from the
    # old motion into the new, so the measured last half (2 s) starts after both (with 2 s phases it could
    # take in half of the transition horizon: pose 85 mm once in a fresh clone's run)
    command = [sys.executable, '-m', 'motion_synth_node.cli', 'demo', '--out', str(out),
               '--seed-seconds', '2', '--label-seconds', '4', '--labels', 'walk,run']
    if CHECKPOINT:
        command += ['--checkpoint', CHECKPOINT]
    result = subprocess.run(command, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    return result, json.loads((out / 'summary.json').read_text())


def test_demo_streams_switches_labels_and_writes_a_gif_and_summary(tmp_path):
    out = tmp_path / 'demo'
    result, summary = run_demo(out)
    if STARVED in (out / 'node.log').read_text():
        # the node itself saw its process get no CPU for a while (a loaded machine): once more
        print('first run starved:\n' + (out / 'node.log').read_text() + json.dumps(summary, indent=1))
        out = tmp_path / 'demo-again'
        result, summary = run_demo(out)
    shown = json.dumps(summary, indent=1) + '\nnode log:\n' + (out / 'node.log').read_text()
    assert summary['exit_codes'] == {'seed_publisher': 0, 'motion_synth_node': 0}, shown
    assert 25.0 <= summary['rate_hz_received'] <= 35.0, shown
    assert abs(summary['rate_hz_stamps'] - 30.0) < 0.01, shown
    assert summary['jitter_ms']['stamp_step_max_error'] < 0.01, shown
    assert summary['frames_missing'] <= 15, shown
    assert summary['seed_frames_sent'] > 30, shown
    phases = [phase['label'] for phase in summary['labels']]
    assert phases == ['start (stored seed window)', 'walk (seed input)', 'walk', 'run'], shown
    assert all(phase['frames'] >= 40 for phase in summary['labels'][1:]), shown
    assert summary['frames'] >= 30 * 6, shown
    seeded = summary['labels'][1]
    assert seeded['root_travel_m'] > 0.5, shown             # the node followed the walking seed
    assert 0.5 < seeded['mean_joint_speed_m_s'] < 1.6, shown  # at the real walk's ~1 m/s, no frozen horizons
    realism = {phase['label']: phase for phase in summary['realism']['labels']}   # from the ROS frames
    assert set(realism) == {'walk', 'run'}, shown
    for phase in realism.values():
        # served with the guards: near real poses of the label (issue 9's target; real playback is 0)
        assert phase['frames_measured'] >= 20 and 0.0 <= phase['pose_mm'] <= 60.0, shown
        assert 0.6 < phase['speed_ratio'] < 1.6 and 0.85 < phase['pelvis_ratio'] < 1.15, shown   # not frozen
    gif = Image.open(out / 'motion.gif')
    assert gif.n_frames >= summary['frames'] // 3 - 1
    assert 'label -> run' in result.stdout and '"rate_hz_received"' in result.stdout
    for name in ('frames.npz', 'node.log', 'seed_publisher.log'):
        assert (out / name).is_file()
