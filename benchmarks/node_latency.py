"""Node timing: batched inference per horizon (1 thread) and the streamed output's rate and jitter.

    .venv/bin/python benchmarks/node_latency.py [--checkpoint PATH] [--seconds 10] [--out FILE.json]

Part 1 runs Synthesizer.next_horizon for N streams in one batched predict
call, against N separate single-stream synthesizers. Part 2 starts the
installed motion_synth_node executable, feeds it the pybullet walk clip for
half the time (then nothing), and records synthesized/pose_array as a client.
"""
import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import bench_io
import numpy as np
import torch

from motion_synth_node.synthesizer import Synthesizer, load_synthesis_predictor

HERE = Path(__file__).resolve().parent


def inference(predictor, streams, repeats=20):
    batched = Synthesizer(predictor, num_streams=streams)
    singles = [Synthesizer(predictor) for _ in range(streams)]
    batched.next_horizon()
    for single in singles:
        single.next_horizon()
    start = time.perf_counter()
    for _ in range(repeats):
        batched.next_horizon()
    batched_ms = (time.perf_counter() - start) / repeats * 1e3
    start = time.perf_counter()
    for _ in range(repeats):
        for single in singles:
            single.next_horizon()
    separate_ms = (time.perf_counter() - start) / repeats * 1e3
    return {'streams': streams, 'batched_ms_per_horizon': round(batched_ms, 2),
            'separate_calls_ms_per_horizon': round(separate_ms, 2)}


def stream(checkpoint, seconds):
    import rclpy
    from geometry_msgs.msg import PoseArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from motion_synth_node import ros_convert
    from motion_synth_node.seed_publisher import ClipLoop, find_clip

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    prefix = Path(sys.prefix)
    command = [str(prefix / 'lib' / 'motion_synth_node' / 'motion_synth_node')]
    if checkpoint:
        command += ['--ros-args', '-p', f'checkpoint:={checkpoint}']
    node = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    client = rclpy.create_node('node_latency_client', context=context)
    received = []
    def record(message):
        received.append((time.monotonic(), ros_convert.time_to_seconds(message.header.stamp)))

    client.create_subscription(PoseArray, 'synthesized/pose_array', record,
                               QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    seeds = client.create_publisher(PoseArray, 'seed/pose_array', 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(client)
    try:
        deadline = time.monotonic() + 60
        while not received and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        walk = find_clip('', 'walk')
        frames = ClipLoop(walk)
        start = time.monotonic()
        next_seed = start
        while time.monotonic() < start + seconds:
            now = time.monotonic()
            if now < start + seconds / 2 and now >= next_seed:
                stamp = client.get_clock().now().to_msg()
                seeds.publish(ros_convert.positions_to_pose_array(frames.next(), stamp, 'world'))
                next_seed += 1.0 / walk.fps
            executor.spin_once(timeout_sec=0.002)
    finally:
        os.killpg(node.pid, signal.SIGINT)
        node.wait(10)
        client.destroy_node()
        rclpy.shutdown(context=context)
    times = np.array([t for t, _ in received if t >= start])
    stamps = np.array([s for t, s in received if t >= start])
    intervals = np.diff(times) * 1e3
    return {
        'seconds': seconds, 'frames': int(len(times)),
        'rate_hz': round(float((len(times) - 1) / (times[-1] - times[0])), 3),
        'receive_interval_ms': {'mean': round(float(intervals.mean()), 3),
                                'std': round(float(intervals.std()), 3),
                                'p99': round(float(np.percentile(intervals, 99)), 3),
                                'max': round(float(intervals.max()), 3)},
        'stamp_step_ms': {'min': round(float(np.diff(stamps).min() * 1e3), 6),
                          'max': round(float(np.diff(stamps).max() * 1e3), 6)},
        'note': 'first half with the walk clip as seed input at 30 Hz, second half without input',
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--checkpoint', default='')
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--out', default=str(HERE / 'node_latency.json'))
    args = parser.parse_args()
    torch.set_num_threads(1)
    predictor = load_synthesis_predictor(args.checkpoint, num_threads=1)
    results = {
        'command': '.venv/bin/python benchmarks/node_latency.py'
                   + (f' --checkpoint {args.checkpoint}' if args.checkpoint else ''),
        'model': {'name': predictor.name, 'kind': getattr(predictor, 'kind', None),
                  'checkpoint': args.checkpoint or 'shipped default'},
        'machine': bench_io.machine(torch_threads=1),
        'inference': [inference(predictor, streams) for streams in (1, 4, 16)],
        'stream': stream(args.checkpoint, args.seconds),
    }
    bench_io.emit(results, args.out)


if __name__ == '__main__':
    main()
