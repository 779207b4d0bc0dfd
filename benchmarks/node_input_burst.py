"""Frame timing of a freshly started node under a burst of input (good and bad seeds, controls).

    .venv/bin/python benchmarks/node_input_burst.py [--runs 5] [--seconds 1.5] [--source DIR] [--out FILE]

Per run: start the node (shipped default model), wait for its first frame,
then publish ~130 messages/s for ``--seconds`` (the mix of
test_node.py's bad-message test: wrong joint counts, NaN, empty, wrong frame,
bad JointStates, unknown labels, bad control vectors, a good seed, a stamp
going backwards) and record synthesized/pose_array meanwhile and for 1 s after.
``--source DIR`` runs the node module from another checkout (its working directory),
e.g. a ``git worktree`` of an older commit, for an A/B on the same machine.
"""
import argparse
import os
import sys
import time
from pathlib import Path

import bench_io
import numpy as np

HERE = Path(__file__).resolve().parent


def one_run(source: str, seconds: float, log_path: Path) -> dict:
    from geometry_msgs.msg import PoseArray
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float32MultiArray, String

    from motion_synth_node import ros_convert
    from motion_synth_node.ros_client import BackgroundNode, start_process_group, stop_process_group
    from motion_synth_node.seed_publisher import find_clip

    client = BackgroundNode('node_input_burst_client')
    received = []
    client.node.create_subscription(
        PoseArray, 'synthesized/pose_array',
        lambda m: received.append((time.monotonic(), ros_convert.time_to_seconds(m.header.stamp))),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    pose = client.node.create_publisher(PoseArray, 'seed/pose_array', 10)
    joints = client.node.create_publisher(JointState, 'seed/joint_states', 10)
    label = client.node.create_publisher(String, 'control_label', 10)
    vector = client.node.create_publisher(Float32MultiArray, 'control_vector', 10)
    node = start_process_group([sys.executable, '-m', 'motion_synth_node.node'], log_path, cwd=source or None)
    try:
        deadline = time.monotonic() + 60
        while not received and time.monotonic() < deadline:
            time.sleep(0.01)
        while pose.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        walk = find_clip('', 'walk')
        good = walk.positions[0]
        count = walk.skeleton.num_joints
        names = ros_convert.joint_state_names(walk.skeleton)
        start = time.monotonic()
        sent = 0
        while time.monotonic() < start + seconds:
            now = client.node.get_clock().now()
            stamp, earlier = now.to_msg(), (now - Duration(seconds=1.0)).to_msg()
            burst = [
                (pose, ros_convert.positions_to_pose_array(good[:count - 3], stamp, 'world')),
                (pose, ros_convert.positions_to_pose_array(np.full((count, 3), np.nan), stamp, 'world')),
                (pose, PoseArray()),
                (pose, ros_convert.positions_to_pose_array(good, stamp, 'camera')),
                (joints, JointState(name=names[:-3], position=[0.0] * (3 * count - 3))),
                (label, String(data='moonwalk')),
                (vector, Float32MultiArray(data=[1.0, 2.0])),
                (pose, ros_convert.positions_to_pose_array(good, stamp, 'world')),
                (pose, ros_convert.positions_to_pose_array(good, earlier, 'world')),
            ]
            for publisher, message in burst:
                publisher.publish(message)
                sent += 1
                time.sleep(0.004)
            time.sleep(1.0 / 30)
        end = time.monotonic()
        time.sleep(1.0)
    finally:
        stop_process_group(node)
        client.close()
    during = np.array([t for t, _ in received if start <= t <= end])
    stamps = np.array([s for t, s in received if t >= start])
    intervals = np.diff([t for t, _ in received if t >= start])
    return {'messages_sent': sent, 'messages_per_s': round(sent / (end - start), 1),
            'frames_during_burst': int(len(during)), 'frames_expected': int(round((end - start) * 30)),
            'receive_interval_max_ms': round(float(intervals.max() * 1e3), 1),
            'frames_missing': int((np.maximum(np.round(np.diff(stamps) * 30), 1) - 1).sum())}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--seconds', type=float, default=1.5)
    parser.add_argument('--source', default='', help='run the node module from this checkout')
    parser.add_argument('--log-dir', default='/tmp/node_input_burst')
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    Path(args.log_dir).mkdir(parents=True, exist_ok=True)
    runs = [one_run(args.source, args.seconds, Path(args.log_dir) / f'node{index}.log')
            for index in range(args.runs)]
    fraction = [run['frames_during_burst'] / run['frames_expected'] for run in runs]
    results = {
        'command': bench_io.command('node_input_burst.py'),
        'machine': bench_io.machine(),
        'runs': runs,
        'frames_during_burst_fraction': {'min': round(min(fraction), 3),
                                         'median': round(float(np.median(fraction)), 3)},
    }
    bench_io.emit(results, args.out)


if __name__ == '__main__':
    main()
