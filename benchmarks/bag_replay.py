"""Bag replay: offline evaluation speed and scores, and what the live node does with the same bag.

    nice -n 10 .venv/bin/python benchmarks/bag_replay.py --out benchmarks/bag_replay.json

1. Exports every pybullet clip (each cyclic one continued to 6 s) as one mcap
   bag and runs ``motion-synth bag eval`` on it with the shipped model: wall
   time, speed against real time, MPJPE per horizon against holding the last frame;
   again with ``--blend-s 0`` (the model's raw predictions, no easing in from the previous output).
2. Live: plays a 20 s walk exported apart (``bag play --clock``) into the
   installed node (``use_sim_time``), records seed and output with ``bag record``,
   and scores the recording: how far behind the input the node's output runs
   (lag) and its error at that lag.
"""
import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import torch

from motion_synth_node.bag.evaluate import evaluate_bag
from motion_synth_node.bag.export import export_clips
from motion_synth_node.data import load_clips
from motion_synth_node.ros_client import executable, start_process_group, stop_process_group
from motion_synth_node.synthesizer import load_synthesis_predictor

CLI = [sys.executable, '-m', 'motion_synth_node.cli', 'bag']
RECORDED = ['/seed/pose_array:geometry_msgs/msg/PoseArray', '/control_label:std_msgs/msg/String',
            '/synthesized/pose_array:geometry_msgs/msg/PoseArray',
            '/synthesized/trajectory:trajectory_msgs/msg/JointTrajectory']


def _wait(path, text, timeout):
    deadline = time.monotonic() + timeout
    while text not in path.read_text():
        if time.monotonic() > deadline:
            raise RuntimeError(f'no {text!r} in {path}')
        time.sleep(0.05)


def live(work: Path, walk) -> dict:
    """Play a walk bag into the node, record, score; return the recorded output's numbers."""
    source = export_clips([walk], work / 'walk.bag', min_seconds=20.0, start_s=1000.0,
                          joint_states=False).path
    os.environ.setdefault('ROS_DOMAIN_ID', '91')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    node = start_process_group(executable('motion_synth_node') + ['--ros-args', '-p', 'use_sim_time:=true'],
                               work / 'node.log')
    recorder = start_process_group(CLI + ['record', str(work / 'session'), '--use-sim-time', '--topics',
                                          *RECORDED], work / 'record.log')
    try:
        _wait(work / 'node.log', 'active: streaming', 60)
        _wait(work / 'record.log', 'recording 4 topics', 30)
        player = start_process_group(CLI + ['play', str(source), '--clock', '--wait-for-subscribers', '20',
                                            '--min-subscribers', '2'], work / 'play.log')
        player.wait(120)
        time.sleep(0.5)
    finally:
        stop_process_group(recorder)
        stop_process_group(node)
    results = evaluate_bag(work / 'session', load_synthesis_predictor(''), work / 'eval_live')
    stream = results['recorded_output']['stream']
    keys = ('frames', 'scored', 'rate_hz_stamps', 'frames_missing', 'mpjpe_mm_mean', 'mpjpe_mm_median',
            'lag_s', 'mpjpe_mm_median_at_lag', 'mpjpe_mm_median_at_0', 'nearest_real_pose_mm')
    return {key: stream.get(key) for key in keys}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default='benchmarks/bag_replay.json')
    parser.add_argument('--no-live', action='store_true')
    args = parser.parse_args()
    torch.set_num_threads(1)
    clips = load_clips(['pybullet'])
    walk = next(c for c in clips if c.take == '0walk_forward')
    record = {'command': 'nice -n 10 .venv/bin/python benchmarks/bag_replay.py --out ' + args.out,
              'machine': f'{os.cpu_count()} CPUs, torch 1 thread', 'load_1min_before': os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        summary = export_clips(clips, work / 'all.bag', min_seconds=6.0, start_s=1000.0, joint_states=False)
        started = time.perf_counter()
        results = evaluate_bag(summary.path, load_synthesis_predictor(''), work / 'eval')
        predictions = results['predictions']
        record['offline'] = {
            'bag_s': round(summary.end_s - summary.start_s, 2), 'clips': summary.clips,
            'frames': summary.frames,
            'eval_wall_s': round(time.perf_counter() - started, 2),
            'replay_wall_s': round(results['replay']['wall_s'], 3),
            'replay_speed_vs_real_time': round(results['replay']['speed_vs_real_time'], 1),
            'horizons': predictions['predictions'], 'scored': predictions['scored'],
            'model': {k: round(v, 2) for k, v in predictions['model'].items()},
            'hold_last_seed': {k: round(v, 2) for k, v in predictions['hold_last_seed'].items()}}
        raw = evaluate_bag(summary.path, load_synthesis_predictor(''), work / 'eval_raw', blend_s=0.0)
        record['offline_blend_0'] = {k: round(v, 2) for k, v in raw['predictions']['model'].items()
                                     if k.startswith('mpjpe')}
        if not args.no_live:
            record['live'] = {k: (round(v, 3) if isinstance(v, float) else v)
                              for k, v in live(work, walk).items()}
    record['load_1min_after'] = os.getloadavg()[0]
    Path(args.out).write_text(json.dumps(record, indent=1) + '\n')
    print(json.dumps(record, indent=1))


if __name__ == '__main__':
    main()
