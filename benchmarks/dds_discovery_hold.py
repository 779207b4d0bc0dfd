"""A consumer's frames held while it discovers a new participant (Fast DDS shared memory), no flood.

    .venv/bin/python benchmarks/dds_discovery_hold.py [--spawns 40] [--spawn sender|plain]
        [--work DIR] [--out FILE.json]

The node streams with its shipped model; two listener processes record
synthesized/pose_array with the gap probe of node_input_hostile.py (what each thread
does while no frame has come for 70 ms, and once the native stacks). Then ``--spawns``
short-lived processes join the domain one after another: ``sender`` runs the hostile
benchmark's sender for 300 messages (its pool is built before its participant starts),
``plain`` an idle node for 1.2 s. Reported per listener: the receive intervals over
100 ms, each with its write-to-receive latency (DDS holding the frame, not the node
writing it late) and the spawn it followed; and, for the first held listener, which
functions its DDS threads were in (from eu-stack or gdb).

What it showed (2026-12-24, benchmarks/dds_discovery_hold.json): the hold of the
flood benchmark is not the flood's doing. A listener's metatraffic thread, handling
the endpoint discovery of a new participant's reader, checks whether that reader's
shared-memory locator is reachable, which opens the new participant's port; opening a
port runs its health check, which sleeps in steps of a third of the port owner's
healthy_check_timeout_ms (default 1000 ms) until the port's waiting listener shows a
fresh counter; it does that holding the participant-discovery (PDP) mutex, and every
receive thread takes that mutex for each incoming message
(PDP::assert_remote_participant_liveliness), so the frames wait too: up to 1/3 s.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import bench_io
import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
LISTENERS = ('listener.npy', 'listener_1.npy')


def spawn_command(kind: str, work: Path, index: int) -> list[str]:
    """Return the command line of spawned participant number ``index``."""
    if kind == 'sender':
        return [sys.executable, str(HERE / 'node_input_hostile.py'), '--role', 'sender', '--messages', '300',
                '--settle-after-match-s', '0', '--ready', str(work / 'ready'),
                '--report', str(work / f'sender_{index}.json')]
    return [sys.executable, '-c', 'import time\nfrom motion_synth_node.ros_client import BackgroundNode\n'
            'node = BackgroundNode("spawned"); time.sleep(1.2); node.close()']


def stack_summary(path: Path) -> dict:
    """Return {thread id: the Fast DDS frames of its stack} for the threads that sleep or wait for a lock."""
    if not path.is_file():
        return {}
    threads = {}
    for block in re.split(r'\n(?=TID \d+:)', path.read_text(errors='replace')):
        lines = block.strip().splitlines()
        if not lines or not lines[0].startswith('TID'):
            continue
        frames = [re.sub(r'^#\d+\s+0x[0-9a-f]+\s+', '', line) for line in lines[1:]]
        if frames and any(word in frames[0] for word in ('nanosleep', 'lll_lock_wait')) \
                and any('eprosima' in frame for frame in frames):
            names = [re.sub(r'\(.*', '', frame).strip() for frame in frames]
            threads[lines[0].split()[1].rstrip(':')] = [name for name in names
                                                        if 'eprosima' in name or 'sleep' in name
                                                        or 'lock' in name][:8]
    return threads


def held(work: Path, name: str, spawns: list) -> list[dict]:
    """Return the receive intervals over 100 ms of listener ``name`` after the first spawn."""
    frames = np.load(work / name)
    frames = frames[frames[:, 0] > spawns[0][0] - 1.0]
    rows = []
    for index in np.flatnonzero(np.diff(frames[:, 0]) > 0.1):
        start = frames[index, 0]
        after = [k for k, (began, _) in enumerate(spawns) if began <= start]
        latency = frames[index + 1, 4] - frames[index + 1, 3]        # DDS receive - source timestamp
        rows.append({'interval_ms': round(float(frames[index + 1, 0] - start) * 1e3, 1),
                     'dds_latency_ms_after': round(float(latency) * 1e3, 1),
                     'after_spawn': after[-1] if after else None,
                     'seconds_after_spawn_start': round(float(start - spawns[after[-1]][0]), 2)
                     if after else None})
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--spawns', type=int, default=40)
    parser.add_argument('--spawn', choices=['sender', 'plain'], default='sender')
    parser.add_argument('--work', default='/tmp/dds_discovery_hold')
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    from motion_synth_node.ros_client import start_process_group, stop_process_group

    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    for path in work.iterdir():
        if path.is_file():
            path.unlink()
    load = os.getloadavg()
    node = start_process_group([sys.executable, '-m', 'motion_synth_node.node'], work / 'node.log',
                               cwd=str(REPO))
    listeners = [subprocess.Popen([sys.executable, str(HERE / 'node_input_hostile.py'), '--role', 'listener',
                                   '--stop', str(work / 'stop'), '--report', str(work / name),
                                   '--gap-probe-ms', '70'])
                 for name in LISTENERS]
    spawns = []
    try:
        deadline = time.monotonic() + 120
        while 'active: streaming' not in (work / 'node.log').read_text() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(4.0)                                   # discovery of the listeners, the first horizons
        for index in range(args.spawns):
            began = time.monotonic()
            subprocess.run(spawn_command(args.spawn, work, index), timeout=60, check=False)
            spawns.append((began, time.monotonic()))
            time.sleep(0.8)
    finally:
        (work / 'stop').write_text('stop')
        for listener in listeners:
            try:
                listener.wait(30)
            except subprocess.TimeoutExpired:
                listener.kill()
        stop_process_group(node)
    result = {'command': bench_io.command('dds_discovery_hold.py'), 'machine': bench_io.machine(load),
              'spawns': args.spawns, 'spawn': args.spawn, 'listeners': {}}
    for name in LISTENERS:
        stem = Path(name).stem
        rows = held(work, name, spawns)
        entry = {'intervals_over_100ms': rows}
        if rows:
            entry['threads_in_the_first_gap'] = stack_summary(work / f'{stem}_stacks.txt')
        result['listeners'][stem] = entry
    bench_io.emit(result, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
