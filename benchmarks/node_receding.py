"""How fast the node follows live input: seed -> first frame / JointTrajectory using it, and a 1 m step.

    .venv/bin/python benchmarks/node_receding.py [--steps 20] [--step-period-s 1.5] [--modes receding,played]
        [--node-param NAME:=VALUE ...] [--out FILE]

For each planning mode (receding, the default, and played) the installed node
runs with the shipped model; a client process (it does nothing else) streams
the real walk clip at 30 Hz on seed/pose_array and every ``--step-period-s``
moves it by 1 m sideways (y), alternately out and back, while it records
synthesized/pose_array and synthesized/trajectory. Per step, from the send time
of the first moved seed:

- ``frame_latency_ms``: to the first received frame whose root moved > 0.1 m
  towards the step (the first frame that used the new seed; frames blend into
  it, the first blended frame moves ~0.25 m);
- ``trajectory_latency_ms``: to the first JointTrajectory whose first point did,
  as delivered to the client (raw subscription, stamped before its Python
  deserialization); ``trajectory_latency_decoded_ms``: the same after it;
- ``follow_ms``: to the first frame whose root is within 0.1 m (in y) of the
  seed's and stays so for 5 frames.
"""
from __future__ import annotations

import argparse
import os
import threading
import time
from pathlib import Path

import bench_io
import numpy as np

FPS = 30.0


def one_mode(planning: str, args, log_path: Path) -> dict:
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    from motion_synth_node import ros_convert
    from motion_synth_node.ros_client import (
        BackgroundNode,
        executable,
        start_process_group,
        stop_process_group,
    )
    from motion_synth_node.seed_publisher import ClipLoop, find_clip

    walk = find_clip('', 'walk')
    loop = ClipLoop(walk)
    total = int(round((args.warmup_s + args.steps * args.step_period_s) * walk.fps))
    clip_frames = np.stack([loop.next() for _ in range(total)])           # built before the clock starts
    offsets = np.zeros(total)
    for step in range(args.steps):
        first = int(round((args.warmup_s + step * args.step_period_s) * walk.fps))
        offsets[first:] = 1.0 if step % 2 == 0 else 0.0
    seeds = clip_frames.copy()
    seeds[:, :, 1] += offsets[:, None]
    messages = [ros_convert.positions_to_pose_array(frame, ros_convert.seconds_to_time(0.0), 'world')
                for frame in seeds]

    client = BackgroundNode('node_receding_client')
    lock = threading.Lock()
    frames, trajectories = [], []
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

    # raw subscriptions: the receive time is taken when the message is delivered, before this client's
    # Python deserialization (~1 ms for a trajectory on a cold CPU); the decoded time is recorded too
    def on_frame(data):
        received = time.monotonic()
        message = deserialize_message(data, PoseArray)
        with lock:
            frames.append((received, message.poses[0].position.y))

    def on_trajectory(data):
        received = time.monotonic()
        message = deserialize_message(data, JointTrajectory)
        with lock:
            trajectories.append((received, message.points[0].positions[1], time.monotonic()))
    client.node.create_subscription(PoseArray, 'synthesized/pose_array', on_frame, reliable, raw=True)
    client.node.create_subscription(JointTrajectory, 'synthesized/trajectory', on_trajectory, reliable,
                                    raw=True)
    seed = client.node.create_publisher(PoseArray, 'seed/pose_array', 10)
    command = [*executable('motion_synth_node'), '--ros-args', '-p', f'planning:={planning}',
               *[item for value in args.node_param for item in ('-p', value)]]
    node = start_process_group(command, log_path)
    sent = np.zeros(total)
    try:
        deadline = time.monotonic() + 60
        while (not frames or seed.get_subscription_count() < 1) and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(1.0)
        start = time.monotonic()
        for index, message in enumerate(messages):
            wait = start + index / walk.fps - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            message.header.stamp = client.node.get_clock().now().to_msg()
            sent[index] = time.monotonic()
            seed.publish(message)
        time.sleep(1.0)
    finally:
        stop_process_group(node)
        client.close()
    frame_t, frame_y = np.array(frames).T
    trajectory_t, trajectory_y, trajectory_decoded_t = np.array(trajectories).T
    seed_y = seeds[:, 0, 1]
    results = {'frame_latency_ms': [], 'trajectory_latency_ms': [], 'trajectory_latency_decoded_ms': [],
               'follow_ms': []}
    for step in range(args.steps):
        first = int(round((args.warmup_s + step * args.step_period_s) * walk.fps))
        t0 = sent[first]
        end = t0 + args.step_period_s
        direction = 1.0 if step % 2 == 0 else -1.0
        before = frame_y[(frame_t < t0) & (frame_t > t0 - 0.2)]
        if not len(before):
            continue
        base = np.median(before)
        after = (frame_t >= t0) & (frame_t < end)
        moved = np.flatnonzero(after & (direction * (frame_y - base) > 0.1))
        results['frame_latency_ms'].append((frame_t[moved[0]] - t0) * 1e3 if len(moved) else np.inf)
        after_t = (trajectory_t >= t0) & (trajectory_t < end)
        moved_t = np.flatnonzero(after_t & (direction * (trajectory_y - base) > 0.1))
        results['trajectory_latency_ms'].append(
            (trajectory_t[moved_t[0]] - t0) * 1e3 if len(moved_t) else np.inf)
        results['trajectory_latency_decoded_ms'].append(
            (trajectory_decoded_t[moved_t[0]] - t0) * 1e3 if len(moved_t) else np.inf)
        # the seed's y at each frame's receive time (the latest seed sent before it)
        latest = np.clip(np.searchsorted(sent, frame_t, side='right') - 1, 0, total - 1)
        close = after & (np.abs(frame_y - seed_y[latest]) <= 0.1)
        follow = np.inf
        for index in np.flatnonzero(close):
            if close[index:index + 5].all():
                follow = (frame_t[index] - t0) * 1e3
                break
        results['follow_ms'].append(follow)

    def spread(values):
        values = np.asarray(values, dtype=np.float64)
        finite = values[np.isfinite(values)]
        if not len(finite):
            return {'n': int(len(values)), 'missed': int(len(values))}
        return {'n': int(len(values)), 'missed': int((~np.isfinite(values)).sum()),
                'p50': round(float(np.percentile(finite, 50)), 1),
                'p99': round(float(np.percentile(finite, 99)), 1),
                'max': round(float(finite.max()), 1),
                'per_step': [round(float(value), 2) if np.isfinite(value) else None for value in values]}
    summary = {name: spread(values) for name, values in results.items()}
    follow = np.asarray(results['follow_ms'])
    summary['steps_followed_within_0.5_s'] = f'{int((follow <= 500).sum())}/{len(follow)}'
    return summary


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=20)
    parser.add_argument('--step-period-s', type=float, default=1.5)
    parser.add_argument('--warmup-s', type=float, default=2.0)
    parser.add_argument('--modes', default='receding,played')
    parser.add_argument('--node-param', action='append', default=[], help='NAME:=VALUE for the node '
                        '(e.g. checkpoint:=FILE to compare models)')
    parser.add_argument('--log-dir', default='/tmp/node_receding')
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    Path(args.log_dir).mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()
    modes = {mode: one_mode(mode, args, Path(args.log_dir) / f'{mode}.log') for mode in args.modes.split(',')}
    results = {'command': bench_io.command('node_receding.py'), 'frame_period_ms': round(1e3 / FPS, 1),
               'machine': bench_io.machine(load), 'modes': modes}
    bench_io.emit(results, args.out)


if __name__ == '__main__':
    main()
