"""Client-side helpers: an rclpy node spinning in a background thread, and ROS executables as processes.

Used by ``motion-synth demo`` and by the tests that talk to the node over DDS.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import traceback
from pathlib import Path

from motion_synth_node.ros_teardown import bounded_teardown, wait_for_quiet_graph

PACKAGE = 'motion_synth_node'
EXECUTABLE_MODULES = {'motion_synth_node': 'motion_synth_node.node',
                      'seed_publisher': 'motion_synth_node.seed_publisher'}


class BackgroundNode:
    """An rclpy node in its own context, spun by a daemon thread until :meth:`close`.

    ``make_node(context)`` builds another kind of node (default: a plain node named ``name``).
    """

    def __init__(self, name: str, make_node=None):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = (make_node or (lambda context: rclpy.create_node(name, context=context)))(self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        """Spin until :meth:`close` or the context's shutdown; nothing else stops the thread.

        rclpy's executor raises InvalidHandle when another thread destroys an entity (a lifecycle
        transition's publisher, timer or QoS event handler) while it builds its wait set; the spin
        after the owner has removed it builds the set anew. Returning there left the node silent for
        good (a test that cleaned up and configured from its own thread saw no timer run again, 1 run
        in ~10). Such a spin waits 10 ms before the next (an entity destroyed but never removed would
        fail every spin) and a failure that lasts 1 s is logged; a callback's error, InvalidHandle
        included, is logged with its traceback.
        """
        from rclpy.exceptions import InvalidHandle
        from rclpy.executors import ExternalShutdownException

        failing_since = None
        while self.context.ok() and not self._closing.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
                failing_since = None
            except ExternalShutdownException:
                return
            except InvalidHandle as error:
                if not _raised_building_the_wait_set(error):
                    self._log_callback_error()
                    continue
                now = time.monotonic()
                failing_since = now if failing_since is None else failing_since
                if now - failing_since >= 1.0:
                    self.node.get_logger().warning(
                        'the executor has not built its wait set for 1 s: an entity of the node was '
                        f'destroyed but is still listed ({error})')
                    failing_since = now
                self._closing.wait(0.01)
            except Exception:  # noqa: BLE001 - a callback's error: report it, keep the node served
                if self._closing.is_set() or not self.context.ok():
                    return
                self._log_callback_error()

    def _log_callback_error(self):
        self.node.get_logger().error(f'a callback raised:\n{traceback.format_exc()}')

    def close(self):
        """Stop spinning, then shut the node and its context down.

        The spin thread is joined before the node is destroyed: destroying its handles while the
        thread is inside the executor's wait once left that thread looping at full CPU for good
        (CPython's ExitStack walking a cyclic exception context) and the process never exited.
        Destroying the node (the context's last) waits for a quiet graph first and runs under
        :func:`bounded_teardown`: where Fast DDS deadlocks in it all the same, the process is killed
        after a few seconds instead of hanging.
        """
        self._closing.set()
        self.executor.shutdown()                  # wakes the wait; spin_once returns or raises
        self._thread.join(timeout=2.0)
        wait_for_quiet_graph(self.node)           # right before: the graph needs no spinning
        with bounded_teardown():                  # Fast DDS can deadlock here for good (ros_teardown)
            self.node.destroy_node()
            self._rclpy.try_shutdown(context=self.context)


def _raised_building_the_wait_set(error: BaseException) -> bool:
    """Whether rclpy's executor raised ``error`` gathering entities into its wait set (not a callback)."""
    frames = traceback.extract_tb(error.__traceback__)
    return any(frame.name == '_wait_for_ready_callbacks' for frame in frames)


def executable(name: str) -> list[str]:
    """Return the command of an installed executable of this package (``lib/motion_synth_node/<name>``).

    Looks in every AMENT_PREFIX_PATH prefix, then this Python's prefix; falls
    back to running the module with this Python.
    """
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p] + [sys.prefix]
    for prefix in prefixes:
        path = Path(prefix) / 'lib' / PACKAGE / name
        if path.is_file() and os.access(path, os.X_OK):
            return [str(path)]
    return [sys.executable, '-m', EXECUTABLE_MODULES[name]]


def start_process_group(command: list[str], log_path: Path, cwd: str | None = None) -> subprocess.Popen:
    """Start ``command`` in a new process group, stdout and stderr (unbuffered) to ``log_path``."""
    log = open(log_path, 'w')
    return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, cwd=cwd,
                            env={**os.environ, 'PYTHONUNBUFFERED': '1', 'RCUTILS_COLORIZED_OUTPUT': '0',
                                 'RCUTILS_LOGGING_BUFFERED_STREAM': '0'})


def stop_process_group(process: subprocess.Popen, timeout: float = 10.0) -> int:
    """SIGINT the process group (as ``ros2 launch`` does), SIGKILL after ``timeout``; return the exit code."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGINT)
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        return process.wait()
