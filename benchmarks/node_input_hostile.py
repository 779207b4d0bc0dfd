"""The node's frame stream under a flood of hostile input, measured from outside (three processes).

    .venv/bin/python benchmarks/node_input_hostile.py [--messages 100000] [--rate 400] [--burst 100]
        [--source DIR] [--out FILE]

The node (the checkout's, or ``--source DIR``'s, e.g. a ``git worktree`` of
main) runs with its shipped model. A listener process records
synthesized/pose_array (receive time, stamp); a sender process serializes a
pool of hostile messages BEFORE its clock starts and then publishes
``--messages`` of them on the four input topics in bursts of ``--burst`` at
1 kHz, paced to ``--rate`` messages/s on average. The pool: PoseArrays of 0 to
37,000 poses (up to 2 MB), NaN/Inf and 1e30 coordinates, stamps 0 to 2^31,
wrong and 100 kB frame ids, JointStates up to 10,000 positions, unknown or
duplicate names, strings up to 2 MB, control vectors up to 500,000 floats and
a few good seeds. This process samples the node's RSS and writes the summary:
frames received during the flood / expected, the largest receive interval, the
node's own skipped frames (stamp jumps), RSS growth, whether the node lived,
and the machine's own stalls: the longest oversleep of a 5 ms sleep loop in
this process during the flood. A pause that stalls that loop too (a shared CI
host, a suspended VM) is the machine's, not the input's doing. The listener runs
the same probe: its longest stall, and its longest one inside the longest receive
gap (a gap the listener slept through is on its side, not the node's); and that
gap as DDS saw it (rclpy MessageInfo): the interval of the node's write times
(source timestamps) across it, the write-to-receive latency and the
receive-to-callback delay of the frame that ended it, its sequence step, and the
write-to-receive latency of the 12 frames from it on; and the frames lost on the
way (publication sequence gaps: none for the default reliable listener, which
holds later frames back until a lost one is repaired; ``--listener-reliability
best_effort`` shows a loss as a gap instead). With ``--listeners 2`` or more,
the others' longest interval overlapping the first one's longest gap says whether
one consumer or all were held (all held can still be the consumers' doing: one discovery event
holds them all, benchmarks/dds_discovery_hold.py).
``--node-env KEY=VALUE`` sets the node's environment alone (e.g. its DDS transports). A listener
that does not exit within 30 s of the stop is killed and counted (``listeners_hung_on_close``; its
native stacks first, in ``listener_hung_N.txt``, where eu-stack is installed), and whatever fails,
nothing this run started is left running.

The test suite runs a short version (test_node_faults.py).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import bench_io
import numpy as np

HERE = Path(__file__).resolve().parent
FPS = 30.0
TOPICS = ('seed/pose_array', 'seed/joint_states', 'control_label', 'control_vector')


def hostile_pool(seed: int = 0) -> list[tuple[str, bytes]]:
    """Return [(topic, serialized message)]: every kind of bad input, sizes up to 2 MB."""
    from geometry_msgs.msg import Pose, PoseArray
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float32MultiArray, Header, String

    from motion_synth_node import ros_convert
    from motion_synth_node.seed_publisher import find_clip

    walk = find_clip('', 'walk')
    joints = walk.skeleton.num_joints
    names = ros_convert.joint_state_names(walk.skeleton)
    rng = np.random.default_rng(seed)
    pool = []

    def pose_array(positions, sec=1, frame_id='world'):
        header = Header(frame_id=frame_id)
        header.stamp.sec = int(sec)
        message = PoseArray(header=header)
        message.poses = [Pose() for _ in range(len(positions))]
        for pose, (x, y, z) in zip(message.poses, np.asarray(positions, np.float64), strict=True):
            pose.position.x, pose.position.y, pose.position.z = float(x), float(y), float(z)
        return ('seed/pose_array', serialize_message(message))

    for count in (0, 1, joints - 1, joints + 1, 100, 1000, 5000, 20000, 37000):
        pool.append(pose_array(rng.normal(size=(count, 3))))
    good = walk.positions[0]
    for bad in (np.nan, np.inf, -np.inf, 1e30):
        frame = good.copy()
        frame[int(rng.integers(joints)), int(rng.integers(3))] = bad
        pool.append(pose_array(frame))
    for sec in (0, 1, 2**31 - 1, 12345):
        pool.append(pose_array(good, sec=sec))
    pool += [pose_array(good, frame_id='camera'), pose_array(good, frame_id='x' * 100_000)]
    for count, name_list in [(3 * joints - 3, names[:-3]), (10_000, [f'j{i}/x' for i in range(10_000)]),
                             (3 * joints, ['pelvis/x'] * (3 * joints)), (3 * joints, names)]:
        values = rng.normal(size=count).tolist() if name_list is not names else [float('nan')] * count
        message = JointState(name=list(name_list), position=values)
        pool.append(('seed/joint_states', serialize_message(message)))
    pool.append(('seed/joint_states', serialize_message(JointState(name=names, position=[0.0] * 3))))
    for size in (0, 10, 1000, 100_000, 2_000_000):
        pool.append(('control_label', serialize_message(String(data='m' * size))))
    pool.append(('control_label', serialize_message(String(data='walk\x00run'))))
    for size in (0, 2, 17 * 3, 500_000):
        message = Float32MultiArray(data=rng.normal(size=size).tolist())
        pool.append(('control_vector', serialize_message(message)))
    pool.append(('control_vector', serialize_message(Float32MultiArray(data=[float('nan')] * 17))))
    for _ in range(4):                        # a few good seeds between the bad ones (stamp 0: receive time)
        pool.append(pose_array(good + rng.normal(scale=0.01, size=good.shape), sec=0))
    return pool


def run_sender(args) -> int:
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from motion_synth_node.ros_client import BackgroundNode

    pool = hostile_pool()                      # built before the clock starts
    from geometry_msgs.msg import PoseArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float32MultiArray, String
    kinds = dict(zip(TOPICS, (PoseArray, JointState, String, Float32MultiArray), strict=True))
    client = BackgroundNode('hostile_sender')
    qos = {'seed/pose_array': QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT),
           'seed/joint_states': QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)}
    publishers = {topic: client.node.create_publisher(kind, topic, qos.get(topic, 10))
                  for topic, kind in kinds.items()}
    deadline = time.monotonic() + 30
    while any(p.get_subscription_count() < 1 for p in publishers.values()) and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(max(args.settle_after_match_s, 0.0))   # the others' discovery of this participant (see --help)
    order = np.random.default_rng(1).integers(0, len(pool), args.messages)
    sizes = np.array([len(pool[index][1]) for index in order])
    Path(args.ready).write_text('go')
    start = time.monotonic()
    sent = failed = 0
    for first in range(0, args.messages, args.burst):
        burst_start = time.monotonic()
        for position, index in enumerate(order[first:first + args.burst]):
            topic, data = pool[index]
            try:
                publishers[topic].publish(data)
                sent += 1
            except RCLError:                  # a reliable writer whose history is full times out: go on
                failed += 1
            wait = burst_start + (position + 1) * 1e-3 - time.monotonic()     # 1 kHz inside a burst
            if wait > 0:
                time.sleep(wait)
        wait = start + (sent + failed) / args.rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
    elapsed = time.monotonic() - start
    Path(args.report).write_text(json.dumps({
        'messages_sent': sent, 'publish_timeouts': failed, 'seconds': round(elapsed, 2),
        'messages_per_s': round(sent / elapsed, 1),
        'bytes_sent': int(sizes.sum()), 'largest_message_bytes': int(sizes.max()),
        'messages_over_1MB': int((sizes > 1_000_000).sum()), 'pool_size': len(pool),
        'start': start, 'end': start + elapsed}))
    client.close()
    return 0


def run_listener(args) -> int:
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from motion_synth_node.ros_client import BackgroundNode

    received = []
    client = BackgroundNode('hostile_listener')
    client.node.create_subscription(
        PoseArray, 'synthesized/pose_array',
        lambda m, info: received.append((time.monotonic(), m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                                         time.time(), info['source_timestamp'] * 1e-9,
                                         info['received_timestamp'] * 1e-9,
                                         info['publication_sequence_number'])),
        QoSProfile(depth=100, reliability=getattr(ReliabilityPolicy, args.listener_reliability.upper())))
    probe = StallProbe()                      # the listener's own stalls (a hold-up on its side)
    report = Path(args.report)
    gaps = GapProbe(received, args.gap_probe_ms, report.with_name(report.stem + '_stacks.txt')) \
        if args.gap_probe_ms > 0 else None
    while not Path(args.stop).exists():
        time.sleep(0.05)
    probe.stop()
    np.save(report, np.array(list(received), dtype=np.float64).reshape(-1, 6))   # before close
    stalls = np.array(probe.samples, np.float64).reshape(-1, 2)
    np.save(report.with_name(report.stem + '_stalls.npy'), stalls)
    if gaps is not None:
        gaps.stop()
        report.with_name(report.stem + '_gaps.json').write_text(json.dumps(gaps.snapshots))
    client.close()
    return 0


class GapProbe:
    """While no frame has come for ``threshold_ms``: what every thread of this process is doing.

    Every 20 ms of such a gap, each thread's id, name, scheduler state, current system call
    (number and first argument) and kernel wait channel from /proc/self/task (instant, no
    tracing): a DDS receive thread (dds.udp.PORT, dds.shm.PORT) in recvfrom or its shared-memory
    semaphore has nothing to read, one in a futex on a process-local address waits for a lock, one
    running is busy. At the second snapshot of the first such gap of a run, every thread's native
    stack too (eu-stack, about 0.1 s, else gdb, about 1.5 s; either stops the process meanwhile, so
    the later gaps of that run are not probed). A diagnostic of the hold-up in docs/node.md; needs
    /proc (Linux) and, for the stacks, elfutils' eu-stack or gdb.
    """

    def __init__(self, received: list, threshold_ms: float, stacks_path: Path):
        self.received, self.threshold = received, threshold_ms / 1e3
        self.stacks_path, self.stacks = stacks_path, None
        self.snapshots: list[dict] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @staticmethod
    def threads() -> list[list]:
        """Return [tid, name, state, 'syscall-number first-argument', wait channel] of every thread."""
        rows = []
        for tid in sorted(os.listdir('/proc/self/task'), key=int):
            base = f'/proc/self/task/{tid}/'
            try:
                comm = Path(base + 'comm').read_text().strip()
                state = Path(base + 'stat').read_text().rsplit(')', 1)[1].split()[0]
                call = ' '.join(Path(base + 'syscall').read_text().split()[:2])     # number, first arg
                wchan = Path(base + 'wchan').read_text().strip()
            except OSError:                   # the thread ended meanwhile
                continue
            rows.append([int(tid), comm, state, call, wchan])
        return rows

    def _stack_command(self) -> list[str]:
        if shutil.which('eu-stack'):
            return ['eu-stack', '-p', str(os.getpid())]
        return ['gdb', '-p', str(os.getpid()), '-batch', '-ex', 'thread apply all bt 16']

    def _run(self):
        in_gap = 0
        while not self._stop.wait(0.02):
            if not self.received or self.stacks is not None:
                continue
            gap = time.monotonic() - self.received[-1][0]
            if gap < self.threshold:
                in_gap = 0
                continue
            in_gap += 1
            self.snapshots.append({'at': time.monotonic(), 'gap_ms': round(gap * 1e3, 1),
                                   'threads': self.threads()})
            if in_gap == 2:
                with open(self.stacks_path, 'w') as out:
                    self.stacks = subprocess.Popen(self._stack_command(), stdout=out, stderr=out)
                self.snapshots[-1]['stacks_started'] = True

    def stop(self):
        self._stop.set()
        self._thread.join(1.0)
        if self.stacks is not None:
            self.stacks.wait(30)


def rss_mb(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024
    return float('nan')


class StallProbe:
    """A thread that sleeps 5 ms at a time and records (monotonic time, oversleep s) of each wake-up."""

    def __init__(self):
        self.samples: list[tuple[float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            before = time.monotonic()
            time.sleep(0.005)
            after = time.monotonic()
            self.samples.append((after, after - before - 0.005))

    def stop(self):
        self._stop.set()
        self._thread.join(1.0)

    def longest_ms(self, start: float, end: float) -> float:
        self.stop()
        gaps = [gap for at, gap in self.samples if start <= at <= end]
        return round(max(gaps, default=0.0) * 1e3, 1)


def one_run(args, work: Path) -> dict:
    from motion_synth_node.ros_client import start_process_group, stop_process_group

    me = [sys.executable, str(Path(__file__).resolve())]
    files = {name: work / name for name in ('ready', 'stop', 'sender.json', 'listener.npy')}
    for path in files.values():
        path.unlink(missing_ok=True)
    node_args = ['--ros-args', *[item for value in args.node_param for item in ('-p', value)]] \
        if args.node_param else []
    node_env = ['env', *args.node_env] if args.node_env else []          # environment of the node alone
    node = start_process_group([*node_env, sys.executable, '-m', 'motion_synth_node.node', *node_args],
                               work / 'node.log', cwd=args.source or None)
    extra = [work / f'listener_{i}.npy' for i in range(1, max(args.listeners, 1))]
    for path in extra:
        path.unlink(missing_ok=True)
    for path in [files['listener.npy'], *extra]:
        for suffix in ('_gaps.json', '_stacks.txt'):
            path.with_name(path.stem + suffix).unlink(missing_ok=True)
    listeners = [subprocess.Popen([*me, '--role', 'listener', '--stop', str(files['stop']), '--report',
                                   str(path), '--listener-reliability', args.listener_reliability,
                                   '--gap-probe-ms', str(args.gap_probe_ms)])
                 for path in [files['listener.npy'], *extra]]
    sender = None
    try:
        deadline = time.monotonic() + 120
        while 'active: streaming' not in (work / 'node.log').read_text() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(max(args.settle_s, 0.0))         # discovery, the first horizons
        rss_before = rss_mb(node.pid)
        sender = subprocess.Popen([*me, '--role', 'sender', '--messages', str(args.messages), '--rate',
                                   str(args.rate), '--burst', str(args.burst), '--ready', str(files['ready']),
                                   '--report', str(files['sender.json']),
                                   '--settle-after-match-s', str(args.settle_after_match_s)])
        rss = [rss_before]
        probe = StallProbe()
        while sender.poll() is None:
            if node.poll() is None:
                rss.append(rss_mb(node.pid))
            time.sleep(0.5)
        time.sleep(1.0)
        alive = node.poll() is None
        rss_after = rss_mb(node.pid) if alive else float('nan')
        files['stop'].write_text('stop')
        listeners_hung = 0
        for number, listener in enumerate(listeners):   # its report is saved before it closes its node
            try:
                listener.wait(30)
            except subprocess.TimeoutExpired:
                if shutil.which('eu-stack'):      # where it hangs, for the record (work/listener_hung_N.txt)
                    with open(work / f'listener_hung_{number}.txt', 'w') as out:
                        subprocess.run(['eu-stack', '-p', str(listener.pid)], stdout=out, stderr=out,
                                       timeout=30)
                listener.kill()
                listeners_hung += 1
        code = stop_process_group(node)
        run = {'rss_before': rss_before, 'rss': rss, 'rss_after': rss_after, 'alive': alive, 'code': code,
               'listeners_hung': listeners_hung, 'probe': probe}
    finally:                                  # nothing left running, whatever failed above
        for process in [*listeners, *([sender] if sender else [])]:
            if process.poll() is None:
                process.kill()
        if node.poll() is None:
            stop_process_group(node)
    return summarize(work, files, extra, run)


def summarize(work: Path, files: dict, extra: list, run: dict) -> dict:
    """Return one run's summary from the reports its processes wrote and what ``one_run`` watched."""
    rss_before, rss, rss_after, alive = run['rss_before'], run['rss'], run['rss_after'], run['alive']
    code, listeners_hung, probe = run['code'], run['listeners_hung'], run['probe']
    sent = json.loads(files['sender.json'].read_text())
    received = np.load(files['listener.npy'])
    during = received[(received[:, 0] >= sent['start']) & (received[:, 0] <= sent['end'])]
    intervals = np.diff(during[:, 0]) if len(during) > 1 else np.array([np.inf])
    steps = np.round(np.diff(during[:, 1]) * FPS) if len(during) > 1 else np.array([0.0])
    expected = (sent['end'] - sent['start']) * FPS
    stalls = np.load(files['listener.npy'].with_name('listener_stalls.npy'))
    stalls = stalls[(stalls[:, 0] >= sent['start']) & (stalls[:, 0] <= sent['end'])]
    inside, gap = np.zeros(0), {}
    if len(during) > 1:                   # the longest receive gap: the listener's own stall inside it,
        after = int(np.argmax(intervals)) + 1  # and the gap as DDS saw it (MessageInfo, system clock)
        gap_end = during[after, 0]
        inside = stalls[(stalls[:, 0] > gap_end - intervals.max()) & (stalls[:, 0] <= gap_end + 0.01), 1]
        gap = {'first_frame_after_written_at_s': round(float(during[after, 3]), 4),   # system clock
               'written_interval_ms': round(float(during[after, 3] - during[after - 1, 3]) * 1e3, 1),
               'dds_latency_ms_after': round(float(during[after, 4] - during[after, 3]) * 1e3, 1),
               'callback_delay_ms_after': round(float(during[after, 2] - during[after, 4]) * 1e3, 1),
               'sequence_step': int(during[after, 5] - during[after - 1, 5]),
               'dds_latency_ms_next_frames': [round(float(x) * 1e3, 1) for x in
                                              during[after:after + 12, 4] - during[after:after + 12, 3]],
               'dds_latency_ms_median': round(float(np.median(during[:, 4] - during[:, 3])) * 1e3, 2)}
    others = []                               # more listeners: was the same gap theirs too (writer side)?
    for path in extra:
        theirs = np.load(path)
        theirs = theirs[(theirs[:, 0] >= sent['start']) & (theirs[:, 0] <= sent['end'])]
        gaps = np.diff(theirs[:, 0]) if len(theirs) > 1 else np.array([np.inf])
        row = {'receive_interval_ms_max': round(float(gaps.max() * 1e3), 1),
               'over_2_periods': int((gaps > 2 / FPS).sum())}
        if len(during) > 1 and len(theirs) > 1:   # their longest interval overlapping the first's longest
            start, end = during[after - 1, 0], during[after, 0]
            overlap = (theirs[1:, 0] > start) & (theirs[:-1, 0] < end)
            row['longest_interval_ms_overlapping_the_first_listeners_longest_gap'] = \
                round(float(gaps[overlap].max(initial=0.0)) * 1e3, 1)
        others.append(row)
    log = (work / 'node.log').read_text(errors='replace')
    probed = [path.with_name(path.stem + '_gaps.json') for path in [files['listener.npy'], *extra]]
    gap_snapshots = [len(json.loads(path.read_text())) for path in probed if path.exists()]
    return {**{k: v for k, v in sent.items() if k not in ('start', 'end')},
            'frames_received': int(len(during)), 'frames_expected': int(round(expected)),
            'frames_fraction': round(len(during) / expected, 4),
            'receive_interval_ms': {'max': round(float(intervals.max() * 1e3), 1),
                                    'p99': round(float(np.percentile(intervals, 99) * 1e3), 1),
                                    'median': round(float(np.median(intervals) * 1e3), 1),
                                    'over_2_periods': int((intervals > 2 / FPS).sum())},
            'frames_skipped_by_node': int(np.maximum(steps - 1, 0).sum()),
            'frames_lost_in_dds': int(np.maximum(np.diff(during[:, 5]) - 1, 0).sum()),   # sequence gaps
            'rss_mb': {'before': round(rss_before, 1), 'max': round(float(np.nanmax(rss)), 1),
                       'after': round(rss_after, 1), 'growth': round(rss_after - rss_before, 1)},
            'machine_stall_ms_max': probe.longest_ms(sent['start'], sent['end']),
            'listener_stall_ms_max': round(float(stalls[:, 1].max(initial=0.0)) * 1e3, 1),
            'listener_stall_ms_in_longest_gap': round(float(inside.max(initial=0.0)) * 1e3, 1),
            'longest_gap_in_dds': gap, **({'other_listeners': others} if others else {}),
            'node_alive_after': alive, 'node_exit_code': code, 'listeners_hung_on_close': listeners_hung,
            'node_tracebacks': log.count('Traceback'),
            **({'gap_probe_snapshots_per_listener': gap_snapshots} if gap_snapshots else {})}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--role', choices=['run', 'sender', 'listener'], default='run')
    parser.add_argument('--messages', type=int, default=100_000)
    parser.add_argument('--rate', type=float, default=400.0, help='average messages/s')
    parser.add_argument('--burst', type=int, default=100, help='messages per burst (sent at 1 kHz)')
    parser.add_argument('--source', default='', help='run the node module from this checkout')
    parser.add_argument('--node-param', action='append', default=[], help='NAME:=VALUE for the node')
    parser.add_argument('--node-env', action='append', default=[],
                        help='KEY=VALUE in the environment of the node alone (e.g. its DDS transports)')
    parser.add_argument('--settle-s', type=float, default=4.0)
    parser.add_argument('--settle-after-match-s', type=float, default=3.0,
                        help="the sender's wait between matching the node and its first message: the "
                             "listeners' discovery of the sender's endpoints can hold their frames up to "
                             '1/3 s (Fast DDS shared memory, benchmarks/dds_discovery_hold.py), which is not '
                             "the flood's doing (0: flood at once, as before 2026-12-24)")
    parser.add_argument('--work', default='/tmp/node_input_hostile')
    parser.add_argument('--out', default='')
    parser.add_argument('--ready', default='')
    parser.add_argument('--stop', default='')
    parser.add_argument('--report', default='')
    parser.add_argument('--listeners', type=int, default=1,
                        help='listener processes (the first one is reported in full; of the others, their '
                             "longest interval and the one overlapping the first listener's longest gap)")
    parser.add_argument('--listener-reliability', choices=['reliable', 'best_effort'], default='reliable',
                        help="the listener's subscription (best_effort: a sample lost on the way shows as a "
                             'sequence gap, frames_lost_in_dds, instead of holding the later ones back)')
    parser.add_argument('--gap-probe-ms', type=float, default=0.0,
                        help='a diagnostic: while a listener has had no frame for this long, record what '
                             'each of its threads is doing (/proc), and once per run its native stacks '
                             '(eu-stack or gdb); files listener*_gaps.json, listener*_stacks.txt in --work '
                             '(0: off)')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    if args.role == 'sender':
        return run_sender(args)
    if args.role == 'listener':
        return run_listener(args)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()
    result = one_run(args, work)
    summary = {'command': bench_io.command('node_input_hostile.py'), 'source': args.source or 'this checkout',
               'machine': bench_io.machine(load), **result}
    bench_io.emit(summary, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
