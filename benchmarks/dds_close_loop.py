"""Consumers closing while other participants come and go: how often a close deadlocks in Fast DDS.

    .venv/bin/python benchmarks/dds_close_loop.py [--iterations 100] [--ab] [--work DIR] [--out FILE.json]

The node streams with its shipped model. Each iteration starts a sender (node_input_hostile.py's,
1,500 hostile messages: it exits about when the listeners close) and two listeners recording
synthesized/pose_array (a BackgroundNode each, as the package's clients), then stops the
listeners after 3.5 s (one that got no frame by then, discovery being slow on a loaded machine,
still closes and is counted apart). With ``--ab`` every other iteration's listeners skip the quiet-graph wait
before their teardown (ros_teardown.wait_for_quiet_graph), so the counts compare closing with and
without it in one run. Per listener close: exit code 0, killed by the teardown watchdog
(motion_synth_node/ros_teardown.py: exit -9 and its message, the Fast DDS close deadlock), or
still running 20 s later (hung: its native and Python stacks are written to
``DIR/hung_I_K.txt`` / ``_py.txt`` where eu-stack / py-spy exist, then it is killed). Nothing
it started is left running.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import bench_io

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
HOSTILE = HERE / 'node_input_hostile.py'         # its sender role
WATCHDOG_WORDS = 'Fast DDS deadlocked destroying its participant'


def dump_stacks(pid: int, stem: Path):
    """Write the native (eu-stack) and Python (py-spy) stacks of process ``pid`` where the tools exist."""
    for tool, command in (('eu-stack', ['eu-stack', '-p', str(pid)]),
                          ('py-spy', ['py-spy', 'dump', '--pid', str(pid)])):
        path = shutil.which(tool) or (str(Path(sys.executable).with_name(tool))
                                      if Path(sys.executable).with_name(tool).exists() else None)
        if path:
            suffix = '.txt' if tool == 'eu-stack' else '_py.txt'
            with open(str(stem) + suffix, 'w') as out:
                subprocess.run([path, *command[1:]], stdout=out, stderr=out, timeout=60, check=False)


def run_listener(stop: Path, quiet_wait: bool) -> int:
    """A client recording synthesized/pose_array until ``stop`` exists, then closing."""
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from motion_synth_node import ros_client

    if not quiet_wait:
        ros_client.wait_for_quiet_graph = lambda node: None
    received = []
    client = ros_client.BackgroundNode('close_loop_listener')
    client.node.create_subscription(PoseArray, 'synthesized/pose_array', received.append,
                                    QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    while not stop.exists():
        time.sleep(0.05)
    client.close()
    return 0 if received else 3


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--role', choices=['run', 'listener'], default='run')
    parser.add_argument('--stop', default='')
    parser.add_argument('--no-quiet-wait', action='store_true', help='listener: skip the quiet-graph wait')
    parser.add_argument('--ab', action='store_true',
                        help='every other iteration without the quiet-graph wait (counts kept apart)')
    parser.add_argument('--iterations', type=int, default=100)
    parser.add_argument('--work', default='/tmp/dds_close_loop')
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    if args.role == 'listener':
        return run_listener(Path(args.stop), quiet_wait=not args.no_quiet_wait)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 50))
    from motion_synth_node.ros_client import start_process_group, stop_process_group

    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()
    node = start_process_group([sys.executable, '-m', 'motion_synth_node.node'], work / 'node.log',
                               cwd=str(REPO))
    variants = ('quiet_wait', 'no_quiet_wait') if args.ab else ('quiet_wait',)
    counts = {variant: {'closes': 0, 'closed': 0, 'closed_without_frames': 0, 'killed_by_watchdog': 0,
                        'hung': 0, 'other_exit': 0} for variant in variants}
    events, running = [], []
    try:
        deadline = time.monotonic() + 120
        while 'active: streaming' not in (work / 'node.log').read_text():
            if time.monotonic() > deadline or node.poll() is not None:
                raise RuntimeError('the node did not stream; see ' + str(work / 'node.log'))
            time.sleep(0.2)
        for iteration in range(args.iterations):
            variant = variants[iteration % len(variants)]
            tally = counts[variant]
            stop = work / 'stop'
            stop.unlink(missing_ok=True)
            sender = subprocess.Popen([sys.executable, str(HOSTILE), '--role', 'sender', '--messages', '1500',
                                       '--settle-after-match-s', '0', '--ready', str(work / 'ready'),
                                       '--report', str(work / 'sender.json')],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            logs = [work / f'listener_{k}.log' for k in range(2)]
            listeners = []
            for k in range(2):
                with open(logs[k], 'w') as log:           # the child keeps its own descriptor
                    listeners.append(subprocess.Popen(
                        [sys.executable, __file__, '--role', 'listener', '--stop', str(stop)]
                        + (['--no-quiet-wait'] if variant == 'no_quiet_wait' else []),
                        stdout=subprocess.DEVNULL, stderr=log))
            running = [sender, *listeners]
            time.sleep(3.5)
            stop.write_text('stop')
            for k, listener in enumerate(listeners):
                try:
                    listener.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    dump_stacks(listener.pid, work / f'hung_{iteration}_{k}')
                    listener.kill()
                    listener.wait()
                    tally['closes'] += 1
                    tally['hung'] += 1
                    events.append({'iteration': iteration, 'variant': variant, 'listener': k,
                                   'event': 'hung'})
                    continue
                stderr = logs[k].read_text(errors='replace')
                tally['closes'] += 1
                if listener.returncode == 0:
                    tally['closed'] += 1
                elif listener.returncode == 3:            # closed cleanly; discovery took over 3.5 s
                    tally['closed_without_frames'] += 1
                elif listener.returncode == -9 and WATCHDOG_WORDS in stderr:
                    tally['killed_by_watchdog'] += 1
                    events.append({'iteration': iteration, 'variant': variant, 'listener': k,
                                   'event': 'killed by the watchdog',
                                   'message': stderr.strip().splitlines()[-1]})
                else:
                    tally['other_exit'] += 1
                    events.append({'iteration': iteration, 'variant': variant, 'listener': k,
                                   'event': f'exit {listener.returncode}', 'stderr_tail': stderr[-500:]})
            try:
                sender.wait(30)
            except subprocess.TimeoutExpired:
                sender.kill()
                sender.wait()
            running = []
            print(iteration, counts, flush=True)
    finally:
        for process in running:
            if process.poll() is None:
                process.kill()
                process.wait()
        stop_process_group(node)
    bench_io.emit({'command': bench_io.command('dds_close_loop.py'), 'machine': bench_io.machine(load),
                   'iterations': args.iterations, 'counts': counts, 'events': events}, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
