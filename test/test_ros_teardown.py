"""The bounded ROS teardown: a teardown stuck holding the GIL (as Fast DDS's close deadlock does) ends
the process with a message; one that returns leaves no watchdog behind."""
import os
import subprocess
import sys
import time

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
