"""Consumers closing while other participants come and go: how often a close deadlocks in Fast DDS.

    .venv/bin/python benchmarks/dds_close_loop.py [--iterations 100] [--work DIR] [--out FILE.json]

The node streams with its shipped model. Each iteration starts a sender (node_input_hostile.py's,
1,500 hostile messages: it exits about when the listeners close) and two listeners recording
synthesized/pose_array (node_input_hostile.py's listener, a BackgroundNode), then stops the
listeners after 3.5 s. Per listener close: exit code 0, killed by the teardown watchdog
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
HOSTILE = HERE / 'node_input_hostile.py'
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


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--iterations', type=int, default=100)
    parser.add_argument('--work', default='/tmp/dds_close_loop')
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 50))
    from motion_synth_node.ros_client import start_process_group, stop_process_group

    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()
    node = start_process_group([sys.executable, '-m', 'motion_synth_node.node'], work / 'node.log',
                               cwd=str(REPO))
    counts = {'closed': 0, 'killed_by_watchdog': 0, 'hung': 0, 'other_exit': 0}
    events, running = [], []
    try:
        deadline = time.monotonic() + 120
        while 'active: streaming' not in (work / 'node.log').read_text():
            if time.monotonic() > deadline or node.poll() is not None:
                raise RuntimeError('the node did not stream; see ' + str(work / 'node.log'))
            time.sleep(0.2)
        for iteration in range(args.iterations):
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
                    listeners.append(subprocess.Popen([sys.executable, str(HOSTILE), '--role', 'listener',
                                                       '--stop', str(stop), '--report',
                                                       str(work / f'listener_{k}.npy')],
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
                    counts['hung'] += 1
                    events.append({'iteration': iteration, 'listener': k, 'event': 'hung'})
                    continue
                stderr = logs[k].read_text(errors='replace')
                if listener.returncode == 0:
                    counts['closed'] += 1
                elif listener.returncode == -9 and WATCHDOG_WORDS in stderr:
                    counts['killed_by_watchdog'] += 1
                    events.append({'iteration': iteration, 'listener': k, 'event': 'killed by the watchdog',
                                   'message': stderr.strip().splitlines()[-1]})
                else:
                    counts['other_exit'] += 1
                    events.append({'iteration': iteration, 'listener': k,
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
                   'iterations': args.iterations, 'listener_closes': 2 * args.iterations, **counts,
                   'events': events}, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
