"""launch_testing: a Ctrl-C under ros2 launch ends launch/demo.launch.py's processes with exit code 0.

A terminal's Ctrl-C reaches each launched process twice: the SIGINT the
terminal sends to the process group and the one launch forwards. The test
sends both to each running process, waits for it to exit, and the
post-shutdown test asserts the exit codes (and no ERROR line or traceback).
test_ctrl_c.py checks the same without launch. Skips cleanly where
launch_testing / launch_ros are not installed (the pip venv).
"""
import os
import signal
import time
import unittest
from pathlib import Path

import pytest

pytest.importorskip('launch_testing')
pytest.importorskip('launch_ros')

import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
import rclpy  # noqa: E402
import rclpy.executors  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from launch.actions import IncludeLaunchDescription  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402

from launch import LaunchDescription  # noqa: E402

LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'launch' / 'demo.launch.py'
NAMESPACE = 'ctrl_c_launch_test'
CHECKPOINT = os.environ.get('MOTION_SYNTH_TEST_CHECKPOINT', '')


@pytest.mark.launch_test
def generate_test_description():
    include = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(LAUNCH_FILE)),
        launch_arguments={'namespace': NAMESPACE, 'rviz': 'false', 'checkpoint': CHECKPOINT,
                          'seed_duration_s': '0.0'}.items())
    return LaunchDescription([include, launch_testing.actions.ReadyToTest()]), {}


class TestCtrlC(unittest.TestCase):
    """The node streams; then every process gets a Ctrl-C's two SIGINTs and exits."""

    def test_streams_then_ends_on_a_double_sigint(self, proc_info):
        context = rclpy.Context()
        rclpy.init(context=context)
        node = rclpy.create_node('ctrl_c_listener', context=context)
        frames = []
        node.create_subscription(PoseArray, f'/{NAMESPACE}/synthesized/pose_array', frames.append,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and len(frames) < 30:
                executor.spin_once(timeout_sec=0.05)
        finally:
            node.destroy_node()
            rclpy.shutdown(context=context)
        self.assertGreaterEqual(len(frames), 30, 'the node did not stream')
        processes = proc_info.processes()
        self.assertEqual(len(processes), 2, proc_info.process_names())    # node and seed publisher
        for process in processes:
            pid = proc_info[process].pid
            os.kill(pid, signal.SIGINT)          # the terminal's
            time.sleep(0.005)
            os.kill(pid, signal.SIGINT)          # the one ros2 launch forwards
        for process in processes:
            proc_info.assertWaitForShutdown(process=process, timeout=20)


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    """Every process exited with 0 and logged no error."""

    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info, [launch_testing.asserts.EXIT_OK])

    def test_no_error_or_traceback(self, proc_output):
        for output in proc_output:
            text = output.text.decode(errors='replace')
            self.assertNotIn('[ERROR]', text, output.process_name)
            self.assertNotIn('Traceback', text, output.process_name)
