"""How many skeleton streams one node serves at 30 Hz with every frame on time (one batched inference).

    .venv/bin/python benchmarks/node_many_streams.py [--streams 50,100,150,200] [--seconds 10] [--out FILE]

For each N the installed node runs with ``streams:=[s0 .. sN-1]`` (the shipped
model, one batched predict call per horizon for all N, preallocated serialized
frames); a listener process (it does nothing else) subscribes all N
``sI/synthesized/pose_array`` topics raw and records receive time and stamp.
Over ``--seconds`` after every stream has delivered, per N: the frames received
against N x 30 x seconds, the node's skipped frames (stamp jumps), the receive
interval and receive-minus-stamp lag spreads, and the node's CPU time (all
threads) per second. "On time" = every frame arrived, none skipped, no receive
interval over 2 frame periods.
"""
from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import bench_io
import numpy as np

FPS = 30.0


def run_listener(args) -> int:
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from motion_synth_node.ros_client import BackgroundNode

    client = BackgroundNode('many_streams_listener')
    records = [[] for _ in range(args.count)]
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    for stream in range(args.count):
        def record(data, log=records[stream]):
            sec, nanosec = struct.unpack_from('<iI', data, 4)
            log.append((time.monotonic(), sec + nanosec * 1e-9))
        client.node.create_subscription(PoseArray, f's{stream}/synthesized/pose_array', record, qos, raw=True)
    while not Path(args.stop).exists():
        time.sleep(0.05)
    snapshot = [list(r) for r in records]     # saved before the close (where Fast DDS can deadlock)
    np.savez(args.report, *[np.array(r, dtype=np.float64).reshape(-1, 2) for r in snapshot])
    client.close()
    return 0


def cpu_seconds(pid: int) -> float:
    """CPU time (user + system, all threads) of process ``pid`` so far."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def one_count(count: int, args, work: Path) -> dict:
    from motion_synth_node.ros_client import executable, start_process_group, stop_process_group

    stop, report = work / f'stop{count}', work / f'listener{count}.npz'
    stop.unlink(missing_ok=True)
    streams = '[' + ', '.join(f's{i}' for i in range(count)) + ']'
    node = start_process_group([*executable('motion_synth_node'), '--ros-args', '-p', f'streams:={streams}',
                                '-p', 'diagnostics_period_s:=0.0'], work / f'node{count}.log')
    listener = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), '--role', 'listener',
                                 '--count', str(count), '--stop', str(stop), '--report', str(report)])
    deadline = time.monotonic() + 120
    while 'active: streaming' not in (work / f'node{count}.log').read_text() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(args.settle_s)                  # discovery of N x 8 endpoints
    cpu_before = cpu_seconds(node.pid)
    start = time.monotonic()
    time.sleep(args.seconds)
    end = time.monotonic()
    cpu = (cpu_seconds(node.pid) - cpu_before) / (end - start)
    stop.write_text('stop')
    listener.wait(60)
    alive = node.poll() is None
    stop_process_group(node)
    data = np.load(report)
    received, skipped, worst_interval, lags, silent = 0, 0, 0.0, [], 0
    for stream in range(count):
        records = data[f'arr_{stream}']
        window = records[(records[:, 0] >= start) & (records[:, 0] <= end)]
        if len(window) < 2:
            silent += 1
            continue
        received += len(window)
        skipped += int(np.maximum(np.round(np.diff(window[:, 1]) * FPS) - 1, 0).sum())
        worst_interval = max(worst_interval, float(np.diff(window[:, 0]).max()))
        lags.append(window[:, 0] - window[:, 1])
    expected = count * (end - start) * FPS
    lag = np.concatenate(lags) if lags else np.array([np.nan])
    lag = lag - np.median(lag)                 # the clocks (monotonic vs ROS) differ by a constant
    on_time = (silent == 0 and skipped == 0 and received >= 0.99 * expected
               and worst_interval <= 2 / FPS)
    return {'streams': count, 'frames_received': received, 'frames_expected': int(round(expected)),
            'frames_fraction': round(received / expected, 4), 'frames_skipped_by_node': skipped,
            'silent_streams': silent, 'receive_interval_max_ms': round(worst_interval * 1e3, 1),
            'lag_spread_ms': {'p50': round(float(np.percentile(lag, 50)) * 1e3, 1),
                              'p99': round(float(np.percentile(lag, 99)) * 1e3, 1),
                              'max': round(float(lag.max()) * 1e3, 1)},
            'node_cpu_percent_of_one_core': round(cpu * 100, 1),
            'node_alive': alive, 'every_frame_on_time': bool(on_time)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--role', choices=['run', 'listener'], default='run')
    parser.add_argument('--streams', default='50,100,150,200')
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--settle-s', type=float, default=8.0)
    parser.add_argument('--work', default='/tmp/node_many_streams')
    parser.add_argument('--out', default='')
    parser.add_argument('--count', type=int, default=0)
    parser.add_argument('--stop', default='')
    parser.add_argument('--report', default='')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    if args.role == 'listener':
        return run_listener(args)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()
    runs = [one_count(int(count), args, work) for count in args.streams.split(',')]
    served = [run['streams'] for run in runs if run['every_frame_on_time']]
    results = {'command': bench_io.command('node_many_streams.py'), 'machine': bench_io.machine(load),
               'largest_streams_every_frame_on_time': max(served) if served else 0,
               'runs': runs}
    bench_io.emit(results, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
