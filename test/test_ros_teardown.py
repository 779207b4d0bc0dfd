"""The bounded ROS teardown: a teardown stuck holding the GIL (as Fast DDS's close deadlock does) ends
the process with a message; one that returns leaves no watchdog behind; the quiet-graph wait before it."""
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from motion_synth_node.ros_teardown import bounded_teardown

# libc's sleep called through ctypes.PyDLL keeps the GIL, as the deadlocked rcl_node_fini does:
# no Python signal handler or thread of the process runs meanwhile
STUCK = """
import ctypes
from motion_synth_node.ros_teardown import bounded_teardown
with bounded_teardown('stuck_node', timeout_s=0.5):
    ctypes.PyDLL(None).sleep(30)
print('returned')
"""


def test_a_teardown_that_hangs_holding_the_gil_is_killed_with_the_reason():
    started = time.monotonic()
    result = subprocess.run([sys.executable, '-c', STUCK], capture_output=True, text=True, timeout=20)
    elapsed = time.monotonic() - started
    assert result.returncode == -9, (result.returncode, result.stderr)
    assert 'returned' not in result.stdout
    assert 'stuck_node: the ROS teardown has not returned within 0.5 s: Fast DDS deadlocked' in result.stderr
    assert elapsed < 10.0, elapsed


def test_a_watchdog_that_cannot_time_never_kills(tmp_path):
    # a PATH with sh but no sleep: the watchdog's sleep fails at once, and it must not kill a healthy teardown
    (tmp_path / 'sh').symlink_to(shutil.which('sh'))
    quick = ('import time\nfrom motion_synth_node.ros_teardown import bounded_teardown\n'
             "with bounded_teardown('healthy', timeout_s=0.2):\n    time.sleep(1.0)\nprint('returned')\n")
    result = subprocess.run([sys.executable, '-c', quick], capture_output=True, text=True, timeout=20,
                            env={**os.environ, 'PATH': str(tmp_path)})
    assert result.returncode == 0 and 'returned' in result.stdout, (result.returncode, result.stderr)


@pytest.mark.skipif(not Path('/proc/self/stat').exists(), reason='needs /proc')
def test_a_stopped_teardown_is_not_killed_while_stopped_and_is_once_it_runs_again():
    """Ctrl-Z during the teardown: time stopped does not count, and each stop starts the countdown again."""
    marked = "    print('tearing down', flush=True)\n    ctypes"
    stuck = STUCK.replace('0.5', '1.0').replace('    ctypes', marked)
    process = subprocess.Popen([sys.executable, '-c', stuck], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    try:
        assert process.stdout.readline() == 'tearing down\n'     # the 1 s countdown runs
        for running, stopped in ((0.3, 0.6), (0.3, 2.0)):     # resumed 0.9 s in, before the deadline; then
            time.sleep(running)                                 # stopped twice the countdown
            os.kill(process.pid, signal.SIGSTOP)
            time.sleep(stopped)
            assert process.poll() is None, 'killed while stopped, or as it ran again'
            os.kill(process.pid, signal.SIGCONT)
        resumed = time.monotonic()
        _, stderr = process.communicate(timeout=10)             # a new countdown, then killed
        assert process.returncode == -9 and 'stuck_node: the ROS teardown has not returned' in stderr
        assert time.monotonic() - resumed > 0.6, 'killed without a new countdown after it resumed'
    finally:
        process.kill()
        process.wait()


@pytest.mark.skipif(not Path('/proc/self/stat').exists(), reason='needs /proc')
def test_a_watchdog_kills_no_process_but_its_parent():
    """A process killed from outside leaves its watchdog running; its PID, taken by another process by
    then, is not killed (the watchdog checks that the PID is still its parent)."""
    import motion_synth_node.ros_teardown as teardown

    other = subprocess.Popen(['sleep', '30'])                   # stands for a process that reused the PID
    try:
        watchdog = teardown._watchdog('gone', 0.3, pid=other.pid)
        assert watchdog.wait(timeout=10) == 0
        assert other.poll() is None, 'the watchdog killed a process that is not its parent'
    finally:
        other.kill()
        other.wait()


def test_a_teardown_that_returns_stops_its_watchdog():
    import motion_synth_node.ros_teardown as teardown

    started = []
    original = teardown._watchdog

    def recording(what, timeout_s):
        started.append(original(what, timeout_s))
        return started[-1]

    teardown._watchdog = recording
    try:
        with bounded_teardown('quick', timeout_s=30.0):
            time.sleep(0.05)
    finally:
        teardown._watchdog = original
    watchdog = started[0]
    assert watchdog is not None and watchdog.poll() is not None      # the shell was reaped
    deadline = time.monotonic() + 5.0                                # its sleep, killed, is reaped by init
    while time.monotonic() < deadline:
        try:
            os.killpg(watchdog.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.02)
    with pytest.raises(ProcessLookupError):
        os.killpg(watchdog.pid, 0)


class ChangingGraph:
    """A node's graph queries: a new node name each call until ``changes`` run out."""

    def __init__(self, changes):
        self.changes, self.calls = changes, 0

    def get_node_names_and_namespaces(self):
        self.calls += 1
        return [(f'node_{min(self.calls, self.changes)}', '/')]

    def get_topic_names_and_types(self):
        return [('/a', ['std_msgs/msg/String'])]


def test_the_quiet_graph_wait_returns_once_discovery_settles_and_never_waits_past_its_timeout():
    from motion_synth_node.ros_teardown import wait_for_quiet_graph

    settling = ChangingGraph(changes=5)              # five changes 50 ms apart, then quiet
    started = time.monotonic()
    wait_for_quiet_graph(settling, quiet_s=0.3, timeout_s=5.0)
    assert 0.5 <= time.monotonic() - started < 3.0 and settling.calls > 5
    busy = ChangingGraph(changes=10**9)              # discovery never settles
    started = time.monotonic()
    wait_for_quiet_graph(busy, quiet_s=0.3, timeout_s=1.0)
    assert 1.0 <= time.monotonic() - started < 2.5
