"""Ctrl-C ends every executable cleanly: exit code 0, no ERROR, no traceback.

A Ctrl-C under ``ros2 launch`` reaches each process twice within milliseconds
(the terminal's SIGINT to the process group and the one launch forwards), so
each test sends two SIGINTs to the process group of a real, running process.
test_launch_ctrl_c.py does the same under launch_testing where it is installed.
"""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from motion_synth_node.ros_client import executable, start_process_group

CHECKPOINT = os.environ.get('MOTION_SYNTH_TEST_CHECKPOINT', '')


def wait_for_line(process: subprocess.Popen, log: Path, text: str, timeout: float = 60.0):
    """Wait until ``text`` is in ``log`` (the process's output); fail if it exits or times out."""
    deadline = time.monotonic() + timeout
    while text not in log.read_text():
        assert process.poll() is None, f'exited with {process.returncode} before {text!r}:\n{log.read_text()}'
        assert time.monotonic() < deadline, f'no {text!r} in {timeout} s:\n{log.read_text()}'
        time.sleep(0.05)


def ctrl_c_twice(process: subprocess.Popen, gap_s: float = 0.01, timeout: float = 30.0) -> int:
    """Send SIGINT twice to the process group (a Ctrl-C under ros2 launch); return the exit code."""
    os.killpg(process.pid, signal.SIGINT)
    time.sleep(gap_s)
    os.killpg(process.pid, signal.SIGINT)
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
        raise


def assert_clean(log: Path):
    text = log.read_text()
    for bad in ('[ERROR]', 'Traceback', 'error:'):
        assert bad not in text, text


def test_node_ends_cleanly_on_a_double_sigint(tmp_path):
    log = tmp_path / 'node.log'
    args = ['--ros-args', '-p', f'checkpoint:={CHECKPOINT}'] if CHECKPOINT else []
    process = start_process_group(executable('motion_synth_node') + args, log)
    wait_for_line(process, log, 'active: streaming')
    time.sleep(0.5)                                   # generating and publishing
    assert ctrl_c_twice(process, gap_s=0.05) == 0, log.read_text()   # the second one during the shutdown
    assert_clean(log)


def test_seed_publisher_ends_cleanly_on_a_double_sigint(tmp_path):
    log = tmp_path / 'seed_publisher.log'
    command = executable('seed_publisher') + ['--ros-args', '-p', 'min_subscribers:=0']
    process = start_process_group(command, log)
    wait_for_line(process, log, 'replaying')
    time.sleep(0.5)
    assert ctrl_c_twice(process) == 0, log.read_text()
    assert_clean(log)


def test_demo_ends_cleanly_on_ctrl_c_and_writes_what_it_received(tmp_path):
    out = tmp_path / 'demo'
    out.mkdir()
    log = tmp_path / 'demo.log'
    command = [sys.executable, '-m', 'motion_synth_node.cli', 'demo', '--out', str(out),
               '--seed-seconds', '1', '--label-seconds', '30', '--labels', 'walk,run', '--gif-fps', '2']
    if CHECKPOINT:
        command += ['--checkpoint', CHECKPOINT]
    process = start_process_group(command, log)
    wait_for_line(process, log, 'label -> walk', timeout=120.0)
    assert ctrl_c_twice(process) == 0, log.read_text()
    assert_clean(log)
    assert 'interrupted' in log.read_text()
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['exit_codes'] == {'seed_publisher': 0, 'motion_synth_node': 0}, summary
    assert (out / 'motion.gif').stat().st_size > 0
    for name in ('node.log', 'seed_publisher.log'):
        assert_clean(out / name)


SIGNAL_PROGRAM = textwrap.dedent("""
    import os, signal, sys, time
    from motion_synth_node.shutdown_signal import ShutdownSignal
    stop = ShutdownSignal(grace_s=0.3)
    os.kill(os.getpid(), signal.SIGINT)
    os.kill(os.getpid(), signal.SIGTERM)              # a repeat within grace_s: ignored
    time.sleep(0.05)
    print('requested', stop.requested, flush=True)
    time.sleep(0.4)
    try:
        os.kill(os.getpid(), signal.SIGINT)           # later: the user insists
        time.sleep(0.05)
    except KeyboardInterrupt:
        print('forced', flush=True)
    sys.exit(0)
""")


def test_shutdown_signal_asks_once_ignores_repeats_and_forces_later():
    result = subprocess.run([sys.executable, '-c', SIGNAL_PROGRAM], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.split() == ['requested', 'True', 'forced'], result.stdout + result.stderr
